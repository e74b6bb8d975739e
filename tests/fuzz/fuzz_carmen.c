/* libFuzzer target: CARMEN log lines (drivers/carmen.h). */
#include <stddef.h>
#include <stdint.h>

#include "drivers/carmen.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static struct carmen_record rec;
	static struct scan s;
	if (carmen_parse_line((const char *)data, size, &rec) == CARMEN_FLASER)
		(void)carmen_laser_to_scan(&rec.u.laser, 81.9, 8.0, &s);
	return 0;
}
