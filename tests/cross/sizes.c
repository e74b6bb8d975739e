/*
 * Sizes of the core's state structures on the target: one .bss array per structure, so
 * `nm -S` of this object tells each sizeof without running anything (make cross).
 */
#include "core/corr.h"
#include "core/graph.h"
#include "core/icp.h"
#include "core/mapper.h"
#include "core/pmap.h"
#include "core/raster.h"
#include "core/scan.h"

char nbv_sizeof_scan[sizeof(struct scan)];
char nbv_sizeof_pmap[sizeof(struct pmap)];
char nbv_sizeof_raster[sizeof(struct raster)];
char nbv_sizeof_icp_workspace[sizeof(struct icp_workspace)];
char nbv_sizeof_icp_scan_workspace[sizeof(struct icp_scan_workspace)];
char nbv_sizeof_mapper[sizeof(struct mapper)];
char nbv_sizeof_corr_workspace[sizeof(struct corr_workspace)];
char nbv_sizeof_graph[sizeof(struct graph)];
