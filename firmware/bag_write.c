#include "firmware/bag_write.h"

#include <errno.h>
#include <fcntl.h>
#include <string.h>
#include <sys/uio.h>
#include <unistd.h>

#include "core/nbv_err.h"
#include "drivers/rosbag.h"

/* Record headers are small: the longest is a chunk info record's (six fields). */
#define HDR_MAX 256u

struct hdr {
	uint8_t b[HDR_MAX];
	size_t len;
};

static void put32(uint8_t *p, uint32_t v)
{
	p[0] = (uint8_t)v;
	p[1] = (uint8_t)(v >> 8);
	p[2] = (uint8_t)(v >> 16);
	p[3] = (uint8_t)(v >> 24);
}

static void put64(uint8_t *p, uint64_t v)
{
	put32(p, (uint32_t)v);
	put32(p + 4, (uint32_t)(v >> 32));
}

/* A field "name=value" of n value bytes (the header buffer is sized for every record). */
static void field(struct hdr *h, const char *name, const void *val, size_t n)
{
	size_t k = strlen(name);
	if (h->len + 4 + k + 1 + n > HDR_MAX)
		return; /* not reached: names and values are bounded (topics < 64 bytes) */
	put32(h->b + h->len, (uint32_t)(k + 1 + n));
	memcpy(h->b + h->len + 4, name, k);
	h->b[h->len + 4 + k] = '=';
	memcpy(h->b + h->len + 5 + k, val, n);
	h->len += 4 + k + 1 + n;
}

static void field_u8(struct hdr *h, const char *name, uint8_t v)
{
	field(h, name, &v, 1);
}

static void field_u32(struct hdr *h, const char *name, uint32_t v)
{
	uint8_t b[4];
	put32(b, v);
	field(h, name, b, 4);
}

static void field_u64(struct hdr *h, const char *name, uint64_t v)
{
	uint8_t b[8];
	put64(b, v);
	field(h, name, b, 8);
}

static int fail(struct bagw *w, int err)
{
	if (!w->err) {
		w->err = err;
		w->sys_errno = err == NBV_EIO ? errno : 0;
	}
	return w->err;
}

/* Write iov[0..n) at the end of the file, all of it (bounded retries on short writes). */
static int put(struct bagw *w, struct iovec *iov, int n)
{
	if (w->err)
		return w->err;
	size_t total = 0;
	for (int i = 0; i < n; i++)
		total += iov[i].iov_len;
	size_t done = 0;
	for (unsigned tries = 0; done < total && tries < 1000u; tries++) {
		ssize_t r = writev(w->fd, iov, n);
		if (r < 0 && errno == EINTR)
			continue;
		if (r <= 0)
			return fail(w, NBV_EIO);
		done += (size_t)r;
		size_t skip = (size_t)r;
		while (n > 0 && skip >= iov[0].iov_len) { /* drop what went out */
			skip -= iov[0].iov_len;
			iov++;
			n--;
		}
		if (n > 0) {
			iov[0].iov_base = (uint8_t *)iov[0].iov_base + skip;
			iov[0].iov_len -= skip;
		}
	}
	if (done < total)
		return fail(w, NBV_EIO);
	w->pos += total;
	return NBV_OK;
}

/* One record: header length, header, data length, then the data pieces. */
static int put_record(struct bagw *w, const struct hdr *h, const void *d1, size_t n1,
		      const void *d2, size_t n2)
{
	uint8_t hl[4], dl[4];
	put32(hl, (uint32_t)h->len);
	put32(dl, (uint32_t)(n1 + n2));
	struct iovec iov[5] = {{hl, 4},
			       {(void *)(uintptr_t)h->b, h->len},
			       {dl, 4},
			       {(void *)(uintptr_t)d1, n1},
			       {(void *)(uintptr_t)d2, n2}};
	return put(w, iov, 5);
}

