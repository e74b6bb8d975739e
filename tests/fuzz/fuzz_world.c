/* libFuzzer: the world text parser (sim_world_parse_text) and the structures it builds. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "sim/metrics.h"
#include "sim/world.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct sim_world *w;
	struct sim_diag d;
	if (sim_world_parse_text((const char *)data, size, "fuzz.world", &w, &d) != 0)
		return 0;
	/* a loaded world must answer queries anywhere without faults */
	struct vec2 s = {w->start.x, w->start.y};
	for (int k = 0; k < 16; k++) {
		double r = sim_world_raycast(w, s, k * (2.0 * GEOM_PI / 16.0), 30.0);
		if (!(r >= 0.0))
			__builtin_trap();
	}
	(void)sim_world_obstacle_dist(w, s, 1e9);
	/* coverage on small rasters only: a big world's flood fill just slows the fuzzer */
	struct sim_coverage c;
	if ((size_t)w->grid.w * w->grid.h <= (1u << 18) && sim_cov_init(&c, w, w->start) == 0) {
		sim_cov_add_ray(&c, s, 0.3, 8.0);
		sim_cov_free(&c);
	}
	sim_world_free(w);
	return 0;
}
