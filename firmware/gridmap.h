/*
 * The occupancy grid of a mission, in the two shapes the ROS tools take it:
 *
 * - map.pgm + map.yaml, map_server's map format (what `rosrun map_server map_saver`
 *   writes and `map_server map.yaml` / nav2's map_server serve):
 *
 *       image: map.pgm
 *       mode: trinary
 *       resolution: 0.05
 *       origin: [-12.3, -4.55, 0]
 *       negate: 0
 *       occupied_thresh: 0.65
 *       free_thresh: 0.196
 *
 *   The PGM is binary (P5, maxval 255), top row first (largest y): occupied 0 (black),
 *   free 254 (white), unknown 205 (grey), map_saver's three values. With negate 0 a
 *   pixel's occupancy is p = (255 - v) / 255: 0 -> 1.0 (> occupied_thresh), 254 ->
 *   0.004 (< free_thresh), 205 -> 0.196 (between), so map_server reads them back as
 *   100, 0 and -1. origin is the world pose of the lower-left pixel's lower-left corner.
 *   The same pair loads as an nbvmap world (sim/world.h): free pixels are free space,
 *   occupied and unknown ones solid.
 *
 * - nav_msgs/OccupancyGrid data (firmware/bag_write.h): row 0 at the origin (lowest y),
 *   values 100 / 0 / -1.
 *
 * The grid is built from the mapper's two maps: a cell is occupied when a point of the
 * global point map M lies in it (the walls, at the point map's accuracy), else free
 * when the free-space raster says the world point at its centre is free, else unknown.
 * Its extent is the raster's known box and the points' box, plus GRIDMAP_PAD_CELLS.
 *
 * Memory: struct gridmap is fixed-size (GRIDMAP_MAX_CELLS bytes, 4 MiB); a map larger
 * than GRIDMAP_MAX_SIDE cells a side at the asked resolution is written coarser (the
 * resolution is raised until it fits, and the YAML says which).
 */
#ifndef NBV_GRIDMAP_H
#define NBV_GRIDMAP_H

#include <stddef.h>
#include <stdint.h>

#include "core/mapper.h"
#include "firmware/atomic.h"

#define GRIDMAP_DEFAULT_RES_M 0.05 /* map_saver's usual resolution, half the raster cell */
/* 2048 cells: 102.4 m at 0.05 m; a larger known area (the raster spans 204.8 m) is
 * written coarser (gridmap_build doubles the cell until it fits) */
#define GRIDMAP_MAX_SIDE  2048u
#define GRIDMAP_MAX_CELLS (GRIDMAP_MAX_SIDE * GRIDMAP_MAX_SIDE)
#define GRIDMAP_PAD_CELLS 2u /* unknown border around the known area */
#define GRIDMAP_OCC_TH    0.65
#define GRIDMAP_FREE_TH   0.196
#define GRIDMAP_YAML_MAX  1024u /* bytes of map.yaml */

enum gridmap_value {
	GRIDMAP_UNKNOWN = -1,
	GRIDMAP_FREE = 0,
	GRIDMAP_OCCUPIED = 100,
};

struct gridmap {
	uint32_t w, h;                  /* cells */
	double res_m;                   /* cell side (m) */
	double ox_m, oy_m;              /* world position of the lower-left corner of cell (0, 0) */
	int8_t cell[GRIDMAP_MAX_CELLS]; /* row-major from (0,0), row 0 lowest y; gridmap_value */
};

/*
 * Build g from the mapper's raster and global point map at res_m (<= 0: the default).
 * An empty mapper gives a GRIDMAP_PAD_CELLS-sized unknown grid around the raster
 * centre. Returns NBV_OK or NBV_EINVAL (NULL pointers, a resolution not finite).
 */
int gridmap_build(struct gridmap *g, const struct raster *ras, const struct pmap *map,
		  double res_m);

/* The YAML text of map_server's format for g, with image as the image name. Returns the
 * length (< cap) or NBV_EFULL / NBV_EINVAL / NBV_EIO (libyaml failed). */
int gridmap_yaml(const struct gridmap *g, const char *image, char *buf, size_t cap);

/*
 * Write dir/map.pgm and then dir/map.yaml (each atomically through f, a closed struct
 * atomic_file). NBV_OK or the first error (the atomic layer's, or gridmap_yaml's).
 */
int gridmap_write(struct atomic_file *f, const char *dir, const struct gridmap *g);

/*
 * The mission's hook: build the grid of mp at the default resolution into the module's
 * static grid (not reentrant) and write it to dir. NBV_OK or gridmap_write's error.
 */
int gridmap_save_mapper(struct atomic_file *f, const char *dir, const struct mapper *mp);

/* The grid the last gridmap_save_mapper() / gridmap_of_mapper() built. */
const struct gridmap *gridmap_last(void);

/* Build the grid of mp into the module's static grid and return it (NULL on error). */
const struct gridmap *gridmap_of_mapper(const struct mapper *mp);

#endif
