/*
 * Small text formats the simulator and the programs share (SPEC 6).
 *
 * CARMEN FLASER lines (the scans `nbvsim scan` prints) are written and read by the one
 * CARMEN codec, drivers/carmen.h.
 *
 * Point lists ("x y [more columns]" per line, '#' comments, blank lines ignored): the
 * map.txt of the controller (x y sigma) and trajectory files (x y theta).
 */
#ifndef NBV_SIM_TEXTIO_H
#define NBV_SIM_TEXTIO_H

#include <stddef.h>
#include <stdio.h>

#include "core/geom.h"
#include "sim/world.h"

/*
 * Parse a point list: up to cap rows of at least two numbers; xy[k] gets columns 1-2
 * and, if third is not NULL, third[k] column 3 (0 when absent). *n gets the row count.
 * NBV_OK; NBV_EPARSE (diag: file, line, reason); NBV_EFULL when more than cap rows.
 */
int sim_points_parse(const char *buf, size_t len, const char *file, struct vec2 *xy, double *third,
		     size_t cap, size_t *n, struct sim_diag *diag);

#endif
