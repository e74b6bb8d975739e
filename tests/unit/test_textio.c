#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/geom.h"
#include "core/nbv_err.h"
#include "core/scan.h"
#include "drivers/carmen.h"
#include "sim/lms_model.h"
#include "sim/svg.h"
#include "sim/textio.h"
#include "sim/world.h"

static void test_points(void **state)
{
	(void)state;
	const char *t = "# x y sigma\n1 2 0.01\n\n  3.5 -4 0.02 # note\n5 6\n";
	struct vec2 xy[4];
	double z[4];
	size_t n;
	struct sim_diag d;
	assert_int_equal(sim_points_parse(t, strlen(t), "m.txt", xy, z, 4, &n, &d), NBV_OK);
	assert_int_equal(n, 3);
	assert_true(xy[1].x == 3.5 && xy[1].y == -4.0 && z[1] == 0.02 && z[2] == 0.0);
	assert_int_equal(sim_points_parse(t, strlen(t), "m.txt", xy, z, 2, &n, &d), NBV_EFULL);
	assert_int_equal(d.line, 5);
	const char *b1 = "1 2\n3\n";
	assert_int_equal(sim_points_parse(b1, strlen(b1), "m.txt", xy, NULL, 4, &n, &d),
			 NBV_EPARSE);
	assert_int_equal(d.line, 2);
	assert_non_null(strstr(d.reason, "expected at least 2 numbers, got 1"));
	const char *b2 = "1 2 x\n";
	assert_int_equal(sim_points_parse(b2, strlen(b2), "m.txt", xy, NULL, 4, &n, &d),
			 NBV_EPARSE);
	assert_string_equal(d.reason, "column 3 is not a number");
}

/* nbvsim scan prints a FLASER line that reads back as the model's scan. */
static void test_nbvsim_scan(void **state)
{
	(void)state;
	const char *b = getenv("NBV_BUILD");
	char cmd[512];
	snprintf(cmd, sizeof(cmd),
		 "%s/nbvsim scan --world sim/worlds/office.world --pose 10 5 30 --beams 361 "
		 "--noise-free",
		 b ? b : "build");
	FILE *p = popen(cmd, "r");
	assert_non_null(p);
	static char line[CARMEN_LINE_MAX + 1];
	assert_non_null(fgets(line, sizeof(line), p));
	assert_int_equal(pclose(p), 0);
	static struct carmen_record rec;
	static struct scan f;
	assert_int_equal(carmen_parse_line(line, strlen(line), &rec), CARMEN_FLASER);
	assert_int_equal(carmen_laser_to_scan(&rec.u.laser, SIM_LMS_MAX_MM_M, 8.0, &f), NBV_OK);
	assert_int_equal(f.n_beams, 361);
	struct sim_diag d;
	struct sim_world *w;
	assert_int_equal(sim_world_load("sim/worlds/office.world", &w, &d), NBV_OK);
	struct sim_lms_params lp;
	sim_lms_params_default(&lp);
	lp.res_deg = 0.5;
	lp.noise_free = true;
	static struct scan s;
	struct pose2 at = pose_make(10, 5, geom_deg2rad(30));
	assert_true(fabs(rec.u.laser.pose.theta - at.theta) < 1e-6);
	assert_true(fabs(rec.u.laser.odom_pose.x - at.x) < 1e-6);
	assert_int_equal(sim_lms_scan(w, at, &lp, NULL, 0.0, &s), NBV_OK);
	/* the reader's fan is the simulator's: -90 degrees in 0.5 degree steps */
	assert_true(fabs(f.start_rad - s.start_rad) < 1e-12 &&
		    fabs(f.step_rad - s.step_rad) < 1e-12);
	for (unsigned i = 0; i < 361; i++) {
		assert_int_equal(f.status[i], s.status[i]);
		if (s.status[i] == SCAN_BEAM_OK)
			assert_true(fabs(f.range_m[i] - s.range_m[i]) < 1e-9);
	}
	/* a seeded noisy scan is reproducible */
	snprintf(cmd, sizeof(cmd),
		 "%s/nbvsim scan --world sim/worlds/stage_cave.yaml --pose 8 8 0 --seed 4 && "
		 "%s/nbvsim scan --world sim/worlds/stage_cave.yaml --pose 8 8 0 --seed 4",
		 b ? b : "build", b ? b : "build");
	p = popen(cmd, "r");
	static char l2[CARMEN_LINE_MAX + 1];
	assert_non_null(fgets(line, sizeof(line), p));
	assert_non_null(fgets(l2, sizeof(l2), p));
	assert_int_equal(pclose(p), 0);
	assert_string_equal(line, l2);
	/* bad usage exits 2 */
	snprintf(cmd, sizeof(cmd), "%s/nbvsim scan --world sim/worlds/office.world 2>/dev/null",
		 b ? b : "build");
	assert_int_equal(system(cmd), 2 << 8);
	sim_world_free(w);
}

