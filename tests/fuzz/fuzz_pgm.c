/*
 * libFuzzer (fuzz_pgm): map_server YAML + PGM parsing (sim_world_parse_map). Input layout: the
 * first byte is the YAML length n (0..255), then n bytes of YAML, then the PGM bytes.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "sim/world.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	if (size < 1)
		return 0;
	size_t n = data[0];
	if (n > size - 1)
		n = size - 1;
	const char *yaml = (const char *)data + 1;
	const uint8_t *pgm = data + 1 + n;
	struct sim_world *w;
	struct sim_diag d;
	if (sim_world_parse_map(yaml, n, "fuzz.yaml", pgm, size - 1 - n, "fuzz.pgm", &w, &d) != 0)
		return 0;
	struct vec2 s = {w->start.x, w->start.y};
	if (sim_world_cell_at(w, s) != SIM_CELL_FREE)
		__builtin_trap(); /* the default start must be free */
	for (int k = 0; k < 8; k++)
		(void)sim_world_raycast(w, s, k * (GEOM_PI / 4.0), 30.0);
	sim_world_free(w);
	return 0;
}
