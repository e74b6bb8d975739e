/*
 * libFuzzer target for the CANopen decoders: SDO responses (upload and download, with
 * short DLCs), EMCY frames and the CiA 402 statusword decoder. The first two bytes
 * choose the COB-id, the third the DLC; the rest is the payload.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"
#include "drivers/canopen.h"
#include "drivers/cia402.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	if (size < 3)
		return 0;
	struct canlink_frame f;
	memset(&f, 0, sizeof f);
	f.id = (uint32_t)(data[0] | data[1] << 8) & 0x7FFu;
	f.dlc = data[2] % 9u;
	size_t n = size - 3 < 8 ? size - 3 : 8;
	memcpy(f.data, data + 3, n);
	uint16_t idx = (uint16_t)(f.data[1] | f.data[2] << 8);
	for (int up = 0; up < 2; up++) {
		uint32_t v = 0, ab = 0;
		unsigned sz = 0;
		int rc = canopen_sdo_decode(&f, up, idx, f.data[3], &v, &sz, &ab);
		if (rc == NBV_OK && up && (sz < 1 || sz > 4 || sz + 4u > f.dlc))
			abort();
		if (rc == NBV_OK && up && sz < 4 && (v >> (8 * sz)) != 0)
			abort();
		if (rc != NBV_OK && rc != 1 && rc != NBV_EPROTO && rc != NBV_EUNSUP)
			abort();
		(void)canopen_sdo_decode(&f, up, (uint16_t)~idx, 0, &v, &sz, &ab);
	}
	struct canopen_emcy e;
	uint8_t node = 0;
	if (canopen_emcy_decode(&f, &node, &e) == NBV_OK) {
		if (node < 1 || node > 127)
			abort();
		(void)canopen_emcy_text(e.code);
	}
	enum cia402_state st = cia402_decode((uint16_t)(f.data[0] | f.data[1] << 8));
	bool wait;
	(void)cia402_next_controlword(st, &wait);
	if (!cia402_state_name(st))
		abort();
	return 0;
}
