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
#include "core/rng.h"
#include "sim/world.h"

static const char *const text_worlds[] = {
	"sim/worlds/office.world",
	"sim/worlds/cluttered_hall.world",
	"sim/worlds/open_hall.world",
	"sim/worlds/maze.world",
};

static const char *const map_worlds[] = {
	"sim/worlds/stage_cave.yaml",
	"sim/worlds/stage_hospital_section.yaml",
	"sim/worlds/stage_autolab.yaml",
	"sim/worlds/explorebench_loop.yaml",
	"sim/worlds/explorebench_corridor.yaml",
	"sim/worlds/explorebench_room_with_corner.yaml",
};

static const char room4[] = "name room\n"
			    "start 1 2 90   # heading in degrees\n"
			    "wall 0 0 4 0\n"
			    "wall 4 0 4 4\n"
			    "\n"
			    "wall 4 4 0 4\n"
			    "wall 0 4 0 0\n";

static struct sim_world *parse(const char *text)
{
	struct sim_world *w = NULL;
	struct sim_diag d;
	int rc = sim_world_parse_text(text, strlen(text), "t.world", &w, &d);
	if (rc != NBV_OK) {
		char buf[400];
		fprintf(stderr, "%s\n", sim_diag_format(&d, buf, sizeof(buf)));
	}
	assert_int_equal(rc, NBV_OK);
	assert_non_null(w);
	return w;
}

static void test_parse_good(void **state)
{
	(void)state;
	struct sim_world *w = parse(room4);
	assert_string_equal(w->name, "room");
	assert_true(w->has_start);
	assert_true(fabs(w->start.x - 1.0) < 1e-12 && fabs(w->start.y - 2.0) < 1e-12);
	assert_true(fabs(w->start.theta - GEOM_PI / 2.0) < 1e-12);
	assert_int_equal(w->n_seg, 4);
	assert_int_equal(w->kind, SIM_WORLD_TEXT);
	assert_true(w->lo.x == 0.0 && w->hi.x == 4.0 && w->lo.y == 0.0 && w->hi.y == 4.0);
	/* raster: inside free, walls solid, beyond the walls outside */
	struct vec2 in = {2.0, 2.0}, on = {0.0, 2.0}, out = {-0.06, 2.0};
	assert_int_equal(sim_world_cell_at(w, in), SIM_CELL_FREE);
	assert_int_equal(sim_world_cell_at(w, on), SIM_CELL_SOLID);
	assert_int_equal(sim_world_cell_at(w, out), SIM_CELL_OUTSIDE);
	sim_world_free(w);

	/* a polygon adds its edges and a solid inside; CRLF and tabs are fine */
	w = parse("wall\t0 0 4 0\r\nwall 4 0 4 4\nwall 4 4 0 4\nwall 0 4 0 0\n"
		  "poly 1 1 2 1 2 2 1 2 # box\n");
	assert_int_equal(w->n_seg, 8);
	struct vec2 box = {1.5, 1.5};
	assert_int_equal(sim_world_cell_at(w, box), SIM_CELL_SOLID);
	assert_false(sim_world_is_free(w, box, 0.0));
	assert_false(w->has_start);
	assert_string_equal(w->name, "world");
	sim_world_free(w);

	/* a concave (L-shaped) polygon: only its inside is solid */
	w = parse("wall 0 0 6 0\nwall 6 0 6 6\nwall 6 6 0 6\nwall 0 6 0 0\n"
		  "poly 1 1 5 1 5 5 4 5 4 2 1 2\n");
	struct vec2 in1 = {4.5, 4.0}, in2 = {2.0, 1.5}, notch = {2.0, 4.0}, past = {5.5, 3.0};
	assert_int_equal(sim_world_cell_at(w, in1), SIM_CELL_SOLID);
	assert_int_equal(sim_world_cell_at(w, in2), SIM_CELL_SOLID);
	assert_int_equal(sim_world_cell_at(w, notch), SIM_CELL_FREE);
	assert_int_equal(sim_world_cell_at(w, past), SIM_CELL_FREE);
	sim_world_free(w);
}

