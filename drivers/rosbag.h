/*
 * ROS bag files, format 2.0 (rosbag 1.x; http://wiki.ros.org/Bags/Format/2.0): the
 * reader behind `nbvmap match --bag`, and the constants the writer
 * (firmware/bag_write.h) shares.
 *
 * Grammar (all integers little-endian):
 *   bag      := "#ROSBAG V2.0\n" record*
 *   record   := header_len:u32 header data_len:u32 data
 *   header   := field*          (header_len bytes)
 *   field    := field_len:u32 name "=" value   (value: field_len - len(name) - 1 bytes)
 *   op (u8 field "op"): 0x03 bag header (index_pos u64, conn_count u32, chunk_count u32;
 *     data: padding to 4096 bytes), 0x05 chunk (compression "none" | "bz2" | "lz4",
 *     size u32 = uncompressed data length; data: records 0x07 and 0x02), 0x07 connection
 *     (conn u32, topic; data: a header of topic, type, md5sum, message_definition...),
 *     0x02 message data (conn u32, time u64 = sec u32 then nsec u32; data: the
 *     serialized message), 0x04 index data (ver 1, conn, count; data: count x (time u64,
 *     offset u32)), 0x06 chunk info (ver 1, chunk_pos u64, start_time, end_time, count;
 *     data: count x (conn u32, count u32)).
 *   Layout: chunks (each followed by its index data records) from byte 4117, then at
 *   index_pos the connection records and chunk info records.
 *   lz4 chunks are LZ4 frames (roslz4 writes the standard frame format).
 *
 * Reading: the chunks are read one at a time, in file order (the order rosbag wrote
 * them, which is arrival order), and their messages in the order they are stored; the
 * index section is checked against the header (counts) but not needed to read. A bag
 * whose index_pos is 0 (the recorder did not close it) or that ends inside a record is
 * refused with the reason and the fix (`rosbag reindex`).
 *
 * Memory: struct rosbag_reader holds the buffers for one compressed and one
 * uncompressed chunk (ROSBAG_CHUNK_MAX each) and libbz2's working memory (an arena
 * handed to its allocator hooks, reset for every chunk): place it statically. The lz4
 * decompression context is made once, at open (liblz4 allocates it); nothing is
 * allocated per chunk. A memory image can be read instead of a file (the fuzz target).
 */
#ifndef NBV_ROSBAG_H
#define NBV_ROSBAG_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/scan.h"
#include "drivers/rosmsg.h"

#define ROSBAG_MAGIC      "#ROSBAG V2.0\n"
#define ROSBAG_MAGIC_LEN  13u
#define ROSBAG_HEADER_PAD 4096u /* the bag header record's header + padding */

#define ROSBAG_OP_MSG_DATA   0x02u
#define ROSBAG_OP_BAG_HEADER 0x03u
#define ROSBAG_OP_INDEX      0x04u
#define ROSBAG_OP_CHUNK      0x05u
#define ROSBAG_OP_CHUNK_INFO 0x06u
#define ROSBAG_OP_CONNECTION 0x07u

/* Largest chunk accepted (uncompressed and compressed): rosbag's chunks are 768 KiB
 * unless one message is larger; an OccupancyGrid of 2048 x 2048 cells is 4 MiB. */
#define ROSBAG_CHUNK_MAX  (16u * 1024u * 1024u)
#define ROSBAG_MAX_CONNS  256u
#define ROSBAG_HEADER_MAX 65536u /* bytes of one record header (connection headers ~4 KiB) */
#define ROSBAG_NAME_MAX   128u
#define ROSBAG_ERR_MAX    256u
/* libbz2 decompression, small = 0: 64 KiB + 4 x 100 kB x block size (at most 9), plus
 * the stream state; rounded up */
#define ROSBAG_BZ2_ARENA (3700u * 1024u)

struct rosbag_conn {
	uint32_t id;
	char topic[ROSBAG_NAME_MAX];
	char type[ROSBAG_NAME_MAX];
	char md5sum[33];
};

