/*
 * Simulator worlds (SPEC 4): the ground truth the simulated LMS sees and the metrics are
 * measured against. Two sources, one representation:
 *
 * 1. The world text format (v1), one statement a line, '#' starts a comment:
 *
 *        name   office               # one token, at most SIM_WORLD_NAME_MAX - 1 chars
 *        start  1.0 1.0 0            # x y heading_deg (optional, at most once)
 *        wall   0 0 10 0             # x1 y1 x2 y2, a segment of non-zero length
 *        poly   2 2 3 2 3 3 2 3      # closed polygon, >= 3 vertices; its inside is solid
 *
 *    Numbers are decimal (strtod), finite, |v| <= SIM_WORLD_COORD_MAX_M. Blank lines and
 *    comment lines are ignored; lines are at most SIM_WORLD_LINE_MAX bytes. Errors report
 *    file, line and reason, e.g. "office.world:7: wall: expected 4 numbers, got 3".
 *
 * 2. ROS map_server occupancy maps: a YAML file (image, resolution, origin, negate,
 *    occupied_thresh, free_thresh, mode) and a binary (P5) or ASCII (P2) PGM. Occupancy
 *    as map_server's trinary mode: p = (255 - v) / 255 (v / 255 when negate), occupied
 *    when p > occupied_thresh, free when p < free_thresh, unknown otherwise. Unknown
 *    pixels and everything outside the image are solid. PGM row 0 is the top of the map;
 *    origin is the lower-left corner. A non-zero origin yaw is rejected (map_server
 *    itself ignores it in most consumers).
 *
 * Either way a loaded world holds:
 * - segments: the obstacle boundary, exact (text walls and polygon edges; for a PGM the
 *   merged edges between free and solid pixels), indexed in a uniform grid of buckets
 *   for exact ray casting and nearest-obstacle queries;
 * - a raster (SIM_CELL_*): the text world rasterised at SIM_WORLD_TEXT_RES_M (walls and
 *   polygon insides solid, free cells connected to the raster border marked OUTSIDE), or
 *   the PGM pixels themselves. Coverage, reachability and default starts use it.
 *
 * Memory: a world is allocated once at load (sim/ is not core) and freed with
 * sim_world_free(). Loading is bounded by the capacities below, so a fuzzed or hostile
 * file cannot make it allocate without limit.
 */
#ifndef NBV_SIM_WORLD_H
#define NBV_SIM_WORLD_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"

#define SIM_WORLD_NAME_MAX      64u
#define SIM_WORLD_LINE_MAX      4096u    /* bytes a text line; a 200-vertex poly fits */
#define SIM_WORLD_COORD_MAX_M   1000.0   /* |coordinate| bound: a 2 km site is plenty */
#define SIM_WORLD_MAX_SEGS      1048576u /* 2^20: a 1000 x 1000 px PGM needs < 2e5 */
#define SIM_WORLD_TEXT_RES_M    0.05     /* raster cell of text worlds (coverage) */
#define SIM_WORLD_MAX_CELLS     524288u  /* 2^19 raster cells (36 x 36 m at 5 cm; coarser beyond) */
#define SIM_WORLD_PGM_MAX_SIDE  8192u    /* pixels a side */
#define SIM_WORLD_BUCKET_M      0.25     /* segment bucket (tuning: ~ a few PGM pixels) */
#define SIM_WORLD_MAX_BUCKETS   262144u  /* 2^18 buckets (128 x 128 m at 0.25 m; coarser beyond) */
#define SIM_WORLD_START_CLEAR_M 0.35     /* default start: clearance wanted (robot radius) */

enum sim_cell {
	SIM_CELL_FREE = 0,    /* free space */
	SIM_CELL_SOLID = 1,   /* wall, polygon inside, occupied or unknown pixel */
	SIM_CELL_OUTSIDE = 2, /* free, but connected to the raster border (outside a building) */
};

enum sim_world_kind {
	SIM_WORLD_TEXT = 0,
	SIM_WORLD_MAP = 1, /* PGM + YAML */
};

/* Where and why loading failed: "file:line: reason" (line 0 = the file as a whole). */
struct sim_diag {
	char file[128];
	unsigned line;
	char reason[192];
};

struct sim_seg {
	struct vec2 a, b; /* m, world frame */
};