static void test_default_start(void **state)
{
	(void)state;
	/* centre of the room is blocked by a box: the start must be free with clearance */
	struct sim_world *w = parse("wall 0 0 6 0\nwall 6 0 6 6\nwall 6 6 0 6\nwall 0 6 0 0\n"
				    "poly 2.5 2.5 3.5 2.5 3.5 3.5 2.5 3.5\n");
	assert_false(w->has_start);
	struct vec2 s = {w->start.x, w->start.y};
	assert_true(sim_world_is_free(w, s, SIM_WORLD_START_CLEAR_M));
	assert_int_equal(sim_world_cell_at(w, s), SIM_CELL_FREE);
	/* nearest the centre: just beyond the box plus clearance */
	double dc = hypot(s.x - 3.0, s.y - 3.0);
	assert_true(dc > 0.5 + SIM_WORLD_START_CLEAR_M - 0.06);
	assert_true(dc < 0.5 + SIM_WORLD_START_CLEAR_M + 0.2);
	sim_world_free(w);
}

struct bad_case {
	const char *text;
	unsigned line;
	const char *reason;
	int rc;
};

static const struct bad_case bad_cases[] = {
	{"wall 0 0 1\n", 1, "wall: expected 4 numbers, got 3", NBV_EPARSE},
	{"wall 0 0 1 0 5\n", 1, "wall: expected 4 numbers, got 5", NBV_EPARSE},
	{"name a\nname b\nwall 0 0 1 0\n", 2, "duplicate name", NBV_EPARSE},
	{"name\nwall 0 0 1 0\n", 1, "name: expected 1 word, got 0", NBV_EPARSE},
	{"name a b\n", 1, "name: expected 1 word, got 2", NBV_EPARSE},
	{"# c\n\nfoo 1 2\n", 3, "unknown statement 'foo'", NBV_EPARSE},
	{"WALL 0 0 1 0\n", 1, "unknown statement 'WALL'", NBV_EPARSE},
	{"wall 0 0 1 x\n", 1, "wall: argument 4 'x' is not a number", NBV_EPARSE},
	{"wall 0 0 1 1e\n", 1, "wall: argument 4 '1e' is not a number", NBV_EPARSE},
	{"wall 0 0 nan 0\n", 1, "wall: argument 3 'nan' is not a number", NBV_EPARSE},
	{"wall 0 0 inf 0\n", 1, "wall: argument 3 'inf' is not a number", NBV_EPARSE},
	{"wall 0 0 1e400 0\n", 1, "is not a number", NBV_EPARSE},
	{"wall 0 0 5000 0\n", 1, "wall: argument 3 out of range", NBV_EPARSE},
	{"wall 1 1 1 1\n", 1, "wall: zero length", NBV_EPARSE},
	{"poly 0 0 1 1 2\n", 1, "poly: odd number of coordinates (5)", NBV_EPARSE},
	{"poly 0 0 1 1\n", 1, "poly: needs at least 3 vertices, got 2", NBV_EPARSE},
	{"poly 0 0 1 1 2 2\n", 1, "poly: zero area", NBV_EPARSE},
	{"start 1 1\nwall 0 0 1 0\n", 1, "start: expected 3 numbers, got 2", NBV_EPARSE},
	{"start 0.5 0.5 0\nstart 1 1 0\n", 2, "duplicate start", NBV_EPARSE},
	{"start a 1 0\n", 1, "start: argument 1 'a' is not a number", NBV_EPARSE},
	{"# nothing\n\n", 0, "no wall or poly statement", NBV_EPARSE},
	{"", 0, "no wall or poly statement", NBV_EPARSE},
	{"name x\nstart 1 1 0\n", 0, "no wall or poly statement", NBV_EPARSE},
	{"wall 0 0 4 0\nwall 4 0 4 4\nwall 4 4 0 4\nwall 0 4 0 0\npoly 1 1 2 1 2 2 1 2\n"
	 "start 1.5 1.5 0\n",
	 6, "start (1.5, 1.5) is inside an obstacle", NBV_EPARSE},
	{"start 2 0 0\nwall 0 0 4 0\n", 1, "start (2, 0) is inside an obstacle", NBV_EPARSE},
};

