/*
 * libFuzzer target for the checkpoint parser (firmware/checkpoint.h). Each input is
 * parsed twice: as given (header, length and CRC checks), and with its length field
 * and CRC trailer rewritten to match, so the fuzzer reaches the section parsers behind
 * the CRC. The parser must never crash, and whatever it accepts must be in range.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/mapper.h"
#include "core/nbv_err.h"
#include "firmware/checkpoint.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static struct mapper mp;
static bool ready;
static struct ckpt_state st;
static struct vec2 paths[3][64];
static uint8_t seen[CKPT_SEEN_BYTES];
static uint8_t buf[1u << 20];

static void parse(const uint8_t *p, size_t n)
{
	char err[256];
	memset(&st, 0, sizeof st);
	st.mp = &mp;
	st.est = paths[0];
	st.tru = paths[1];
	st.obs = paths[2];
	st.path_cap = 64;
	st.seen = seen;
	int rc = ckpt_parse(p, n, &st, err, sizeof err);
	if (rc != NBV_OK) {
		if (rc != NBV_EPARSE || err[0] == '\0')
			abort(); /* every rejection says why */
		return;
	}
	if (st.config_len >= CKPT_CONFIG_MAX || st.n_est > 64 || st.n_true > 64 || st.n_obs > 64 ||
	    mp.global.n > mp.global.cap || !isfinite(mp.pose.x) || st.steps != mp.step)
		abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	if (!ready) {
		struct mapper_params prm;
		mapper_params_default(&prm);
		if (mapper_init(&mp, &prm, (struct pose2){0, 0, 0}) != NBV_OK)
			abort();
		ready = true;
	}
	parse(data, size);
	if (size < CKPT_HEADER || size + 4 > sizeof buf)
		return 0;
	/* the same bytes with a matching length and CRC */
	memcpy(buf, data, size);
	uint64_t plen = size - CKPT_HEADER;
	for (int i = 0; i < 8; i++)
		buf[16 + i] = (uint8_t)(plen >> (8 * i));
	uint32_t crc = ckpt_crc32(buf, size);
	for (int i = 0; i < 4; i++)
		buf[size + (size_t)i] = (uint8_t)(crc >> (8 * i));
	parse(buf, size + 4);
	return 0;
}