static void test_svg(void **state)
{
	(void)state;
	struct sim_world *w;
	struct sim_diag d;
	assert_int_equal(sim_world_load("sim/worlds/maze.world", &w, &d), NBV_OK);
	FILE *f = tmpfile();
	assert_non_null(f);
	struct sim_svg g;
	assert_int_equal(sim_svg_begin(&g, f, w->lo, w->hi, 20.0), NBV_OK);
	sim_svg_world(&g, w);
	struct vec2 pts[2] = {{1, 1}, {2, 2}};
	sim_svg_points(&g, pts, 2, 1.5, "red");
	sim_svg_path(&g, pts, 2, "blue", 1.0);
	sim_svg_text(&g, pts[0], 10, "black", "a<b&c");
	assert_int_equal(sim_svg_end(&g), NBV_OK);
	/* y is flipped: world (0, 12) is the top-left corner at the margin */
	struct vec2 tl = sim_svg_px(&g, (struct vec2){0.0, 12.0});
	assert_true(fabs(tl.x - SIM_SVG_MARGIN_PX) < 1e-9 && fabs(tl.y - SIM_SVG_MARGIN_PX) < 1e-9);
	long len = ftell(f);
	assert_true(len > 1000);
	rewind(f);
	char *buf = calloc(1, (size_t)len + 1);
	assert_int_equal(fread(buf, 1, (size_t)len, f), (size_t)len);
	fclose(f);
	assert_non_null(strstr(buf, "<svg "));
	assert_non_null(strstr(buf, "</svg>"));
	assert_non_null(strstr(buf, "a&lt;b&amp;c"));
	/* one line per wall segment, plus the three of the start arrow */
	size_t lines = 0;
	for (const char *p = buf; (p = strstr(p, "<line ")) != NULL; p++)
		lines++;
	assert_int_equal(lines, w->n_seg + 3);
	assert_non_null(strstr(buf, "<circle "));
	assert_non_null(strstr(buf, "<polyline "));
	free(buf);
	sim_world_free(w);

	/* a map: solid pixels as grey runs under the boundary segments */
	assert_int_equal(sim_world_load("sim/worlds/explorebench_loop.yaml", &w, &d), NBV_OK);
	f = tmpfile();
	assert_non_null(f);
	assert_int_equal(sim_world_svg(f, w, 10.0), NBV_OK);
	len = ftell(f);
	rewind(f);
	buf = calloc(1, (size_t)len + 1);
	assert_int_equal(fread(buf, 1, (size_t)len, f), (size_t)len);
	fclose(f);
	size_t rects = 0;
	lines = 0;
	for (const char *p = buf; (p = strstr(p, "<rect ")) != NULL; p++)
		rects++;
	for (const char *p = buf; (p = strstr(p, "<line ")) != NULL; p++)
		lines++;
	assert_true(rects > 250); /* the background, then >= 1 run per image row (250 rows) */
	assert_int_equal(lines, w->n_seg + 3);
	assert_non_null(strstr(buf, ">explorebench_loop</text>"));
	free(buf);
	sim_world_free(w);
}

/* nbvsim render with a map and a trajectory overlaid. */
static void test_nbvsim_render(void **state)
{
	(void)state;
	const char *b = getenv("NBV_BUILD");
	char dir[] = "/tmp/nbvsim-test-XXXXXX";
	assert_non_null(mkdtemp(dir));
	char map[256], traj[256], svg[256], cmd[1024];
	snprintf(map, sizeof(map), "%s/map.txt", dir);
	snprintf(traj, sizeof(traj), "%s/traj.txt", dir);
	snprintf(svg, sizeof(svg), "%s/out.svg", dir);
	FILE *f = fopen(map, "w");
	assert_non_null(f);
	fprintf(f, "# x y sigma\n1.0 1.0 0.01\n2.0 1.5 0.02\n");
	fclose(f);
	f = fopen(traj, "w");
	assert_non_null(f);
	fprintf(f, "0.75 0.75 1.57\n0.75 2.0 1.57\n1.5 2.0 0\n");
	fclose(f);
	snprintf(cmd, sizeof(cmd),
		 "%s/nbvsim render --world sim/worlds/maze.world --out %s --map %s --traj %s",
		 b ? b : "build", svg, map, traj);
	assert_int_equal(system(cmd), 0);
	f = fopen(svg, "r");
	assert_non_null(f);
	static char buf[65536];
	size_t n = fread(buf, 1, sizeof(buf) - 1, f);
	buf[n] = '\0';
	fclose(f);
	size_t circles = 0;
	for (const char *p = buf; (p = strstr(p, "<circle ")) != NULL; p++)
		circles++;
	assert_int_equal(circles, 2);
	assert_non_null(strstr(buf, "<polyline "));
	assert_non_null(strstr(buf, "</svg>"));
	/* a bad map file is reported with its line and exit code 2 */
	f = fopen(map, "w");
	fprintf(f, "1 2 3\nbad\n");
	fclose(f);
	snprintf(cmd, sizeof(cmd),
		 "%s/nbvsim render --world sim/worlds/maze.world --out %s --map %s 2>%s/err",
		 b ? b : "build", svg, map, dir);
	assert_int_equal(system(cmd), 2 << 8);
	snprintf(cmd, sizeof(cmd), "%s/err", dir);
	f = fopen(cmd, "r");
	assert_non_null(f);
	n = fread(buf, 1, sizeof(buf) - 1, f);
	buf[n] = '\0';
	fclose(f);
	assert_non_null(strstr(buf, "map.txt:2: column 1 is not a number"));
	snprintf(cmd, sizeof(cmd), "rm -rf %s", dir);
	assert_int_equal(system(cmd), 0);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_points),
		cmocka_unit_test(test_nbvsim_scan),
		cmocka_unit_test(test_svg),
		cmocka_unit_test(test_nbvsim_render),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
