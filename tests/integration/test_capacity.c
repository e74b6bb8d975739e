/*
 * The compile-time capacities at the mission level (issue 18 item 3): reaching one is a
 * reported, graceful end or warning, never a crash or a silent drop.
 *  - the point map's budget (map_points_max): the mission ends as map_full, exit 0, the
 *    refused points are counted and the map holds exactly the budget;
 *  - the raster's extent (2048 cells a side centred on the start; 0.02 m cells give
 *    41 m, less than the 40 m corridor seen from its end): the writes beyond it are
 *    counted, the mission still ends by a mapper rule inside the extent (the edge is no
 *    frontier, so it does not chase space it cannot map).
 * Both run the simulator deterministically (fixed seed, the mission's own clock).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "core/raster.h"
#include "firmware/cmd.h"
#include "firmware/mission.h"
#include "tests/support/mission_check.h"

static struct nbv_config cfg;
static struct mission_summary sum;

static void set(const char *name, const char *value)
{
	char err[CFG_ERR_MAX];
	if (cfg_set(&cfg, name, value, "test_capacity", CFG_FROM_FILE, 0, err, sizeof err) !=
	    NBV_OK)
		fail_msg("%s", err);
}

static void base_config(const char *world, const char *steps)
{
	assert_int_equal(cfg_defaults(&cfg), NBV_OK);
	set("world", world);
	set("step_limit", steps);
	set("seed", "1");
	set("quiet", "true");
	set("outputs", "false");
}

static void test_point_budget_ends_map_full(void **state)
{
	(void)state;
	base_config("sim/worlds/office.world", "20");
	set("map_points_max", "300"); /* the office's first step alone has about 150 */
	memset(&sum, 0, sizeof sum);
	int code = mission_case_run_config(&cfg, &sum);
	assert_int_equal(code, NBV_EXIT_OK);
	assert_string_equal(sum.end, "map_full");
	/* full at 300; the clustering after the insert may have merged a pair or two */
	assert_true(sum.map_points <= 300 && sum.map_points >= 295);
	assert_true(sum.points_dropped > 0); /* counted, not silently lost */
	assert_non_null(strstr(sum.message, "map_points_max"));
	assert_int_equal(sum.raster_dropped, 0);
}

static void test_raster_extent_counted(void **state)
{
	(void)state;
	base_config("sim/worlds/long_corridor.world", "30");
	set("raster_cell_m", "0.02"); /* 2048 x 0.02 = 41 m centred on the start at x = 1 */
	memset(&sum, 0, sizeof sum);
	int code = mission_case_run_config(&cfg, &sum);
	assert_int_equal(code, NBV_EXIT_OK);
	assert_true(strcmp(sum.end, "error") != 0);
	assert_true(sum.raster_dropped > 0); /* the corridor beyond x = 21.5 m */
	assert_int_equal(sum.points_dropped, 0);
	/* the point map is not bound by the raster: walls beyond the edge are still mapped */
	struct mapper *m = mission_mapper();
	assert_non_null(m);
	double edge = m->ras.origin_x + RASTER_DIM * m->ras.cell_m;
	uint32_t beyond = 0;
	for (uint32_t i = 0; i < m->global.n; i++)
		beyond += m->global.pts[i].x > edge ? 1u : 0u;
	assert_true(beyond > 0);
	/* nothing beyond the edge is known free */
	assert_true(m->ras.bb_x1 < (int32_t)RASTER_DIM);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_point_budget_ends_map_full),
		cmocka_unit_test(test_raster_extent_counted),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
