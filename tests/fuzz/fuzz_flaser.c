/* libFuzzer: CARMEN FLASER lines and point lists (sim/textio.h). */
#include <stddef.h>
#include <stdint.h>

#include "core/scan.h"
#include "sim/textio.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static struct sim_flaser f;
	struct sim_diag d;
	if (sim_flaser_parse((const char *)data, size, 8.0, 8.183, &f, &d) == 0) {
		/* what parses must format and parse back to the same beams */
		static char line[SIM_FLASER_LINE_MAX * 2];
		static struct sim_flaser g;
		int n = sim_flaser_format(line, sizeof(line), &f.scan, 8.183, f.laser, f.odom,
					  f.logger_t_s, f.host);
		if (n > 0 && sim_flaser_parse(line, (size_t)n, 8.0, 8.183, &g, &d) == 0 &&
		    g.scan.n_beams != f.scan.n_beams)
			__builtin_trap();
	}
	static struct vec2 xy[256];
	static double z[256];
	size_t n;
	(void)sim_points_parse((const char *)data, size, "fuzz.txt", xy, z, 256, &n, &d);
	return 0;
}
