/*
 * map_server export (firmware/gridmap.h): a mission's map.pgm + map.yaml load back as an
 * nbvmap world whose walls are the mapped walls; a mission on that world maps the
 * original walls again; `nbvmap export` rebuilds the same files from the checkpoint.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/geom.h"
#include "core/nbv_err.h"
#include "sim/world.h"
#include "tests/support/cmdrun.h"

static char dir[64], prog[256];

static int setup(void **state)
{
	(void)state;
	return cmdrun_tmpdir(dir, sizeof dir, "gridmap") == 0 && cmdrun_prog(prog, sizeof prog)
		       ? 0
		       : -1;
}

static int teardown(void **state)
{
	(void)state;
	return cmdrun_rmdir(dir);
}

#define run cmdrun

#define MAX_PTS 65536
static struct vec2 pa[MAX_PTS], pb[MAX_PTS];

static unsigned read_points(const char *path, struct vec2 *pts)
{
	FILE *fp = fopen(path, "r");
	assert_non_null(fp);
	char line[256];
	unsigned n = 0;
	double s;
	while (n < MAX_PTS && fgets(line, sizeof line, fp))
		if (line[0] != '#' && sscanf(line, "%lf %lf %lf", &pts[n].x, &pts[n].y, &s) == 3)
			n++;
	fclose(fp);
	return n;
}

/* Fraction of the map points of path/map.txt within tol_m of an obstacle of w. */
static double near_walls(const char *path, const struct sim_world *w, double tol_m, unsigned *n)
{
	FILE *fp = fopen(path, "r");
	assert_non_null(fp);
	char line[256];
	unsigned all = 0, near = 0;
	while (fgets(line, sizeof line, fp)) {
		struct vec2 p;
		double s;
		if (line[0] == '#' || sscanf(line, "%lf %lf %lf", &p.x, &p.y, &s) != 3)
			continue;
		all++;
		near += sim_world_obstacle_dist(w, p, 1.0) <= tol_m;
	}
	fclose(fp);
	*n = all;
	return all ? (double)near / all : 0.0;
}

static void load(const char *path, struct sim_world **w)
{
	struct sim_diag d;
	int rc = sim_world_load(path, w, &d);
	if (rc != NBV_OK) {
		char msg[512];
		fprintf(stderr, "%s\n", sim_diag_format(&d, msg, sizeof msg));
	}
	assert_int_equal(rc, NBV_OK);
}

static void test_roundtrip(void **state)
{
	(void)state;
	assert_int_equal(run("%s explore --world office --out %s/a --quiet 2>/dev/null", prog, dir),
			 0);
	char p[256];
	snprintf(p, sizeof p, "%s/a/map.yaml", dir);
	struct sim_world *mw, *office;
	load(p, &mw);
	load("sim/worlds/office.world", &office);
	assert_true(mw->grid.res_m > 0.0499 && mw->grid.res_m < 0.0501);
	/* every mapped wall point is on a wall of the exported map (one cell + its sigma) */
	unsigned n;
	snprintf(p, sizeof p, "%s/a/map.txt", dir);
	double f = near_walls(p, mw, 0.15, &n);
	fprintf(stderr, "map points on the exported walls: %.1f %% of %u\n", 100.0 * f, n);
	assert_true(n > 300);
	assert_true(f > 0.99);
	/* explore the exported map as a world: what it maps are the office's walls */
	snprintf(p, sizeof p, "%s/a/map.yaml", dir);
	assert_int_equal(
		run("%s explore --world %s --start '1.5 5 0' --out %s/b --quiet 2>/dev/null", prog,
		    p, dir),
		0);
	snprintf(p, sizeof p, "%s/a/map.txt", dir);
	unsigned na = read_points(p, pa);
	snprintf(p, sizeof p, "%s/b/map.txt", dir);
	unsigned nb = read_points(p, pb), again = 0, on_office = 0;
	for (unsigned i = 0; i < na; i++) {
		unsigned j = 0;
		while (j < nb && hypot(pa[i].x - pb[j].x, pa[i].y - pb[j].y) > 0.15)
			j++;
		again += j < nb;
	}
	for (unsigned j = 0; j < nb; j++)
		on_office += sim_world_obstacle_dist(office, pb[j], 1.0) <= 0.15;
	fprintf(stderr,
		"second mission: %.1f %% of the first one's wall points mapped again; %.1f %% of "
		"its %u points on the office walls (the rest: the export's unknown border)\n",
		100.0 * again / na, 100.0 * on_office / nb, nb);
	assert_true(nb > 300);
	/* the export closes the unexplored rest with solid pixels, so the second mission
	 * sees less: measured 62.7 % and 76.3 % (office, seed 1) with the 0.2 m planner;
	 * 38.1 % and 81.8 % with the 0.05 m configuration-space planner, which keeps
	 * r + m exactly: the exported 0.05 m pixels narrow a 0.9 m door below 2 (r + m) +
	 * a cell once the robot has scanned its jambs from inside a room, and the second
	 * mission ends there (no_candidate after 6 steps) */
	assert_true((double)again / na > 0.35);
	assert_true((double)on_office / nb > 0.70);
	sim_world_free(mw);
	sim_world_free(office);
	/* export from the run directory and from the checkpoint file: the same bytes */
	assert_int_equal(run("%s export %s/a --out %s/e >/dev/null", prog, dir, dir), 0);
	assert_int_equal(run("cmp -s %s/a/map.pgm %s/e/map.pgm && cmp -s %s/a/map.yaml "
			     "%s/e/map.yaml",
			     dir, dir, dir, dir),
			 0);
	assert_int_equal(
		run("%s export %s/a/checkpoint --out %s/f --res 0.1 >/dev/null", prog, dir, dir),
		0);
	snprintf(p, sizeof p, "%s/f/map.yaml", dir);
	load(p, &mw);
	assert_true(mw->grid.res_m > 0.0999 && mw->grid.res_m < 0.1001);
	sim_world_free(mw);
	/* usage errors */
	assert_int_equal(run("%s export %s/none 2>/dev/null", prog, dir), 2);
	assert_int_equal(run("%s export %s/a --res 0 2>/dev/null", prog, dir), 2);
}

int main(void)
{
	const struct CMUnitTest tests[] = {cmocka_unit_test(test_roundtrip)};
	return cmocka_run_group_tests(tests, setup, teardown);
}