static void test_parse_bad(void **state)
{
	(void)state;
	for (size_t k = 0; k < sizeof(bad_cases) / sizeof(bad_cases[0]); k++) {
		const struct bad_case *c = &bad_cases[k];
		struct sim_world *w = (struct sim_world *)1;
		struct sim_diag d;
		memset(&d, 0, sizeof(d));
		int rc = sim_world_parse_text(c->text, strlen(c->text), "bad.world", &w, &d);
		if (rc != c->rc || d.line != c->line || !strstr(d.reason, c->reason))
			fprintf(stderr, "case %zu: rc %d line %u reason '%s'\n", k, rc, d.line,
				d.reason);
		assert_int_equal(rc, c->rc);
		assert_null(w);
		assert_string_equal(d.file, "bad.world");
		assert_int_equal(d.line, c->line);
		assert_non_null(strstr(d.reason, c->reason));
	}
	/* the formatted message carries file:line: reason */
	struct sim_world *w;
	struct sim_diag d;
	const char *t = "wall 0 0 1 0\nbogus\n";
	assert_int_equal(sim_world_parse_text(t, strlen(t), "f.world", &w, &d), NBV_EPARSE);
	char buf[300];
	assert_string_equal(sim_diag_format(&d, buf, sizeof(buf)),
			    "f.world:2: unknown statement 'bogus'");
}

static void test_parse_limits(void **state)
{
	(void)state;
	struct sim_world *w;
	struct sim_diag d;
	/* a line longer than the limit */
	size_t n = SIM_WORLD_LINE_MAX + 10;
	char *buf = malloc(n + 20);
	assert_non_null(buf);
	memcpy(buf, "wall 0 0 1 0\n", 13);
	memset(buf + 13, ' ', n);
	memcpy(buf + 13 + n, "\n", 1);
	assert_int_equal(sim_world_parse_text(buf, 14 + n, "l.world", &w, &d), NBV_EPARSE);
	assert_int_equal(d.line, 2);
	assert_non_null(strstr(d.reason, "line longer than"));
	free(buf);
	/* a NUL byte inside a line */
	const char nul[] = "wall 0 0 1 0\nwall 0 0\0 2 2\n";
	assert_int_equal(sim_world_parse_text(nul, sizeof(nul) - 1, NULL, &w, &d), NBV_EPARSE);
	assert_int_equal(d.line, 2);
	assert_string_equal(d.file, "<buffer>");
	assert_non_null(strstr(d.reason, "NUL"));
	/* a buffer without a final newline and not NUL-terminated */
	const char room[] = "wall 0 0 4 0\nwall 4 0 4 4\nwall 4 4 0 4\nwall 0 4 0 0XXXX";
	assert_int_equal(sim_world_parse_text(room, sizeof(room) - 5, NULL, &w, &d), NBV_OK);
	assert_int_equal(w->n_seg, 4);
	sim_world_free(w);
	/* bad arguments */
	assert_int_equal(sim_world_parse_text(NULL, 0, NULL, &w, &d), NBV_EINVAL);
	assert_int_equal(sim_world_load("sim/worlds/no_such.world", &w, &d), NBV_ENOENT);
	assert_null(w);
	assert_non_null(strstr(d.reason, "cannot open"));
}

static void test_bundled_text_worlds(void **state)
{
	(void)state;
	for (size_t k = 0; k < sizeof(text_worlds) / sizeof(text_worlds[0]); k++) {
		struct sim_world *w;
		struct sim_diag d;
		int rc = sim_world_load(text_worlds[k], &w, &d);
		if (rc) {
			char buf[400];
			fprintf(stderr, "%s\n", sim_diag_format(&d, buf, sizeof(buf)));
		}
		assert_int_equal(rc, NBV_OK);
		assert_true(w->has_start);
		struct vec2 s = {w->start.x, w->start.y};
		assert_true(sim_world_is_free(w, s, 0.3));
		assert_int_equal(sim_world_cell_at(w, s), SIM_CELL_FREE);
		/* within LMS reach: no world is larger than 30 x 20 m */
		assert_true(w->hi.x - w->lo.x <= 30.0 && w->hi.y - w->lo.y <= 20.0);
		sim_world_free(w);
	}
}