static int write_file_header(struct bagw *w, uint64_t index_pos)
{
	struct hdr h = {.len = 0};
	field_u8(&h, "op", ROSBAG_OP_BAG_HEADER);
	field_u64(&h, "index_pos", index_pos);
	field_u32(&h, "conn_count", w->n_conns);
	field_u32(&h, "chunk_count", w->n_chunks);
	static uint8_t pad[ROSBAG_HEADER_PAD];
	memset(pad, ' ', sizeof pad);
	size_t n = h.len < ROSBAG_HEADER_PAD ? ROSBAG_HEADER_PAD - h.len : 0;
	return put_record(w, &h, pad, n, NULL, 0);
}

int bagw_open(struct bagw *w, const char *path)
{
	if (!w || !path)
		return NBV_EINVAL;
	memset(w, 0, offsetof(struct bagw, chunk)); /* the buffers need no clearing */
	w->n_chunks = 0;
	w->fd = open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
	if (w->fd < 0) {
		w->sys_errno = errno;
		return NBV_EIO;
	}
	struct iovec iov = {(void *)(uintptr_t)ROSBAG_MAGIC, ROSBAG_MAGIC_LEN};
	int rc = put(w, &iov, 1);
	if (rc == NBV_OK)
		rc = write_file_header(w, 0);
	if (rc != NBV_OK) {
		int e = w->sys_errno;
		close(w->fd);
		w->fd = -1;
		w->sys_errno = e;
	}
	return rc;
}

int bagw_connection(struct bagw *w, const char *topic, enum rosmsg_type type)
{
	size_t n = topic ? strlen(topic) : 0;
	if (!w || n == 0 || n >= BAGW_TOPIC_MAX || (unsigned)type >= ROSMSG_N)
		return NBV_EINVAL;
	if (w->n_conns >= BAGW_MAX_CONNS)
		return NBV_EFULL;
	struct bagw_conn *c = &w->conn[w->n_conns];
	memcpy(c->topic, topic, n + 1);
	c->type = type;
	c->written = false;
	return (int)w->n_conns++;
}

/*
 * The connection record of c: header (op, topic, conn), data = the connection header
 * (topic, type, md5sum, message_definition) as one length-prefixed field list. Written
 * into buf (cap bytes); returns its length or 0 when it does not fit.
 */
static size_t conn_record(const struct bagw *w, uint32_t id, uint8_t *buf, size_t cap)
{
	/* buf NULL: only the size */
	const struct bagw_conn *c = &w->conn[id];
	const struct rosmsg_def *d = &rosmsg_defs[c->type];
	struct hdr h = {.len = 0};
	field_u8(&h, "op", ROSBAG_OP_CONNECTION);
	field(&h, "topic", c->topic, strlen(c->topic));
	field_u32(&h, "conn", id);
	const char *names[4] = {"topic", "type", "md5sum", "message_definition"};
	const char *vals[4] = {c->topic, d->type, d->md5sum, d->definition};
	size_t data = 0;
	for (int i = 0; i < 4; i++)
		data += 4 + strlen(names[i]) + 1 + strlen(vals[i]);
	size_t need = 4 + h.len + 4 + data;
	if (!buf)
		return need;
	if (need > cap)
		return 0;
	uint8_t *p = buf;
	put32(p, (uint32_t)h.len);
	memcpy(p + 4, h.b, h.len);
	p += 4 + h.len;
	put32(p, (uint32_t)data);
	p += 4;
	for (int i = 0; i < 4; i++) {
		size_t k = strlen(names[i]), v = strlen(vals[i]);
		put32(p, (uint32_t)(k + 1 + v));
		memcpy(p + 4, names[i], k);
		p[4 + k] = '=';
		memcpy(p + 5 + k, vals[i], v);
		p += 4 + k + 1 + v;
	}
	return need;
}

/* The open chunk (and `extra`, a message's data that did not fit the buffer), then its
 * index records. */
