#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "sim/plot.h"
#include "tests/support/xml_check.h"

/* Render into a malloc'ed NUL-terminated string (caller frees). */
static char *render(const struct sim_plot *p, const struct sim_plot_series *s, size_t n, int *rc)
{
	char *buf = NULL;
	size_t len = 0;
	FILE *f = open_memstream(&buf, &len);
	assert_non_null(f);
	*rc = sim_plot_svg(f, p, s, n);
	assert_int_equal(fclose(f), 0);
	return buf;
}

static void test_nice_step(void **state)
{
	(void)state;
	static const struct {
		double range;
		unsigned ticks;
		double step;
	} t[] = {
		{1.0, 5, 0.2},    {100.0, 8, 20.0}, {37.0, 8, 5.0},  {0.9, 5, 0.2},
		{250.0, 8, 50.0}, {7.0, 1, 10.0},   {1e-3, 5, 2e-4},
	};
	for (size_t i = 0; i < sizeof(t) / sizeof(t[0]); i++)
		assert_true(fabs(sim_plot_nice_step(t[i].range, t[i].ticks) - t[i].step) <
			    1e-9 * t[i].step);
	assert_true(sim_plot_nice_step(0.0, 5) == 1.0);
	assert_true(sim_plot_nice_step(-3.0, 5) == 1.0);
	assert_true(sim_plot_nice_step(NAN, 5) == 1.0);
	assert_true(sim_plot_nice_step(10.0, 0) == 10.0);
}

static void test_chart(void **state)
{
	(void)state;
	double x1[] = {0, 10, 20, 37.5}, y1[] = {0.1, 0.5, NAN, 0.95};
	double x2[] = {0, 5}, y2[] = {0.2, 1.7}; /* above the fixed range: clipped */
	struct sim_plot_series s[2] = {{x1, y1, 4, "j <best>", "#1f77b4"},
				       {x2, y2, 2, "gb & co", "#ff7f0e"}};
	struct sim_plot p;
	sim_plot_init(&p, "office: coverage", "distance travelled (m)", "coverage");
	p.y_min = 0.0;
	p.y_max = 1.0;
	p.ref_y[0] = 0.9;
	p.n_refs = 1;
	int rc;
	char *svg = render(&p, s, 2, &rc);
	assert_int_equal(rc, NBV_OK);
	size_t len = strlen(svg);
	assert_true(xml_check(svg, len, NULL));
	assert_int_equal(xml_count(svg, len, "polyline"), 2);
	assert_int_equal(xml_count(svg, len, "circle"), 2); /* end dots */
	/* labels escaped; the NaN point skipped (three points in the first polyline) */
	assert_non_null(strstr(svg, "j &lt;best&gt;"));
	assert_non_null(strstr(svg, "gb &amp; co"));
	assert_null(strstr(svg, "nan"));
	const char *pl = strstr(svg, "points=\"");
	assert_non_null(pl);
	const char *end = strchr(pl + 8, '"');
	size_t spaces = 0;
	for (const char *c = pl + 8; c < end; c++)
		spaces += *c == ' ';
	assert_int_equal(spaces, 2);
	/* automatic x axis: 0 .. 40 in steps of 5; fixed y: 0 .. 1 by 0.2 */
	assert_non_null(strstr(svg, ">40</text>"));
	assert_null(strstr(svg, ">45</text>"));
	assert_non_null(strstr(svg, ">0.8</text>"));
	assert_non_null(strstr(svg, ">1.0</text>"));
	assert_non_null(strstr(svg, "stroke-dasharray")); /* the 0.9 mark */
	/* the clipped point lies on the top edge of the plot area (y = 34 px) */
	assert_non_null(strstr(svg, ",34.0\""));
	free(svg);
}

static void test_empty_and_errors(void **state)
{
	(void)state;
	struct sim_plot p;
	sim_plot_init(&p, NULL, NULL, NULL);
	int rc;
	char *svg = render(&p, NULL, 0, &rc);
	assert_int_equal(rc, NBV_OK);
	assert_true(xml_check(svg, strlen(svg), NULL));
	assert_int_equal(xml_count(svg, strlen(svg), "polyline"), 0);
	free(svg);
	struct sim_plot_series bad = {NULL, NULL, 3, "x", "red"};
	svg = render(&p, &bad, 1, &rc);
	assert_int_equal(rc, NBV_EINVAL);
	free(svg);
	p.x_max = INFINITY;
	svg = render(&p, NULL, 0, &rc);
	assert_int_equal(rc, NBV_EINVAL);
	free(svg);
	assert_int_equal(sim_plot_svg(NULL, &p, NULL, 0), NBV_EINVAL);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_nice_step),
		cmocka_unit_test(test_chart),
		cmocka_unit_test(test_empty_and_errors),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