struct rosbag_msg {
	const struct rosbag_conn *conn;
	struct rostime t;    /* record time */
	const uint8_t *data; /* serialized message, valid until the next rosbag_next() */
	uint32_t len;
};

struct rosbag_reader {
	int fd;                           /* -1: reading mem */
	const uint8_t *mem;               /* memory image (fuzzing) */
	uint64_t size;                    /* bytes of the file */
	uint64_t pos;                     /* next record in the file */
	uint64_t index_pos;               /* from the header */
	uint32_t conn_count, chunk_count; /* from the header */
	uint32_t chunks_read;
	uint64_t msgs_read;
	uint32_t n_conns;
	struct rosbag_conn conn[ROSBAG_MAX_CONNS];
	/* the chunk being read */
	bool in_chunk;
	uint32_t chunk_len, chunk_pos;
	uint64_t chunk_at; /* file offset of its record (for messages) */
	char err[ROSBAG_ERR_MAX];
	void *lz4; /* LZ4F_dctx, made at open */
	size_t bz_used;
	_Alignas(16) uint8_t bz_arena[ROSBAG_BZ2_ARENA];
	uint8_t hdr[ROSBAG_HEADER_MAX];
	uint8_t raw[ROSBAG_CHUNK_MAX];
	uint8_t chunk[ROSBAG_CHUNK_MAX];
};

/*
 * Open the bag at path (or the image mem[0..len) when path is NULL) and read its header.
 * NBV_OK, or NBV_ENOENT (cannot open), NBV_EPARSE (not a 2.0 bag, unindexed, truncated:
 * r->err says why, with the byte offset), NBV_EUNSUP (another bag version).
 */
int rosbag_open(struct rosbag_reader *r, const char *path, const uint8_t *mem, size_t len);

/*
 * The next message in file order: 1 with *m set, 0 at the end of the bag (the index
 * section, whose counts have then been checked), or NBV_EPARSE / NBV_EUNSUP / NBV_EIO
 * with r->err set.
 */
int rosbag_next(struct rosbag_reader *r, struct rosbag_msg *m);

/* Close the file and free the lz4 context; after every successful rosbag_open(). */
void rosbag_close(struct rosbag_reader *r);

/* The connection of a topic, NULL if none seen so far. */
const struct rosbag_conn *rosbag_find(const struct rosbag_reader *r, const char *topic);

/*
 * Message decoders (the wire layout of drivers/rosmsg.h). Each returns NBV_OK or
 * NBV_EPARSE (short or inconsistent data).
 *
 * sensor_msgs/LaserScan: stamp, the fan and the ranges. Each float range is taken as the
 * 7-significant-digit decimal it holds (float32 carries ~7.2 digits), so ranges written
 * from decimal logs read back as those decimals. REP 117: +inf (or above range_max) is
 * no echo, NaN, -inf and below range_min are errors.
 */
struct rosbag_scan {
	struct rostime stamp;
	char frame[ROSBAG_NAME_MAX];
	double angle_min_rad, angle_inc_rad;
	double range_min_m, range_max_m;
	unsigned n;
	float range[SCAN_MAX_BEAMS];
	double range_m[SCAN_MAX_BEAMS]; /* decimal reading; NaN: error, INFINITY: no echo */
};
int rosbag_decode_scan(const uint8_t *data, size_t len, struct rosbag_scan *out);

/* nav_msgs/Odometry (or geometry_msgs/PoseStamped with child NULL): stamp and planar
 * pose; frame ids copied when the buffers are given. */
int rosbag_decode_odom(const uint8_t *data, size_t len, struct rostime *stamp, struct pose2 *pose,
		       char *child, size_t child_cap);
int rosbag_decode_pose_stamped(const uint8_t *data, size_t len, struct rostime *stamp,
			       struct pose2 *pose);

/* tf2_msgs/TFMessage: the planar transform parent -> child if the message has it
 * (returns 1), 0 if not. */
int rosbag_decode_tf(const uint8_t *data, size_t len, const char *parent, const char *child,
		     struct rostime *stamp, struct pose2 *pose);

#endif