/* A raster over the world: cell (i, j) covers [ox + i*res, ox + (i+1)*res) x [oy + j*res,...). */
struct sim_grid {
	uint32_t w, h;     /* cells; row j = 0 is the bottom (lowest y) */
	double res_m;      /* cell side */
	double ox_m, oy_m; /* lower-left corner of cell (0, 0) */
	uint8_t *cell;     /* w * h values of enum sim_cell, index j * w + i */
};

/*
 * A loaded world. Fields are public for reading (tests, metrics, SVG); modify only
 * through the functions below.
 */
struct sim_world {
	char name[SIM_WORLD_NAME_MAX];
	enum sim_world_kind kind;
	bool has_start;     /* the file gave a start; otherwise start is the default one */
	struct pose2 start; /* m, rad */
	struct vec2 lo, hi; /* bounding box of the segments (m) */
	struct sim_seg *seg;
	size_t n_seg;
	struct sim_grid grid;
	/* segment buckets: CSR lists of segment indices per bucket, bucket (i, j) at j*bw+i */
	uint32_t bw, bh;
	double bres_m, box_m, boy_m;
	uint32_t *bstart; /* bw*bh + 1 offsets into bseg */
	uint32_t *bseg;
	uint8_t *
		cdist; /* maps: grid.w*grid.h chessboard distance (cells) to a solid one, cap 255 */
	uint8_t *bskip; /* bw*bh: chessboard distance (buckets) to a non-empty one, cap 255 */
	float *bclear;  /* bw*bh: lower bound of the distance from the bucket to any segment (m) */
};

/*
 * Parse a text world from a buffer (need not be NUL-terminated). file is the name used
 * in diagnostics (may be NULL). On success *out is a new world (free with
 * sim_world_free) and NBV_OK is returned; otherwise *out is NULL, diag (if not NULL)
 * says where and why, and the return is NBV_EPARSE (bad text), NBV_EFULL (a capacity
 * exceeded), NBV_EINVAL (NULL arguments) or NBV_EIO (out of memory).
 */
int sim_world_parse_text(const char *buf, size_t len, const char *file, struct sim_world **out,
			 struct sim_diag *diag);

/*
 * Build a world from map_server YAML text and PGM bytes in memory (the YAML's image key
 * is checked for presence but the given pgm is used). Returns as sim_world_parse_text;
 * NBV_EUNSUP for valid but unsupported input (mode raw, 16-bit PGM, origin yaw).
 */
int sim_world_parse_map(const char *yaml, size_t yaml_len, const char *yaml_file,
			const uint8_t *pgm, size_t pgm_len, const char *pgm_file,
			struct sim_world **out, struct sim_diag *diag);

/*
 * Load a world file: *.yaml / *.yml as a map_server map (image relative to the YAML's
 * directory), anything else as the text format. Returns as the parsers, NBV_ENOENT when
 * a file cannot be opened or read (diag says which).
 */
int sim_world_load(const char *path, struct sim_world **out, struct sim_diag *diag);

void sim_world_free(struct sim_world *w);

/* "file:line: reason" into buf (always NUL-terminated). Returns buf. */
const char *sim_diag_format(const struct sim_diag *d, char *buf, size_t len);

/*
 * Distance along the ray from o at angle_rad to the first obstacle segment, if it is at
 * most max_m; INFINITY otherwise. Exact (segment intersection); a ray starting on or
 * inside an obstacle returns the distance to the first boundary crossing.
 */
double sim_world_raycast(const struct sim_world *w, struct vec2 o, double angle_rad, double max_m);

/* The same along the unit direction d (saves the cos/sin per beam). */
double sim_world_raycast_dir(const struct sim_world *w, struct vec2 o, struct vec2 d, double max_m);

/* Distance from p to the nearest obstacle segment if at most max_m, else INFINITY. */
double sim_world_obstacle_dist(const struct sim_world *w, struct vec2 p, double max_m);

/* Raster cell of p, or SIM_CELL_SOLID outside the raster. */
enum sim_cell sim_world_cell_at(const struct sim_world *w, struct vec2 p);

/*
 * True when p is in free space (raster FREE or OUTSIDE) at least clear_m from every
 * obstacle segment.
 */
bool sim_world_is_free(const struct sim_world *w, struct vec2 p, double clear_m);

/* Cell index helpers: false when p lies outside the raster. */
bool sim_grid_cell_of(const struct sim_grid *g, struct vec2 p, uint32_t *i, uint32_t *j);
struct vec2 sim_grid_centre(const struct sim_grid *g, uint32_t i, uint32_t j);

#endif
