/*
 * A ROS bag writer, format 2.0 (what rosbag 1.x records; the grammar is in
 * drivers/rosbag.h), with the record layout of Python's rosbag.Bag:
 *
 *   "#ROSBAG V2.0\n"
 *   bag header record, padded to 4096 bytes: index_pos, conn_count, chunk_count
 *   per chunk: a chunk record (compression "none") holding a connection record the first
 *     time a connection is used and the message data records, then one index data record
 *     per connection used in the chunk (time and offset of each message in the chunk)
 *   at index_pos: every connection record, then one chunk info record per chunk
 *
 * Crash safety: until bagw_close() the header's index_pos is 0 and the index section is
 * missing, so a bag cut short by a crash is an unindexed bag of whole chunks (each chunk
 * and its index go out in one write() after the chunk is complete; a torn last chunk
 * is what `rosbag reindex` drops). bagw_flush() ends the current chunk early: the
 * mission calls it after every step, so a crash loses at most the step under way.
 *
 * Memory: struct bagw holds the chunk buffer (BAGW_CHUNK_BYTES), the chunk's index and
 * the chunk infos of the whole bag (BAGW_MAX_CHUNKS); nothing is allocated. A message
 * larger than the chunk buffer goes out as a chunk of its own, straight from the
 * caller's memory. Not thread-safe.
 */
#ifndef NBV_BAG_WRITE_H
#define NBV_BAG_WRITE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "drivers/rosmsg.h"

#define BAGW_CHUNK_BYTES (768u * 1024u) /* rosbag's default chunk threshold */
#define BAGW_MAX_CONNS   8u             /* topics of one bag */
#define BAGW_TOPIC_MAX   64u            /* bytes of a topic name, NUL included */
/* a message record is at least 4 + 31 + 4 bytes (header of op, conn, time): bound */
#define BAGW_MAX_CHUNK_MSGS (BAGW_CHUNK_BYTES / 39u + 1u)
#define BAGW_MAX_CHUNKS     32768u /* chunks of one bag (a step each: 32768 steps) */

struct bagw_idx {
	uint64_t time;   /* bag time field (sec | nsec << 32) */
	uint32_t offset; /* of the message record in the chunk's data */
	uint32_t conn;
};

struct bagw_chunkinfo {
	uint64_t pos;                   /* file offset of the chunk record */
	uint64_t start, end;            /* earliest/latest message time, sec << 32 | nsec */
	uint32_t count[BAGW_MAX_CONNS]; /* messages a connection */
};

struct bagw_conn {
	char topic[BAGW_TOPIC_MAX];
	enum rosmsg_type type;
	bool written; /* its connection record is in some chunk */
};

struct bagw {
	int fd;        /* -1 when closed */
	int err;       /* first error (negative enum nbv_err), sticky */
	int sys_errno; /* errno of that error */
	uint64_t pos;  /* bytes in the file */
	uint32_t n_conns;
	struct bagw_conn conn[BAGW_MAX_CONNS];
	uint64_t msgs; /* messages written */
	/* the open chunk */
	size_t chunk_len;
	uint32_t n_idx;
	struct bagw_chunkinfo cur;
	uint8_t chunk[BAGW_CHUNK_BYTES];
	struct bagw_idx idx[BAGW_MAX_CHUNK_MSGS];
	uint32_t n_chunks;
	struct bagw_chunkinfo info[BAGW_MAX_CHUNKS];
};

/* Create (truncate) the bag at path and write its header. NBV_OK or NBV_EIO (errno in
 * w->sys_errno) / NBV_EINVAL. */
int bagw_open(struct bagw *w, const char *path);

/* Add a connection (topic of a message type): returns its id (>= 0), or NBV_EFULL
 * (BAGW_MAX_CONNS) / NBV_EINVAL (topic too long or empty). */
int bagw_connection(struct bagw *w, const char *topic, enum rosmsg_type type);

/* Write one serialized message on connection conn at time t. NBV_OK, or the sticky
 * error: NBV_EIO, NBV_EFULL (BAGW_MAX_CHUNKS), NBV_EINVAL (bad conn). */
int bagw_write(struct bagw *w, int conn, struct rostime t, const void *data, size_t len);

/* End the open chunk (if any messages): written out with its index. NBV_OK or the error. */
int bagw_flush(struct bagw *w);

/* Flush, write the index section, rewrite the header, fsync and close. NBV_OK or the
 * first error of the whole bag. Safe on a closed bag. */
int bagw_close(struct bagw *w);

#endif
