/*
 * libFuzzer (fuzz_map_yaml): the map_server YAML reader (libyaml under sim/world.c) on its
 * own. The whole input is the YAML; the image is a fixed valid 4 x 3 PGM, so every input
 * that parses builds a world.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "sim/world.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static const uint8_t pgm[] = "P5 4 3 255\n\x00\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe";
	struct sim_world *w;
	struct sim_diag d;
	memset(&d, 0, sizeof d);
	int rc = sim_world_parse_map((const char *)data, size, "fuzz.yaml", pgm, sizeof pgm - 1,
				     "fuzz.pgm", &w, &d);
	if (rc != 0) {
		if (w != NULL || d.reason[0] == '\0')
			__builtin_trap(); /* an error always says why and returns no world */
		return 0;
	}
	sim_world_free(w);
	return 0;
}
