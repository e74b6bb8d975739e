/*
 * libFuzzer target for the configuration parser: any byte string is parsed on top of
 * the defaults; the parser must never crash, and whatever it accepts must print and
 * parse back to the same values.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"
#include "firmware/config.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static struct nbv_config a, b;

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	char err[CFG_ERR_MAX];
	if (cfg_defaults(&a) != NBV_OK)
		abort();
	int rc = cfg_parse_buffer(&a, "fuzz", (const char *)data, size, err, sizeof err);
	if (rc != NBV_OK) {
		if (strncmp(err, "fuzz:", 5) != 0)
			abort(); /* every error names the file and line */
		return 0;
	}
	(void)cfg_validate(&a, err, sizeof err);
	char *text = NULL;
	size_t len = 0;
	FILE *fp = open_memstream(&text, &len);
	if (!fp)
		return 0;
	cfg_print(&a, fp);
	fclose(fp);
	if (cfg_defaults(&b) != NBV_OK ||
	    cfg_parse_buffer(&b, "printed", text, len, err, sizeof err) != NBV_OK)
		abort();
	for (size_t i = 0; i < cfg_table_len; i++) {
		char va[CFG_STR_MAX], vb[CFG_STR_MAX];
		cfg_format_value(&a, &cfg_table[i], va, sizeof va);
		cfg_format_value(&b, &cfg_table[i], vb, sizeof vb);
		if (strcmp(va, vb) != 0)
			abort();
	}
	free(text);
	return 0;
}
