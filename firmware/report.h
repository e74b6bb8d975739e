/*
 * The mission report: report.html in the run directory, one self-contained file (no
 * network, no external script or font: inline CSS, JS and SVG) built from run.jsonl
 * alone, so `nbvmap report DIR` can rebuild it at any time:
 *
 *   - the map with a step slider: map points and free-space raster of that step, the
 *     true walls and the sampled true path (simulated runs), the estimated path as driven
 *     (blocked moves marked where they stopped), the numbered observation positions, the
 *     candidates of that step (A, N, C, E[dH], J on hover and in a table), the chosen one;
 *   - coverage and map error against distance travelled;
 *   - the timings per phase; the end reason and the summary.
 *
 * What the report needs beyond the step records is written into run.jsonl by this
 * module, in a bounded way:
 *
 *   {"type":"world","walls":[x1,y1,x2,y2,...]}          once, simulated runs
 *       (at most REPORT_WALLS_MAX segments; "walls_total" says how many there were)
 *   {"type":"trace","step":K,"distance_m":D,"coverage":C,"map_err_rms_m":E,...,
 *    "est":[x,y,...],"true":[x,y,...],"blocked":B,
 *    "map":{"n":N,"stride":S,"pts":[x,y,...]},
 *    "raster":{"cell_m":c,"x0":X,"y0":Y,"rows":[[cy,cx,len,cx,len,...],...]}}
 *       after each step record K: the driven path of the step's move (world frame), the
 *       map (every S-th point: at most REPORT_MAP_MAX), the raster's free cells as runs
 *       (null when more than REPORT_RASTER_MAX numbers: "raster_truncated":true).
 *
 * Steps are numbered from 1 everywhere (run.jsonl, stderr, map.svg, report).
 */
#ifndef NBV_REPORT_H
#define NBV_REPORT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/mapper.h"
#include "firmware/atomic.h"
#include "firmware/devices.h"

#define REPORT_MAP_MAX    8000u        /* map points a trace record (decimated beyond) */
#define REPORT_RASTER_MAX 40000u       /* numbers of the raster runs a trace record */
#define REPORT_WALLS_MAX  20000u       /* wall segments in the world record */
#define REPORT_RECORD_MAX (1u << 20)   /* bytes of one record: 8000 points x ~16 B + raster */
#define REPORT_LOG_MAX    (1ull << 30) /* run.jsonl bytes embedded at most (1 GiB) */

/* The world record (walls a[i]-b[i]). NBV_OK or the log's / NBV_EFULL. */
int report_log_world(struct linelog *log, const struct vec2 *a, const struct vec2 *b, size_t n);

/* What a trace record holds besides the mapper's state. */
struct report_trace {
	uint32_t step;          /* from 1 */
	double distance_m;      /* odometry travel up to the step's scans (m) */
	const struct vec2 *est; /* the step's driven path, world frame (may be empty) */
	size_t n_est;
	const struct vec2 *tru; /* the step's true path (simulated; may be empty) */
	size_t n_tru;
	bool blocked; /* the move stopped at an obstacle */
};

/* The trace record of a step. NBV_OK or the log's error / NBV_EFULL. */
int report_log_trace(struct linelog *log, const struct report_trace *t, const struct mapper *mp,
		     const struct nbv_devices *dev);

/*
 * Build dir/report.html from dir/run.jsonl (atomically, through f). NBV_OK, NBV_ENOENT
 * (no run.jsonl), NBV_EFULL (run.jsonl larger than REPORT_LOG_MAX) or the atomic
 * layer's error.
 */
int report_write(struct atomic_file *f, const char *dir);

/* The page around the embedded log, NULL-terminated lines (report_page.c). */
extern const char *const report_page_head[];
extern const char *const report_page_tail[];

#endif