static int end_chunk(struct bagw *w, const void *extra, size_t extra_len)
{
	if (w->n_idx == 0)
		return w->err;
	if (w->n_chunks >= BAGW_MAX_CHUNKS)
		return fail(w, NBV_EFULL);
	w->cur.pos = w->pos;
	struct hdr h = {.len = 0};
	field_u8(&h, "op", ROSBAG_OP_CHUNK);
	field(&h, "compression", "none", 4);
	field_u32(&h, "size", (uint32_t)(w->chunk_len + extra_len));
	/* the chunk and its index records in one write, so a crash tears at most one */
	static uint8_t ix[BAGW_MAX_CONNS][HDR_MAX + 8];
	struct iovec iov[5 + 3 * BAGW_MAX_CONNS];
	uint8_t hl[4], dl[4];
	put32(hl, (uint32_t)h.len);
	put32(dl, (uint32_t)(w->chunk_len + extra_len));
	int n = 0;
	iov[n++] = (struct iovec){hl, 4};
	iov[n++] = (struct iovec){h.b, h.len};
	iov[n++] = (struct iovec){dl, 4};
	iov[n++] = (struct iovec){w->chunk, w->chunk_len};
	iov[n++] = (struct iovec){(void *)(uintptr_t)extra, extra_len};
	/* index entries of connection c, in the order written, packed in place into the
	 * tail of the index array's own storage: (time u64, offset u32) = 12 bytes each */
	static uint8_t entries[BAGW_MAX_CHUNK_MSGS * 12u];
	size_t e = 0;
	for (uint32_t c = 0; c < w->n_conns; c++) {
		if (w->cur.count[c] == 0)
			continue;
		size_t e0 = e;
		for (uint32_t i = 0; i < w->n_idx; i++) {
			if (w->idx[i].conn != c)
				continue;
			put64(entries + e, w->idx[i].time);
			put32(entries + e + 8, w->idx[i].offset);
			e += 12;
		}
		struct hdr ih = {.len = 0};
		field_u8(&ih, "op", ROSBAG_OP_INDEX);
		field_u32(&ih, "ver", 1);
		field_u32(&ih, "conn", c);
		field_u32(&ih, "count", w->cur.count[c]);
		uint8_t *p = ix[c];
		put32(p, (uint32_t)ih.len);
		memcpy(p + 4, ih.b, ih.len);
		put32(p + 4 + ih.len, (uint32_t)(e - e0));
		iov[n++] = (struct iovec){p, ih.len + 8};
		iov[n++] = (struct iovec){entries + e0, e - e0};
	}
	int rc = put(w, iov, n);
	if (rc != NBV_OK)
		return rc;
	w->info[w->n_chunks++] = w->cur;
	w->chunk_len = 0;
	w->n_idx = 0;
	memset(&w->cur, 0, sizeof w->cur);
	return NBV_OK;
}

int bagw_flush(struct bagw *w)
{
	if (!w || w->fd < 0)
		return NBV_EINVAL;
	return end_chunk(w, NULL, 0);
}

