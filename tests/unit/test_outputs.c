/* Output formats: map.txt reparses, map.svg is well-formed, the JSON writer is strict. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "core/pmap.h"
#include "firmware/atomic.h"
#include "firmware/config.h"
#include "firmware/jsonw.h"
#include "firmware/outputs.h"
#include "tests/support/json_check.h"
#include "tests/support/xml_check.h"

static struct pmap map;
static struct atomic_file af;
static struct nbv_config cfg;
static char path[128];
static char text[4 << 20];

static size_t slurp(const char *p)
{
	FILE *fp = fopen(p, "rb");
	assert_non_null(fp);
	size_t n = fread(text, 1, sizeof text - 1, fp);
	fclose(fp);
	text[n] = '\0';
	return n;
}

static void fill_map(uint32_t n)
{
	pmap_init(&map, 0);
	for (uint32_t i = 0; i < n; i++)
		assert_true(pmap_add(&map, 0.01 * i - 3.0, sin(i * 0.1) * 2.0, 0.002 + 1e-5 * i) >=
			    0);
}

static void test_map_txt_reparses(void **state)
{
	(void)state;
	fill_map(5000);
	assert_int_equal(cfg_defaults(&cfg), NBV_OK);
	snprintf(path, sizeof path, "/tmp/nbv_test_map_%d.txt", (int)getpid());
	assert_int_equal(out_map_txt(&af, path, &map, &cfg, 7), NBV_OK);
	size_t len = slurp(path);
	assert_true(len > 5000 * 20);
	unsigned header_points = 0, step = 0, params = 0;
	uint32_t k = 0;
	char *save = NULL;
	for (char *line = strtok_r(text, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
		if (line[0] == '#') {
			sscanf(line, "# points: %u", &header_points);
			sscanf(line, "# step: %u", &step);
			params += strncmp(line, "# param ", 8) == 0;
			assert_int_equal(k, 0); /* the header comes first */
			continue;
		}
		double x, y, s;
		char extra;
		assert_int_equal(sscanf(line, "%lf %lf %lf %c", &x, &y, &s, &extra), 3);
		assert_true(k < map.n);
		assert_true(fabs(x - map.pts[k].x) <= 5e-7 && fabs(y - map.pts[k].y) <= 5e-7);
		assert_true(fabs(s - map.pts[k].sigma) <= 5e-7);
		k++;
	}
	assert_int_equal(k, 5000);
	assert_int_equal(header_points, 5000);
	assert_int_equal(step, 7);
	assert_int_equal(params, cfg_table_len);
	unlink(path);
}

static void test_svg_well_formed(void **state)
{
	(void)state;
	fill_map(2000);
	static const struct vec2 wa[] = {{-4, -3}, {6, -3}}, wb[] = {{6, -3}, {6, 4}};
	static const struct vec2 trail[] = {{0, 0}, {1, 0.5}, {2, 1}};
	static const struct out_cand cands[] = {
		{{1, 1}, true, false, 120, 30, 1.4, 250.5, -100.2, "ok"},
		{{2, 1}, true, true, 100, 50, 2.2, 400, -150, "ok"},
		{{-1, 1}, false, false, 0, 0, 0, 0, 0, "path_blocked"},
		{{NAN, 1}, false, false, 0, 0, 0, 0, 0, "target_<unknown>&"},
	};
	struct out_scene sc;
	memset(&sc, 0, sizeof sc);
	sc.map = &map;
	sc.wall_a = wa;
	sc.wall_b = wb;
	sc.n_walls = 2;
	sc.path = trail;
	sc.n_path = 3;
	sc.true_path = trail;
	sc.n_true_path = 3;
	sc.obs = trail;
	sc.n_obs = 3;
	sc.cands = cands;
	sc.n_cands = 4;
	sc.robot = pose_make(2, 1, 0.5);
	sc.robot_radius_m = 0.35;
	snprintf(sc.legend[0], OUT_LEGEND_CHARS, "world <office> & \"friends\"");
	snprintf(sc.legend[1], OUT_LEGEND_CHARS, "step 3");
	sc.n_legend = 2;
	snprintf(path, sizeof path, "/tmp/nbv_test_map_%d.svg", (int)getpid());
	assert_int_equal(out_svg(&af, path, &sc), NBV_OK);
	size_t len = slurp(path);
	size_t n_el = 0;
	assert_true(xml_check(text, len, &n_el));
	assert_true(n_el > 20);
	/* 3 positions + 3 drawn candidates (NaN skipped) + the robot */
	assert_int_equal(xml_count(text, len, "circle"), 7);
	assert_int_equal(xml_count(text, len, "polyline"), 2);
	assert_non_null(strstr(text, "world &lt;office&gt; &amp; &quot;friends&quot;"));
	assert_non_null(strstr(text, "J -150.0"));
	/* the map path has one dot per point */
	size_t dots = 0;
	for (const char *p = strstr(text, "id=\"map\""); p && (p = strstr(p, "h0")); p += 2)
		dots++;
	assert_int_equal(dots, 2000);
	/* the checker itself rejects broken XML */
	assert_false(xml_check("<a><b></a></b>", 14, NULL));
	assert_false(xml_check("<a x=1/>", 8, NULL));
	assert_false(xml_check("<a>&bogus;</a>", 14, NULL));
	assert_false(xml_check("<a/><b/>", 8, NULL));
	assert_false(xml_check("<a>", 3, NULL));
	assert_true(xml_check("<a x='1'><!-- c --><b/>t&amp;</a>", 33, NULL));
	/* an empty scene still makes a valid picture */
	memset(&sc, 0, sizeof sc);
	assert_int_equal(out_svg(&af, path, &sc), NBV_OK);
	len = slurp(path);
	assert_true(xml_check(text, len, NULL));
	unlink(path);
}

