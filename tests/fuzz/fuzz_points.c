/* libFuzzer: point lists (sim/textio.h sim_points_parse). */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "sim/textio.h"
#include "sim/world.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static struct vec2 xy[256];
	static double z[256];
	struct sim_diag d;
	size_t n = 0;
	int rc = sim_points_parse((const char *)data, size, "fuzz.txt", xy, z, 256, &n, &d);
	if (n > 256)
		__builtin_trap();
	/* what is accepted is finite numbers only */
	for (size_t i = 0; rc == 0 && i < n; i++) {
		if (!isfinite(xy[i].x) || !isfinite(xy[i].y) || !isfinite(z[i]))
			__builtin_trap();
	}
	return 0;
}