static void test_bundled_maps(void **state)
{
	(void)state;
	static const struct {
		uint32_t w, h;
		double res;
	} dims[] = {{500, 500, 0.032}, {1000, 450, 0.04}, {800, 800, 0.025},
		    {250, 250, 0.1},   {250, 250, 0.1},   {250, 250, 0.1}};
	for (size_t k = 0; k < sizeof(map_worlds) / sizeof(map_worlds[0]); k++) {
		struct sim_world *w;
		struct sim_diag d;
		int rc = sim_world_load(map_worlds[k], &w, &d);
		if (rc) {
			char buf[400];
			fprintf(stderr, "%s\n", sim_diag_format(&d, buf, sizeof(buf)));
		}
		assert_int_equal(rc, NBV_OK);
		assert_int_equal(w->kind, SIM_WORLD_MAP);
		assert_int_equal(w->grid.w, dims[k].w);
		assert_int_equal(w->grid.h, dims[k].h);
		assert_true(fabs(w->grid.res_m - dims[k].res) < 1e-12);
		assert_false(w->has_start);
		struct vec2 s = {w->start.x, w->start.y};
		assert_int_equal(sim_world_cell_at(w, s), SIM_CELL_FREE);
		assert_true(w->n_seg > 4);
		/* closed: every ray from the start hits something within the map's size */
		double diag = hypot(w->grid.w * w->grid.res_m, w->grid.h * w->grid.res_m);
		for (int a = 0; a < 360; a += 5)
			assert_true(isfinite(sim_world_raycast(w, s, geom_deg2rad(a), diag)));
		sim_world_free(w);
	}
}

/* A 4 x 3 map: row 0 (top) = occupied, free, unknown, free; rows 1..2 free. */
static const char yaml_ok[] = "image: m.pgm\nresolution: 0.5\norigin: [ -1.0, 2.0, 0.0 ]\n"
			      "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

static void test_map_memory(void **state)
{
	(void)state;
	uint8_t pgm[64];
	int h = snprintf((char *)pgm, sizeof(pgm), "P5\n# comment\n4 3\n255\n");
	const uint8_t px[12] = {0, 254, 205, 254, 254, 254, 254, 254, 254, 254, 254, 254};
	memcpy(pgm + h, px, 12);
	struct sim_world *w;
	struct sim_diag d;
	int rc = sim_world_parse_map(yaml_ok, strlen(yaml_ok), "m.yaml", pgm, (size_t)h + 12,
				     "m.pgm", &w, &d);
	assert_int_equal(rc, NBV_OK);
	assert_int_equal(w->grid.w, 4);
	assert_int_equal(w->grid.h, 3);
	assert_string_equal(w->name, "m");
	/* pixel (col 0, row 0) is the top-left: grid cell (0, 2), centre (-0.75, 3.25) */
	struct vec2 tl = {-0.75, 3.25}, tr = {0.75, 3.25}, unk = {0.25, 3.25}, bl = {-0.75, 2.25};
	assert_int_equal(sim_world_cell_at(w, tl), SIM_CELL_SOLID);
	assert_int_equal(sim_world_cell_at(w, unk), SIM_CELL_SOLID); /* unknown = solid */
	assert_int_equal(sim_world_cell_at(w, tr), SIM_CELL_FREE);
	assert_int_equal(sim_world_cell_at(w, bl), SIM_CELL_FREE);
	/* ray from the bottom-left cell going up hits the occupied pixel's lower edge */
	double r = sim_world_raycast(w, bl, GEOM_PI / 2.0, 10.0);
	assert_true(fabs(r - 0.75) < 1e-9);
	/* going right: the image border at x = 1 */
	r = sim_world_raycast(w, bl, 0.0, 10.0);
	assert_true(fabs(r - 1.75) < 1e-9);
	sim_world_free(w);

	/* P2 (ASCII) with negate: 255 = occupied */
	const char *p2 = "P2 2 2 255\n255 0\n0 0\n";
	const char *yneg = "image: x.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: 1\n";
	rc = sim_world_parse_map(yneg, strlen(yneg), "n.yaml", (const uint8_t *)p2, strlen(p2),
				 NULL, &w, &d);
	assert_int_equal(rc, NBV_OK);
	struct vec2 c00 = {0.5, 1.5}, c11 = {1.5, 0.5};
	assert_int_equal(sim_world_cell_at(w, c00), SIM_CELL_SOLID);
	assert_int_equal(sim_world_cell_at(w, c11), SIM_CELL_FREE);
	sim_world_free(w);
}