static void test_jsonw(void **state)
{
	(void)state;
	char buf[512];
	struct jsonw w;
	jw_init(&w, buf, sizeof buf);
	jw_obj(&w, NULL);
	jw_int(&w, "step", 3);
	jw_num(&w, "x", 1.25);
	jw_num(&w, "nan", NAN);
	jw_fixed(&w, "inf", INFINITY, 3);
	jw_fixed(&w, "f", 2.0 / 3.0, 4);
	jw_str(&w, "s", "quote\" back\\ nl\n tab\t ctl\x01");
	jw_str(&w, "null", NULL);
	jw_bool(&w, "b", true);
	jw_arr(&w, "list");
	for (int i = 0; i < 3; i++) {
		jw_obj(&w, NULL);
		jw_num(&w, "i", i);
		jw_end(&w);
	}
	jw_end(&w);
	jw_arr(&w, "empty");
	jw_end(&w);
	jw_end(&w);
	long n = jw_finish(&w);
	assert_true(n > 0);
	assert_true(json_check(buf, (size_t)n));
	assert_non_null(strstr(buf, "\"nan\":null,\"inf\":null,\"f\":0.6667"));
	assert_non_null(strstr(buf, "\"s\":\"quote\\\" back\\\\ nl\\n tab\\t ctl\\u0001\""));
	size_t vl = 0;
	const char *v = json_find_key(buf, (size_t)n, "step", &vl);
	assert_non_null(v);
	assert_int_equal(vl, 1);
	assert_int_equal(v[0], '3');
	/* misuse and overflow are reported, never a broken text */
	jw_init(&w, buf, sizeof buf);
	jw_obj(&w, NULL);
	jw_num(&w, NULL, 1); /* value without a key inside an object */
	assert_int_equal(jw_finish(&w), NBV_EINVAL);
	jw_init(&w, buf, sizeof buf);
	jw_obj(&w, NULL);
	assert_int_equal(jw_finish(&w), NBV_EINVAL); /* unclosed */
	char small[16];
	jw_init(&w, small, sizeof small);
	jw_obj(&w, NULL);
	jw_str(&w, "long", "this does not fit");
	jw_end(&w);
	assert_int_equal(jw_finish(&w), NBV_EFULL);
	/* the validator rejects what JSON forbids */
	static const char *const bad[] = {"{\"a\":1,}", "[1 2]", "{\"a\":NaN}", "{a:1}",
					  "\"\x01\"",   "[01]",  "{\"a\":1}x",  "[1.]",
					  "\"\\q\"",    ""};
	for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++)
		assert_false(json_check(bad[i], strlen(bad[i])));
	static const char *const good[] = {
		"{}", "[]", "0", "-1.5e-3", "\"\\u00e9\"", " {\"a\" : [true, false, null]} "};
	for (size_t i = 0; i < sizeof good / sizeof good[0]; i++)
		assert_true(json_check(good[i], strlen(good[i])));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_map_txt_reparses),
		cmocka_unit_test(test_svg_well_formed),
		cmocka_unit_test(test_jsonw),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
