/*
 * libFuzzer (fuzz_rosbag): the ROS bag reader (drivers/rosbag.h) on a memory image: the
 * header, chunks (none/bz2/lz4), records, the index check, and the message decoders on
 * every message it yields.
 */
#include <stddef.h>
#include <stdint.h>

#include "drivers/rosbag.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static struct rosbag_reader r;
	static struct rosbag_scan s;
	if (rosbag_open(&r, NULL, data, size) != 0) {
		if (r.err[0] == '\0')
			__builtin_trap(); /* every refusal says why */
		return 0;
	}
	struct rosbag_msg m;
	int rc;
	for (unsigned k = 0; k < 100000u && (rc = rosbag_next(&r, &m)) == 1; k++) {
		if (m.len > ROSBAG_CHUNK_MAX)
			__builtin_trap(); /* a message lies inside its chunk */
		struct rostime t;
		struct pose2 p;
		(void)rosbag_decode_scan(m.data, m.len, &s);
		(void)rosbag_decode_odom(m.data, m.len, &t, &p, NULL, 0);
		(void)rosbag_decode_pose_stamped(m.data, m.len, &t, &p);
		(void)rosbag_decode_tf(m.data, m.len, "odom", "base_link", &t, &p);
	}
	rosbag_close(&r);
	return 0;
}