/* What map_saver and hand-written map_server files look like: every one loads. */
static void test_map_yaml_syntax(void **state)
{
	(void)state;
	static const char *const ok[] = {
		"# map_saver\nimage: \"m.pgm\"\nresolution: 0.5 # m/px\norigin: [-1, 2, 0.0]\n"
		"negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
		"---\nimage: 'm.pgm'\nmode: trinary\nresolution: 5.0e-1\norigin:\n  - -1.0\n  - 2\n"
		"  - 0\nnegate: false\n",
		"{image: m.pgm, resolution: 0.5, origin: [-1.0, 2.0, 0], mode: scale}\n",
		"image: m.pgm\nresolution: \"0.5\"\norigin: [ -1.0 , 2.0 , 0.0 ]\nextra: {a: [1, "
		"2]}\n"
		"free_thresh: 0.1\n",
	};
	uint8_t pgm[64];
	int h = snprintf((char *)pgm, sizeof(pgm), "P5 4 3 255\n");
	memset(pgm + h, 254, 12);
	pgm[h] = 0;
	for (size_t k = 0; k < sizeof(ok) / sizeof(ok[0]); k++) {
		struct sim_world *w = NULL;
		struct sim_diag d;
		memset(&d, 0, sizeof(d));
		int rc = sim_world_parse_map(ok[k], strlen(ok[k]), "m.yaml", pgm, (size_t)h + 12,
					     "m.pgm", &w, &d);
		if (rc != NBV_OK)
			fprintf(stderr, "yaml %zu: %s:%u %s\n", k, d.file, d.line, d.reason);
		assert_int_equal(rc, NBV_OK);
		assert_true(fabs(w->grid.res_m - 0.5) < 1e-12);
		assert_true(fabs(w->grid.ox_m + 1.0) < 1e-12 && fabs(w->grid.oy_m - 2.0) < 1e-12);
		struct vec2 tl = {-0.75, 3.25}, tr = {0.75, 3.25};
		assert_int_equal(sim_world_cell_at(w, tl), SIM_CELL_SOLID);
		assert_int_equal(sim_world_cell_at(w, tr), SIM_CELL_FREE);
		sim_world_free(w);
	}
}

struct map_bad {
	const char *yaml;
	const char *pgm;
	size_t pgm_len; /* 0: strlen */
	const char *file;
	unsigned line;
	const char *reason;
	int rc;
};

#define Y_OK "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n"
#define P_OK "P5 2 1 255\n\xfe\xfe"

