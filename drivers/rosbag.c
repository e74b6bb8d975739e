#include "drivers/rosbag.h"

#include <bzlib.h>
#include <errno.h>
#include <fcntl.h>
#include <lz4frame.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/nbv_err.h"

static int fail(struct rosbag_reader *r, int rc, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));

static int fail(struct rosbag_reader *r, int rc, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(r->err, sizeof r->err, fmt, ap);
	va_end(ap);
	return rc;
}

static uint32_t get32(const uint8_t *p)
{
	return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static uint64_t get64(const uint8_t *p)
{
	return (uint64_t)get32(p) | (uint64_t)get32(p + 4) << 32;
}

/* n bytes at file offset off into dst. NBV_OK, or NBV_EPARSE past the end, NBV_EIO. */
static int read_at(struct rosbag_reader *r, uint64_t off, void *dst, size_t n)
{
	if (off > r->size || n > r->size - off)
		return NBV_EPARSE;
	if (r->fd < 0) {
		memcpy(dst, r->mem + off, n);
		return NBV_OK;
	}
	size_t done = 0;
	for (unsigned tries = 0; done < n && tries < 1000u; tries++) {
		ssize_t k = pread(r->fd, (uint8_t *)dst + done, n - done, (off_t)(off + done));
		if (k < 0 && errno == EINTR)
			continue;
		if (k <= 0)
			return NBV_EIO;
		done += (size_t)k;
	}
	return done == n ? NBV_OK : NBV_EIO;
}

/* The value of field name in header h[0..len): NBV_OK with *v / *vlen, or NBV_ENOENT;
 * NBV_EPARSE when the field list is malformed. */
static int hfield(const uint8_t *h, size_t len, const char *name, const uint8_t **v, size_t *vlen)
{
	size_t nl = strlen(name), pos = 0;
	while (pos < len) {
		if (len - pos < 4)
			return NBV_EPARSE;
		uint32_t fl = get32(h + pos);
		pos += 4;
		if (fl > len - pos)
			return NBV_EPARSE;
		const uint8_t *f = h + pos;
		const uint8_t *eq = memchr(f, '=', fl);
		if (!eq)
			return NBV_EPARSE;
		if ((size_t)(eq - f) == nl && memcmp(f, name, nl) == 0) {
			*v = eq + 1;
			*vlen = fl - nl - 1;
			return NBV_OK;
		}
		pos += fl;
	}
	return NBV_ENOENT;
}

static int hu(const uint8_t *h, size_t len, const char *name, size_t width, uint64_t *out)
{
	const uint8_t *v;
	size_t vl;
	int rc = hfield(h, len, name, &v, &vl);
	if (rc)
		return rc;
	if (vl != width)
		return NBV_EPARSE;
	*out = width == 1 ? v[0] : width == 4 ? get32(v) : get64(v);
	return NBV_OK;
}

static void hstr(const uint8_t *h, size_t len, const char *name, char *out, size_t cap)
{
	const uint8_t *v;
	size_t vl;
	out[0] = '\0';
	if (hfield(h, len, name, &v, &vl) == NBV_OK) {
		size_t k = vl < cap - 1 ? vl : cap - 1;
		memcpy(out, v, k);
		out[k] = '\0';
	}
}

int rosbag_open(struct rosbag_reader *r, const char *path, const uint8_t *mem, size_t len)
{
	if (!r || (!path && !mem))
		return NBV_EINVAL;
	r->fd = -1;
	r->mem = mem;
	r->size = len;
	r->pos = 0;
	r->n_conns = 0;
	r->chunks_read = 0;
	r->msgs_read = 0;
	r->in_chunk = false;
	r->err[0] = '\0';
	r->lz4 = NULL;
	const char *name = path ? path : "<memory>";
	if (path) {
		r->fd = open(path, O_RDONLY | O_CLOEXEC);
		struct stat st;
		if (r->fd < 0 || fstat(r->fd, &st) != 0) {
			int e = errno;
			rosbag_close(r);
			return fail(r, NBV_ENOENT, "%.200s: cannot open: %s", name, strerror(e));
		}
		r->size = (uint64_t)st.st_size;
	}
	uint8_t magic[ROSBAG_MAGIC_LEN];
	if (read_at(r, 0, magic, sizeof magic) != NBV_OK || memcmp(magic, "#ROSBAG V", 9) != 0) {
		rosbag_close(r);
		return fail(r, NBV_EPARSE, "%.200s: not a ROS bag (no #ROSBAG V header)", name);
	}
	if (memcmp(magic, ROSBAG_MAGIC, sizeof magic) != 0) {
		rosbag_close(r);
		return fail(r, NBV_EUNSUP, "%.200s: bag version %.3s: only 2.0 is read", name,
			    (const char *)magic + 9);
	}
	uint8_t l4[4];
	uint64_t op, ip, cc, kc;
	if (read_at(r, ROSBAG_MAGIC_LEN, l4, 4) != NBV_OK || get32(l4) > ROSBAG_HEADER_MAX ||
	    read_at(r, ROSBAG_MAGIC_LEN + 4, r->hdr, get32(l4)) != NBV_OK ||
	    hu(r->hdr, get32(l4), "op", 1, &op) || op != ROSBAG_OP_BAG_HEADER ||
	    hu(r->hdr, get32(l4), "index_pos", 8, &ip) ||
	    hu(r->hdr, get32(l4), "conn_count", 4, &cc) ||
	    hu(r->hdr, get32(l4), "chunk_count", 4, &kc)) {
		rosbag_close(r);
		return fail(r, NBV_EPARSE, "%.200s: bad bag header record", name);
	}
	uint64_t hl = get32(l4);
	uint8_t d4[4];
	if (read_at(r, ROSBAG_MAGIC_LEN + 4 + hl, d4, 4) != NBV_OK) {
		rosbag_close(r);
		return fail(r, NBV_EPARSE, "%.200s: truncated bag header record", name);
	}
	r->pos = ROSBAG_MAGIC_LEN + 8 + hl + get32(d4);
	LZ4F_dctx *dc = NULL;
	if (!LZ4F_isError(LZ4F_createDecompressionContext(&dc, LZ4F_VERSION)))
		r->lz4 = dc; /* NULL: lz4 chunks are refused with the reason */
	r->index_pos = ip;
	r->conn_count = (uint32_t)cc;
	r->chunk_count = (uint32_t)kc;
	if (ip == 0) {
		rosbag_close(r);
		return fail(r, NBV_EPARSE,
			    "%.200s: unindexed bag (index_pos 0: the recording was not closed); "
			    "repair it with `rosbag reindex`",
			    name);
	}
	if (ip < r->pos || ip > r->size) {
		rosbag_close(r);
		return fail(r, NBV_EPARSE,
			    "%.200s: index_pos %llu outside the file (%llu bytes): truncated; "
			    "try `rosbag reindex`",
			    name, (unsigned long long)ip, (unsigned long long)r->size);
	}
	return NBV_OK;
}

void rosbag_close(struct rosbag_reader *r)
{
	if (!r)
		return;
	if (r->fd >= 0) {
		close(r->fd);
		r->fd = -1;
	}
	if (r->lz4) {
		LZ4F_freeDecompressionContext(r->lz4);
		r->lz4 = NULL;
	}
}

const struct rosbag_conn *rosbag_find(const struct rosbag_reader *r, const char *topic)
{
	for (uint32_t i = 0; i < r->n_conns; i++)
		if (strcmp(r->conn[i].topic, topic) == 0)
			return &r->conn[i];
	return NULL;
}

/* libbz2's allocator: a bump arena in the reader, emptied before every chunk. */
static void *bz_alloc(void *opaque, int n, int m)
{
	struct rosbag_reader *r = opaque;
	size_t want = ((size_t)n * (size_t)m + 15u) & ~(size_t)15u;
	if (n <= 0 || m <= 0 || want > ROSBAG_BZ2_ARENA - r->bz_used)
		return NULL;
	void *p = r->bz_arena + r->bz_used;
	r->bz_used += want;
	return p;
}

static void bz_free(void *opaque, void *p)
{
	(void)opaque;
	(void)p; /* the whole arena is reset for the next chunk */
}

static int decompress(struct rosbag_reader *r, const char *comp, uint32_t in_len, uint32_t out_len,
		      uint64_t at)
{
	if (strcmp(comp, "none") == 0) {
		if (in_len != out_len)
			return fail(r, NBV_EPARSE, "chunk at byte %llu: size %u but %u bytes",
				    (unsigned long long)at, out_len, in_len);
		memcpy(r->chunk, r->raw, in_len);
		return NBV_OK;
	}
	if (strcmp(comp, "bz2") == 0) {
		bz_stream bz;
		memset(&bz, 0, sizeof bz);
		bz.bzalloc = bz_alloc;
		bz.bzfree = bz_free;
		bz.opaque = r;
		r->bz_used = 0;
		int rc = BZ2_bzDecompressInit(&bz, 0, 0);
		if (rc == BZ_OK) {
			bz.next_in = (char *)r->raw;
			bz.avail_in = in_len;
			bz.next_out = (char *)r->chunk;
			bz.avail_out = out_len;
			rc = BZ2_bzDecompress(&bz);
			BZ2_bzDecompressEnd(&bz);
		}
		if (rc != BZ_STREAM_END || bz.avail_out != 0)
			return fail(r, NBV_EPARSE, "chunk at byte %llu: bad bz2 data (%d)",
				    (unsigned long long)at, rc);
		return NBV_OK;
	}
	if (strcmp(comp, "lz4") == 0) {
		LZ4F_dctx *dc = r->lz4;
		if (!dc)
			return fail(r, NBV_EIO, "lz4: no decompression context (out of memory)");
		LZ4F_resetDecompressionContext(dc);
		size_t in_pos = 0, out_pos = 0, ret = 1;
		for (unsigned k = 0; k < 1000000u && ret != 0 && in_pos < in_len; k++) {
			size_t src = in_len - in_pos, dst = out_len - out_pos;
			ret = LZ4F_decompress(dc, r->chunk + out_pos, &dst, r->raw + in_pos, &src,
					      NULL);
			if (LZ4F_isError(ret))
				break;
			in_pos += src;
			out_pos += dst;
			if (src == 0 && dst == 0)
				break;
		}
		if (LZ4F_isError(ret) || out_pos != out_len)
			return fail(r, NBV_EPARSE, "chunk at byte %llu: bad lz4 data (%s)",
				    (unsigned long long)at,
				    LZ4F_isError(ret) ? LZ4F_getErrorName(ret) : "short");
		return NBV_OK;
	}
	return fail(r, NBV_EUNSUP, "chunk at byte %llu: compression '%.16s' not supported",
		    (unsigned long long)at, comp);
}

/* Read the record at r->pos: header into r->hdr (*hlen), data length, data offset, op. */
static int file_record(struct rosbag_reader *r, uint32_t *hlen, uint32_t *dlen, uint64_t *doff,
		       uint64_t *op)
{
	uint8_t l4[4];
	uint64_t at = r->pos;
	if (read_at(r, at, l4, 4) != NBV_OK)
		return fail(r, NBV_EPARSE, "truncated at byte %llu (a record header length)",
			    (unsigned long long)at);
	*hlen = get32(l4);
	if (*hlen > ROSBAG_HEADER_MAX)
		return fail(r, NBV_EPARSE, "record at byte %llu: header of %u bytes",
			    (unsigned long long)at, *hlen);
	if (read_at(r, at + 4, r->hdr, *hlen) != NBV_OK || read_at(r, at + 4 + *hlen, l4, 4))
		return fail(r, NBV_EPARSE,
			    "truncated at byte %llu (record header); try "
			    "`rosbag reindex`",
			    (unsigned long long)at);
	*dlen = get32(l4);
	*doff = at + 8 + *hlen;
	if (*dlen > r->size - *doff)
		return fail(r, NBV_EPARSE,
			    "truncated at byte %llu: the record needs %u data bytes, %llu left; "
			    "try `rosbag reindex`",
			    (unsigned long long)at, *dlen, (unsigned long long)(r->size - *doff));
	if (hu(r->hdr, *hlen, "op", 1, op))
		return fail(r, NBV_EPARSE, "record at byte %llu without op",
			    (unsigned long long)at);
	return NBV_OK;
}

/* The index section: connection and chunk info records, counted against the header. */
static int check_index(struct rosbag_reader *r)
{
	uint32_t conns = 0, infos = 0;
	for (unsigned guard = 0; r->pos < r->size && guard < 10000000u; guard++) {
		uint32_t hl, dl;
		uint64_t doff, op;
		int rc = file_record(r, &hl, &dl, &doff, &op);
		if (rc)
			return rc;
		conns += op == ROSBAG_OP_CONNECTION;
		infos += op == ROSBAG_OP_CHUNK_INFO;
		r->pos = doff + dl;
	}
	if (conns != r->conn_count || infos != r->chunk_count || infos != r->chunks_read)
		return fail(r, NBV_EPARSE,
			    "index does not match: header says %u connections and %u chunks, "
			    "index has %u and %u, %u chunks read; try `rosbag reindex`",
			    r->conn_count, r->chunk_count, conns, infos, r->chunks_read);
	return 0;
}

static int load_chunk(struct rosbag_reader *r, uint32_t hl, uint32_t dl, uint64_t doff)
{
	uint64_t at = r->pos, size;
	char comp[16];
	hstr(r->hdr, hl, "compression", comp, sizeof comp);
	if (hu(r->hdr, hl, "size", 4, &size) || !comp[0])
		return fail(r, NBV_EPARSE, "chunk at byte %llu: no size or compression field",
			    (unsigned long long)at);
	if (dl > ROSBAG_CHUNK_MAX || size > ROSBAG_CHUNK_MAX)
		return fail(r, NBV_EUNSUP, "chunk at byte %llu: %llu bytes, more than %u",
			    (unsigned long long)at, (unsigned long long)(dl > size ? dl : size),
			    ROSBAG_CHUNK_MAX);
	if (read_at(r, doff, r->raw, dl) != NBV_OK)
		return fail(r, NBV_EIO, "chunk at byte %llu: read error", (unsigned long long)at);
	int rc = decompress(r, comp, dl, (uint32_t)size, at);
	if (rc)
		return rc;
	r->chunk_at = at;
	r->chunk_len = (uint32_t)size;
	r->chunk_pos = 0;
	r->in_chunk = true;
	r->chunks_read++;
	return NBV_OK;
}

static int add_conn(struct rosbag_reader *r, const uint8_t *h, uint32_t hl, const uint8_t *d,
		    uint32_t dl)
{
	uint64_t id;
	if (hu(h, hl, "conn", 4, &id))
		return fail(r, NBV_EPARSE, "connection record without conn (chunk at %llu)",
			    (unsigned long long)r->chunk_at);
	for (uint32_t i = 0; i < r->n_conns; i++)
		if (r->conn[i].id == id)
			return NBV_OK;
	if (r->n_conns >= ROSBAG_MAX_CONNS)
		return fail(r, NBV_EUNSUP, "more than %u connections", ROSBAG_MAX_CONNS);
	struct rosbag_conn *c = &r->conn[r->n_conns];
	c->id = (uint32_t)id;
	hstr(h, hl, "topic", c->topic, sizeof c->topic);
	/* the data is the connection header: a field list like a record header */
	hstr(d, dl, "type", c->type, sizeof c->type);
	hstr(d, dl, "md5sum", c->md5sum, sizeof c->md5sum);
	if (!c->topic[0] || !c->type[0])
		return fail(r, NBV_EPARSE, "connection %u: no topic or type", c->id);
	r->n_conns++;
	return NBV_OK;
}

/* The next record of the open chunk: 1 with a message, 0 when the chunk is done. */
static int chunk_next(struct rosbag_reader *r, struct rosbag_msg *m)
{
	while (r->chunk_pos < r->chunk_len) {
		const uint8_t *p = r->chunk + r->chunk_pos;
		uint32_t left = r->chunk_len - r->chunk_pos;
		if (left < 8 || get32(p) > left - 8 ||
		    get32(p + 4 + get32(p)) > left - 8 - get32(p))
			return fail(r, NBV_EPARSE,
				    "chunk at byte %llu: record at offset %u runs "
				    "past the chunk",
				    (unsigned long long)r->chunk_at, r->chunk_pos);
		uint32_t hl = get32(p), dl = get32(p + 4 + hl);
		const uint8_t *h = p + 4, *d = p + 8 + hl;
		r->chunk_pos += 8 + hl + dl;
		uint64_t op;
		if (hu(h, hl, "op", 1, &op))
			return fail(r, NBV_EPARSE, "chunk at byte %llu: record without op",
				    (unsigned long long)r->chunk_at);
		if (op == ROSBAG_OP_CONNECTION) {
			int rc = add_conn(r, h, hl, d, dl);
			if (rc)
				return rc;
			continue;
		}
		if (op != ROSBAG_OP_MSG_DATA)
			continue;
		uint64_t id, t;
		if (hu(h, hl, "conn", 4, &id) || hu(h, hl, "time", 8, &t))
			return fail(r, NBV_EPARSE, "chunk at byte %llu: message without conn/time",
				    (unsigned long long)r->chunk_at);
		m->conn = NULL;
		for (uint32_t i = 0; i < r->n_conns; i++)
			if (r->conn[i].id == id)
				m->conn = &r->conn[i];
		if (!m->conn)
			return fail(r, NBV_EPARSE,
				    "chunk at byte %llu: message on connection %u "
				    "before its connection record",
				    (unsigned long long)r->chunk_at, (unsigned)id);
		m->t.sec = (uint32_t)t;
		m->t.nsec = (uint32_t)(t >> 32);
		m->data = d;
		m->len = dl;
		r->msgs_read++;
		return 1;
	}
	r->in_chunk = false;
	return 0;
}

int rosbag_next(struct rosbag_reader *r, struct rosbag_msg *m)
{
	for (unsigned guard = 0; guard < 100000000u; guard++) {
		if (r->in_chunk) {
			int rc = chunk_next(r, m);
			if (rc != 0)
				return rc;
			continue;
		}
		if (r->pos >= r->index_pos)
			return check_index(r);
		uint32_t hl, dl;
		uint64_t doff, op;
		int rc = file_record(r, &hl, &dl, &doff, &op);
		if (rc)
			return rc;
		if (op == ROSBAG_OP_CHUNK && (rc = load_chunk(r, hl, dl, doff)) != NBV_OK)
			return rc;
		r->pos = doff + dl; /* index data records between chunks are not needed */
	}
	return fail(r, NBV_EPARSE, "too many records");
}

/* ---- messages ------------------------------------------------------------------------ */

/* The decimal a float holds (7 significant digits), as a double. */
static double float_decimal(float f)
{
	if (!isfinite(f))
		return (double)f;
	char buf[32];
	snprintf(buf, sizeof buf, "%.7g", (double)f);
	return strtod(buf, NULL);
}

int rosbag_decode_scan(const uint8_t *data, size_t len, struct rosbag_scan *o)
{
	struct rosdes d = {data, len, 0, false};
	o->stamp = rosd_header(&d, o->frame, sizeof o->frame);
	o->angle_min_rad = rosd_f32(&d);
	(void)rosd_f32(&d); /* angle_max */
	o->angle_inc_rad = rosd_f32(&d);
	(void)rosd_f32(&d); /* time_increment */
	(void)rosd_f32(&d); /* scan_time */
	o->range_min_m = rosd_f32(&d);
	o->range_max_m = rosd_f32(&d);
	uint32_t n = rosd_u32(&d);
	if (d.bad || n > SCAN_MAX_BEAMS || (size_t)n * 4u > len - d.pos)
		return NBV_EPARSE;
	o->n = n;
	for (uint32_t i = 0; i < n; i++) {
		float f = rosd_f32(&d);
		o->range[i] = f;
		double v = float_decimal(f);
		if (isnan(v) || v < 0.0 || (v < o->range_min_m && isfinite(v)))
			v = NAN; /* error, or too close */
		else if (v > o->range_max_m)
			v = INFINITY; /* no echo (REP 117: +inf) */
		o->range_m[i] = v;
	}
	/* intensities follow; not used */
	return d.bad ? NBV_EPARSE : NBV_OK;
}

int rosbag_decode_odom(const uint8_t *data, size_t len, struct rostime *stamp, struct pose2 *pose,
		       char *child, size_t child_cap)
{
	struct rosdes d = {data, len, 0, false};
	*stamp = rosd_header(&d, NULL, 0);
	rosd_str(&d, child, child_cap);
	*pose = rosd_pose2(&d);
	rosd_skip(&d, 36u * 8u); /* pose covariance; the twist follows */
	return d.bad || !isfinite(pose->x) || !isfinite(pose->y) || !isfinite(pose->theta)
		       ? NBV_EPARSE
		       : NBV_OK;
}

int rosbag_decode_pose_stamped(const uint8_t *data, size_t len, struct rostime *stamp,
			       struct pose2 *pose)
{
	struct rosdes d = {data, len, 0, false};
	*stamp = rosd_header(&d, NULL, 0);
	*pose = rosd_pose2(&d);
	return d.bad || !isfinite(pose->x) || !isfinite(pose->y) || !isfinite(pose->theta)
		       ? NBV_EPARSE
		       : NBV_OK;
}

int rosbag_decode_tf(const uint8_t *data, size_t len, const char *parent, const char *child,
		     struct rostime *stamp, struct pose2 *pose)
{
	struct rosdes d = {data, len, 0, false};
	uint32_t n = rosd_u32(&d);
	int found = 0;
	for (uint32_t i = 0; i < n && !d.bad && i < 100000u; i++) {
		char pf[ROSBAG_NAME_MAX], cf[ROSBAG_NAME_MAX];
		struct rostime t = rosd_header(&d, pf, sizeof pf);
		rosd_str(&d, cf, sizeof cf);
		/* geometry_msgs/Transform: translation, rotation (no position/orientation
		 * naming difference on the wire: 3 + 4 float64) */
		struct pose2 p = rosd_pose2(&d);
		const char *pp = pf[0] == '/' ? pf + 1 : pf, *cc = cf[0] == '/' ? cf + 1 : cf;
		if (!d.bad && strcmp(pp, parent) == 0 && strcmp(cc, child) == 0) {
			*stamp = t;
			*pose = p;
			found = 1;
		}
	}
	return d.bad ? NBV_EPARSE : found;
}