int bagw_write(struct bagw *w, int conn, struct rostime t, const void *data, size_t len)
{
	if (!w || w->fd < 0 || conn < 0 || (uint32_t)conn >= w->n_conns ||
	    len > UINT32_MAX - BAGW_CHUNK_BYTES)
		return NBV_EINVAL;
	if (w->err)
		return w->err;
	uint32_t id = (uint32_t)conn;
	struct hdr h = {.len = 0};
	field_u8(&h, "op", ROSBAG_OP_MSG_DATA);
	field_u32(&h, "conn", id);
	field_u64(&h, "time", rostime_u64(t));
	size_t rec_head = 4 + h.len + 4;
	/* room for the connection record (first use), the record head and the data? */
	size_t need = rec_head + len + (w->conn[id].written ? 0 : conn_record(w, id, NULL, 0));
	if (need > BAGW_CHUNK_BYTES - w->chunk_len || w->n_idx >= BAGW_MAX_CHUNK_MSGS) {
		int rc = end_chunk(w, NULL, 0);
		if (rc != NBV_OK)
			return rc;
	}
	if (!w->conn[id].written) {
		size_t n = conn_record(w, id, w->chunk + w->chunk_len,
				       BAGW_CHUNK_BYTES - w->chunk_len);
		if (n == 0)
			return fail(w, NBV_EFULL); /* a definition longer than a chunk */
		w->chunk_len += n;
		w->conn[id].written = true;
	}
	uint64_t key = (uint64_t)t.sec << 32 | t.nsec; /* ordered like the times */
	if (w->n_idx == 0 || key < w->cur.start)
		w->cur.start = key;
	if (w->n_idx == 0 || key > w->cur.end)
		w->cur.end = key;
	w->idx[w->n_idx++] = (struct bagw_idx){rostime_u64(t), (uint32_t)w->chunk_len, id};
	w->cur.count[id]++;
	w->msgs++;
	uint8_t *p = w->chunk + w->chunk_len;
	put32(p, (uint32_t)h.len);
	memcpy(p + 4, h.b, h.len);
	put32(p + 4 + h.len, (uint32_t)len);
	w->chunk_len += rec_head;
	if (w->chunk_len + len <= BAGW_CHUNK_BYTES) {
		memcpy(w->chunk + w->chunk_len, data, len);
		w->chunk_len += len;
		return NBV_OK;
	}
	return end_chunk(w, data, len); /* larger than a chunk: its own, from the caller */
}

/* A time key (sec << 32 | nsec) as the bag's time field. */
static uint64_t key_field(uint64_t key)
{
	struct rostime t = {(uint32_t)(key >> 32), (uint32_t)key};
	return rostime_u64(t);
}

static int close_fail(struct bagw *w, int rc)
{
	int e = w->sys_errno;
	close(w->fd);
	w->fd = -1;
	w->sys_errno = e;
	return rc;
}

int bagw_close(struct bagw *w)
{
	if (!w || w->fd < 0)
		return NBV_OK;
	int rc = end_chunk(w, NULL, 0);
	uint64_t index_pos = w->pos;
	static uint8_t rec[16384];
	for (uint32_t c = 0; rc == NBV_OK && c < w->n_conns; c++) {
		size_t n = conn_record(w, c, rec, sizeof rec);
		struct iovec iov = {rec, n};
		rc = n ? put(w, &iov, 1) : fail(w, NBV_EFULL);
	}
	for (uint32_t k = 0; rc == NBV_OK && k < w->n_chunks; k++) {
		const struct bagw_chunkinfo *ci = &w->info[k];
		uint32_t used = 0;
		uint8_t pairs[BAGW_MAX_CONNS * 8];
		for (uint32_t c = 0; c < w->n_conns; c++) {
			if (!ci->count[c])
				continue;
			put32(pairs + 8 * used, c);
			put32(pairs + 8 * used + 4, ci->count[c]);
			used++;
		}
		struct hdr h = {.len = 0};
		field_u8(&h, "op", ROSBAG_OP_CHUNK_INFO);
		field_u32(&h, "ver", 1);
		field_u64(&h, "chunk_pos", ci->pos);
		field_u64(&h, "start_time", key_field(ci->start));
		field_u64(&h, "end_time", key_field(ci->end));
		field_u32(&h, "count", used);
		rc = put_record(w, &h, pairs, 8u * used, NULL, 0);
	}
	if (rc == NBV_OK && lseek(w->fd, ROSBAG_MAGIC_LEN, SEEK_SET) < 0)
		rc = fail(w, NBV_EIO);
	if (rc == NBV_OK) {
		uint64_t end = w->pos;
		rc = write_file_header(w, index_pos);
		w->pos = end;
	}
	if (rc == NBV_OK && fsync(w->fd) != 0)
		rc = fail(w, NBV_EIO);
	if (rc != NBV_OK)
		return close_fail(w, rc);
	if (close(w->fd) != 0) {
		w->fd = -1;
		return fail(w, NBV_EIO);
	}
	w->fd = -1;
	return w->err;
}