static const struct map_bad map_bad_cases[] = {
	{"image: m.pgm\norigin: [0, 0, 0]\n", P_OK, 0, "m.yaml", 0, "missing key 'resolution'",
	 NBV_EPARSE},
	{"resolution: 0.1\norigin: [0, 0, 0]\n", P_OK, 0, "m.yaml", 0, "missing key 'image'",
	 NBV_EPARSE},
	{"image: m.pgm\nresolution: 0.1\n", P_OK, 0, "m.yaml", 0, "missing key 'origin'",
	 NBV_EPARSE},
	{Y_OK "resolution: 0.2\n", P_OK, 0, "m.yaml", 4, "duplicate key 'resolution'", NBV_EPARSE},
	{"image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n", P_OK, 0, "m.yaml", 2,
	 "resolution: expected a number", NBV_EPARSE},
	{"image: m.pgm\nresolution: 0.1\norigin: 0, 0, 0\n", P_OK, 0, "m.yaml", 3,
	 "origin: expected [x, y, yaw]", NBV_EPARSE},
	{"image: m.pgm\nresolution: 0.1\norigin: [0, 0]\n", P_OK, 0, "m.yaml", 3,
	 "origin: expected 3 numbers", NBV_EPARSE},
	{"image: m.pgm\nresolution: 0.1\norigin: [0, a, 0]\n", P_OK, 0, "m.yaml", 3,
	 "origin: element 2", NBV_EPARSE},
	{"image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0.5]\n", P_OK, 0, "m.yaml", 3,
	 "non-zero yaw", NBV_EUNSUP},
	{Y_OK "negate: 2\n", P_OK, 0, "m.yaml", 4, "negate: expected 0 or 1", NBV_EPARSE},
	{Y_OK "occupied_thresh: 1.5\n", P_OK, 0, "m.yaml", 4, "occupied_thresh: expected",
	 NBV_EPARSE},
	{Y_OK "occupied_thresh: 0.2\nfree_thresh: 0.5\n", P_OK, 0, "m.yaml", 0,
	 "free_thresh 0.5 above occupied_thresh 0.2", NBV_EPARSE},
	{Y_OK "mode: raw\n", P_OK, 0, "m.yaml", 4, "mode: raw is not supported", NBV_EUNSUP},
	{Y_OK "mode: fancy\n", P_OK, 0, "m.yaml", 4, "mode: expected trinary or scale", NBV_EPARSE},
	{Y_OK "just text\n", P_OK, 0, "m.yaml", 4, "YAML syntax: could not find expected ':'",
	 NBV_EPARSE},
	{"- a\n- b\n", P_OK, 0, "m.yaml", 1, "expected 'key: value'", NBV_EPARSE},
	{"image: [m.pgm]\nresolution: 0.1\norigin: [0, 0, 0]\n", P_OK, 0, "m.yaml", 1,
	 "image: empty or too long", NBV_EPARSE},
	{"image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0, 0]\n", P_OK, 0, "m.yaml", 3,
	 "origin: expected 3 numbers", NBV_EPARSE},
	{"image: m.pgm\nresolution: 0.1\norigin: [0, 0\n", P_OK, 0, "m.yaml", 4, "YAML syntax",
	 NBV_EPARSE},
	{Y_OK, "P6 2 1 255\n\xfe\xfe\xfe\xfe\xfe\xfe", 0, "m.pgm", 1, "not a PGM", NBV_EPARSE},
	{Y_OK, "P5\n2\n", 0, "m.pgm", 3, "bad width or height", NBV_EPARSE},
	{Y_OK, "P5 0 1 255\n", 0, "m.pgm", 1, "size 0x1 outside", NBV_EPARSE},
	{Y_OK, "P5 9000 1 255\n", 0, "m.pgm", 1, "size 9000x1 outside", NBV_EPARSE},
	{Y_OK, "P5 2 1\n# c\n65535\n\xfe\xfe\xfe\xfe", 0, "m.pgm", 3, "16-bit PGM", NBV_EUNSUP},
	{Y_OK, "P5 2 1 0\n\xfe\xfe", 0, "m.pgm", 1, "bad maxval", NBV_EPARSE},
	{Y_OK, "P5 2 2 255\n\xfe\xfe", 0, "m.pgm", 0, "truncated pixel data: 2 of 4 bytes",
	 NBV_EPARSE},
	{Y_OK, "P5 2 1 100\n\xfe\xfe", 0, "m.pgm", 0, "above maxval", NBV_EPARSE},
	{Y_OK, "P5 2 1 255\n\x00\x00", 13, "m.pgm", 0, "no free pixel", NBV_EPARSE},
	{Y_OK, "P2 2 1 255\n254 x\n", 0, "m.pgm", 2, "bad pixel 1,0", NBV_EPARSE},
};

static void test_map_bad(void **state)
{
	(void)state;
	for (size_t k = 0; k < sizeof(map_bad_cases) / sizeof(map_bad_cases[0]); k++) {
		const struct map_bad *c = &map_bad_cases[k];
		struct sim_world *w = (struct sim_world *)1;
		struct sim_diag d;
		memset(&d, 0, sizeof(d));
		size_t pl = c->pgm_len ? c->pgm_len : strlen(c->pgm);
		int rc = sim_world_parse_map(c->yaml, strlen(c->yaml), "m.yaml",
					     (const uint8_t *)c->pgm, pl, "m.pgm", &w, &d);
		if (rc != c->rc || d.line != c->line || !strstr(d.reason, c->reason) ||
		    strcmp(d.file, c->file) != 0)
			fprintf(stderr, "map case %zu: rc %d %s:%u '%s'\n", k, rc, d.file, d.line,
				d.reason);
		assert_int_equal(rc, c->rc);
		assert_null(w);
		assert_string_equal(d.file, c->file);
		assert_int_equal(d.line, c->line);
		assert_non_null(strstr(d.reason, c->reason));
	}
}

/* The bucket walk must agree with a brute-force intersection over every segment. */
static double brute_ray(const struct sim_world *w, struct vec2 o, double a, double max_m)
{
	struct vec2 d = {cos(a) * max_m, sin(a) * max_m};
	double best = INFINITY;
	for (size_t k = 0; k < w->n_seg; k++) {
		double t;
		if (geom_ray_seg(o, d, w->seg[k].a, w->seg[k].b, &t))
			best = fmin(best, t * max_m);
	}
	return best;
}

static double brute_dist(const struct sim_world *w, struct vec2 p)
{
	double best = INFINITY;
	for (size_t k = 0; k < w->n_seg; k++)
		best = fmin(best, geom_seg_dist2(p, w->seg[k].a, w->seg[k].b));
	return sqrt(best);
}

static void check_against_brute(const char *path, int rays)
{
	struct sim_world *w;
	struct sim_diag d;
	assert_int_equal(sim_world_load(path, &w, &d), NBV_OK);
	struct rng r;
	rng_seed(&r, 42);
	int hits = 0;
	for (int k = 0; k < rays; k++) {
		struct vec2 o = {rng_range(&r, w->lo.x - 1.0, w->hi.x + 1.0),
				 rng_range(&r, w->lo.y - 1.0, w->hi.y + 1.0)};
		double a = rng_range(&r, -GEOM_PI, GEOM_PI);
		double fast = sim_world_raycast(w, o, a, 8.0);
		double slow = brute_ray(w, o, a, 8.0);
		if (isfinite(slow)) {
			hits++;
			assert_true(isfinite(fast));
			assert_true(fabs(fast - slow) < 1e-9);
		} else {
			assert_true(!isfinite(fast));
		}
		double dd = sim_world_obstacle_dist(w, o, 1e9);
		assert_true(fabs(dd - brute_dist(w, o)) < 1e-9);
	}
	assert_true(hits > rays / 4);
	sim_world_free(w);
}

static void test_raycast_vs_brute(void **state)
{
	(void)state;
	check_against_brute("sim/worlds/office.world", 3000);
	check_against_brute("sim/worlds/cluttered_hall.world", 3000);
	check_against_brute("sim/worlds/explorebench_loop.yaml", 500);
	check_against_brute("sim/worlds/stage_cave.yaml", 1500);
	check_against_brute("sim/worlds/stage_hospital_section.yaml", 1500);
}

static void test_raycast_square(void **state)
{
	(void)state;
	struct sim_world *w = parse(room4);
	struct vec2 o = {1.0, 2.0};
	assert_true(fabs(sim_world_raycast(w, o, 0.0, 10.0) - 3.0) < 1e-12);
	assert_true(fabs(sim_world_raycast(w, o, GEOM_PI, 10.0) - 1.0) < 1e-12);
	assert_true(fabs(sim_world_raycast(w, o, GEOM_PI / 2.0, 10.0) - 2.0) < 1e-12);
	assert_true(fabs(sim_world_raycast(w, o, GEOM_PI / 4.0, 10.0) - 2.0 * sqrt(2.0)) < 1e-12);
	/* beyond max: none */
	assert_true(!isfinite(sim_world_raycast(w, o, 0.0, 2.9)));
	/* from outside, towards the room, and away from it */
	struct vec2 out = {-3.0, 2.0};
	assert_true(fabs(sim_world_raycast(w, out, 0.0, 10.0) - 3.0) < 1e-12);
	assert_true(!isfinite(sim_world_raycast(w, out, GEOM_PI, 100.0)));
	/* nearest obstacle */
	assert_true(fabs(sim_world_obstacle_dist(w, o, 10.0) - 1.0) < 1e-12);
	struct vec2 far = {10.0, 2.0};
	assert_true(fabs(sim_world_obstacle_dist(w, far, 100.0) - 6.0) < 1e-12);
	assert_true(!isfinite(sim_world_obstacle_dist(w, far, 5.0)));
	assert_true(sim_world_is_free(w, o, 0.9));
	assert_false(sim_world_is_free(w, o, 1.1));
	sim_world_free(w);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_parse_good),          cmocka_unit_test(test_default_start),
		cmocka_unit_test(test_parse_bad),           cmocka_unit_test(test_parse_limits),
		cmocka_unit_test(test_bundled_text_worlds), cmocka_unit_test(test_bundled_maps),
		cmocka_unit_test(test_map_memory),          cmocka_unit_test(test_map_bad),
		cmocka_unit_test(test_map_yaml_syntax),     cmocka_unit_test(test_raycast_vs_brute),
		cmocka_unit_test(test_raycast_square),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
