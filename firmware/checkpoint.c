/* Mission checkpoints (see checkpoint.h). */
#include "firmware/checkpoint.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/nbv_err.h"
#include "core/pmap.h"
#include "core/raster.h"

/* ---- CRC-32 (IEEE, reflected, as zlib) --------------------------------------------- */

static uint32_t crc_table[256];
static bool crc_ready;

static void crc_init(void)
{
	if (crc_ready)
		return;
	for (uint32_t i = 0; i < 256u; i++) {
		uint32_t c = i;
		for (int k = 0; k < 8; k++)
			c = c & 1u ? 0xEDB88320u ^ (c >> 1) : c >> 1;
		crc_table[i] = c;
	}
	crc_ready = true;
}

static uint32_t crc_update(uint32_t crc, const uint8_t *p, size_t n)
{
	crc = ~crc;
	for (size_t i = 0; i < n; i++)
		crc = crc_table[(crc ^ p[i]) & 0xFFu] ^ (crc >> 8);
	return ~crc;
}

uint32_t ckpt_crc32(const uint8_t *p, size_t n)
{
	crc_init();
	return crc_update(0, p, n);
}

/* ---- writer: streams through the atomic file, CRC over every byte ------------------ */

struct wr {
	struct atomic_file *af;
	uint32_t crc;
	uint64_t n;
};

static void w_bytes(struct wr *w, const void *p, size_t n)
{
	w->crc = crc_update(w->crc, p, n);
	w->n += n;
	(void)atomic_write(w->af, p, n); /* sticky error, seen by atomic_commit */
}

static void w_u8(struct wr *w, uint8_t v)
{
	w_bytes(w, &v, 1);
}

static void w_u32(struct wr *w, uint32_t v)
{
	uint8_t b[4];
	for (int i = 0; i < 4; i++)
		b[i] = (uint8_t)(v >> (8 * i));
	w_bytes(w, b, 4);
}

static void w_u64(struct wr *w, uint64_t v)
{
	uint8_t b[8];
	for (int i = 0; i < 8; i++)
		b[i] = (uint8_t)(v >> (8 * i));
	w_bytes(w, b, 8);
}

static void w_f64(struct wr *w, double v)
{
	uint64_t u;
	memcpy(&u, &v, sizeof u);
	w_u64(w, u);
}

static void w_pose(struct wr *w, struct pose2 p)
{
	w_f64(w, p.x);
	w_f64(w, p.y);
	w_f64(w, p.theta);
}

static void w_str(struct wr *w, const char *s, size_t cap)
{
	size_t n = strnlen(s, cap - 1);
	w_u32(w, (uint32_t)n);
	w_bytes(w, s, n);
}

static void w_rng(struct wr *w, const struct rng *r)
{
	for (int i = 0; i < 4; i++)
		w_u64(w, r->s[i]);
	w_f64(w, r->spare);
	w_u8(w, r->has_spare ? 1u : 0u);
}

static void w_path(struct wr *w, const struct vec2 *p, uint32_t n)
{
	w_u32(w, n);
	for (uint32_t i = 0; i < n; i++) {
		w_f64(w, p[i].x);
		w_f64(w, p[i].y);
	}
}

/* Payload length, computed by the same sizes as the writer (the header comes first). */
static uint64_t payload_len(const struct ckpt_state *st, const struct sim *sim, size_t cells)
{
	const uint64_t pose = 24, rng = 41;
	uint64_t n = 4u + st->config_len;
	n += 4 + 4 * 8 + 2 + 2 * pose + 16 + 8 + 1 + 8 + 4 + strnlen(st->end, sizeof st->end - 1) +
	     4 + strnlen(st->message, sizeof st->message - 1);
	n += 4 + 3 * pose + 16 + 9 * 8 + 4 + 8 + rng;
	n += 8 + 4 + (uint64_t)st->mp->global.n * 28u;
	n += 24 + 8 + 16 + RASTER_BYTES;
	n += 12 + 16u * ((uint64_t)st->n_est + st->n_true + st->n_obs);
	n += 1;
	if (sim)
		n += 8 + 8 + 2 * pose + 10 * 8 + 4 + 1 + rng + rng + 4 + 4 + (cells + 7u) / 8u;
	return n;
}

long ckpt_config_text(const struct nbv_config *c, char *out, size_t cap)
{
	size_t n = 0;
	for (size_t i = 0; i < cfg_table_len; i++) {
		char val[CFG_STR_MAX];
		cfg_format_value(c, &cfg_table[i], val, sizeof val);
		int k = snprintf(out + n, cap - n, "%s = %s\n", cfg_table[i].name, val);
		if (k < 0 || (size_t)k >= cap - n)
			return NBV_EFULL;
		n += (size_t)k;
	}
	return (long)n;
}

int ckpt_save(const char *path, struct atomic_file *af, const struct ckpt_state *st,
	      const struct sim *sim, uint64_t *bytes)
{
	if (!path || !af || !st || !st->mp || st->config_len >= CKPT_CONFIG_MAX ||
	    st->n_est > st->path_cap || st->n_true > st->path_cap || st->n_obs > st->path_cap)
		return NBV_EINVAL;
	crc_init();
	const struct sim_coverage *cov = sim ? sim_coverage(sim) : NULL;
	size_t cells = sim ? sim_coverage_cells(sim) : 0;
	if (cells > CKPT_COV_CELLS_MAX)
		return NBV_EFULL;
	int rc = atomic_open(af, path);
	if (rc != NBV_OK)
		return rc;
	struct wr w = {af, 0, 0};
	const struct mapper *m = st->mp;
	w_bytes(&w, CKPT_MAGIC, 8);
	w_u32(&w, CKPT_VERSION);
	w_u32(&w, 0);
	uint64_t plen = payload_len(st, sim, cells);
	w_u64(&w, plen);
	/* config */
	w_u32(&w, st->config_len);
	w_bytes(&w, st->config, st->config_len);
	/* mission */
	w_u32(&w, st->steps);
	w_f64(&w, st->distance_m);
	w_f64(&w, st->turned_rad);
	w_f64(&w, st->t_first_s);
	w_f64(&w, st->t_last_s);
	w_u8(&w, st->have_t);
	w_u8(&w, st->have_truth);
	w_pose(&w, st->truth_at_scan);
	w_pose(&w, st->odom_now);
	w_u64(&w, st->log_size);
	w_u64(&w, st->log_lines);
	w_u32(&w, st->blocked_run);
	w_u32(&w, st->blocked_moves);
	w_u8(&w, st->ended);
	w_u32(&w, (uint32_t)st->status);
	w_u32(&w, (uint32_t)st->exit_code);
	w_str(&w, st->end, sizeof st->end);
	w_str(&w, st->message, sizeof st->message);
	/* mapper */
	w_u32(&w, m->step);
	w_pose(&w, m->obs_pose);
	w_pose(&w, m->pose);
	w_pose(&w, m->odom_last);
	w_f64(&w, m->v_theta_rad);
	w_f64(&w, m->v_xy_m);
	for (int i = 0; i < 9; i++)
		w_f64(&w, m->cov[i / 3][i % 3]);
	w_u32(&w, m->n_k);
	w_f64(&w, m->a_m);
	w_rng(&w, &m->rng);
	/* pmap */
	w_f64(&w, m->global.cell_m);
	w_u32(&w, m->global.n);
	for (uint32_t i = 0; i < m->global.n && i < PMAP_CAPACITY; i++) {
		const struct pmap_point *p = &m->global.pts[i];
		w_f64(&w, p->x);
		w_f64(&w, p->y);
		w_f64(&w, p->sigma);
		w_u32(&w, p->hits);
	}
	/* raster */
	const struct raster *r = &m->ras;
	w_f64(&w, r->cell_m);
	w_f64(&w, r->origin_x);
	w_f64(&w, r->origin_y);
	w_u32(&w, r->n_free);
	w_u32(&w, r->n_occ);
	w_u32(&w, (uint32_t)r->bb_x0);
	w_u32(&w, (uint32_t)r->bb_y0);
	w_u32(&w, (uint32_t)r->bb_x1);
	w_u32(&w, (uint32_t)r->bb_y1);
	w_bytes(&w, r->bits, RASTER_BYTES);
	/* paths */
	w_path(&w, st->est, st->n_est);
	w_path(&w, st->tru, st->n_true);
	w_path(&w, st->obs, st->n_obs);
	/* simulator */
	w_u8(&w, sim ? 1u : 0u);
	if (sim) {
		const struct sim_base_model *b = sim_base_model((struct sim *)(uintptr_t)sim);
		w_f64(&w, b->t_s);
		w_u64(&w, b->steps);
		w_pose(&w, b->truth);
		w_pose(&w, b->odom);
		const double d[10] = {b->v_mps,           b->omega_radps,   b->v_cmd_mps,
				      b->omega_cmd_radps, b->odom_v_mps,    b->odom_omega_radps,
				      b->wheel_left_m,    b->wheel_right_m, b->dist_m,
				      b->turn_rad};
		for (int i = 0; i < 10; i++)
			w_f64(&w, d[i]);
		w_u32(&w, b->collisions);
		w_u8(&w, b->blocked);
		w_rng(&w, &b->rng);
		struct sim_scan_state ss;
		sim_get_scan_state(sim, &ss);
		w_rng(&w, &ss.rng);
		w_u32(&w, ss.scans);
		w_u32(&w, (uint32_t)cells);
		uint8_t buf[512];
		size_t k = 0;
		for (size_t i = 0; i < cells; i += 8) { /* bounded by CKPT_COV_CELLS_MAX */
			uint8_t byte = 0;
			for (size_t j = 0; j < 8 && i + j < cells; j++)
				if (cov->seen[i + j])
					byte = (uint8_t)(byte | (1u << j));
			buf[k++] = byte;
			if (k == sizeof buf) {
				w_bytes(&w, buf, k);
				k = 0;
			}
		}
		w_bytes(&w, buf, k);
	}
	if (w.n != CKPT_HEADER + plen) { /* the size table and the writer disagree: a bug */
		atomic_abort(af);
		return NBV_EINVAL;
	}
	uint32_t crc = w.crc;
	w_u32(&w, crc);
	rc = atomic_commit(af);
	if (rc == NBV_OK && bytes)
		*bytes = w.n;
	return rc;
}

/* ---- reader: bounds-checked cursor, the first error sticks ------------------------- */

struct rd {
	const uint8_t *p;
	size_t n, at;
	bool bad;
	char *err;
	size_t err_len;
};

static void fail(struct rd *r, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void fail(struct rd *r, const char *fmt, ...)
{
	if (r->bad)
		return;
	r->bad = true;
	if (r->err && r->err_len) {
		va_list ap;
		va_start(ap, fmt);
		vsnprintf(r->err, r->err_len, fmt, ap);
		va_end(ap);
	}
}

static const uint8_t *r_take(struct rd *r, size_t n, const char *what)
{
	if (r->bad)
		return NULL;
	if (n > r->n - r->at) {
		fail(r, "truncated in %s (offset %zu)", what, r->at);
		return NULL;
	}
	const uint8_t *q = r->p + r->at;
	r->at += n;
	return q;
}

static uint8_t r_u8(struct rd *r, const char *what)
{
	const uint8_t *q = r_take(r, 1, what);
	return q ? q[0] : 0;
}

static bool r_bool(struct rd *r, const char *what)
{
	uint8_t v = r_u8(r, what);
	if (v > 1)
		fail(r, "bad flag %u in %s", v, what);
	return v == 1;
}

static uint32_t r_u32(struct rd *r, const char *what)
{
	const uint8_t *q = r_take(r, 4, what);
	uint32_t v = 0;
	for (int i = 0; q && i < 4; i++)
		v |= (uint32_t)q[i] << (8 * i);
	return v;
}

static uint64_t r_u64(struct rd *r, const char *what)
{
	const uint8_t *q = r_take(r, 8, what);
	uint64_t v = 0;
	for (int i = 0; q && i < 8; i++)
		v |= (uint64_t)q[i] << (8 * i);
	return v;
}

static double r_f64(struct rd *r, const char *what)
{
	uint64_t u = r_u64(r, what);
	double v;
	memcpy(&v, &u, sizeof v);
	if (!r->bad && !isfinite(v)) {
		fail(r, "non-finite number in %s", what);
		return 0.0;
	}
	return v;
}

static struct pose2 r_pose(struct rd *r, const char *what)
{
	struct pose2 p;
	p.x = r_f64(r, what);
	p.y = r_f64(r, what);
	p.theta = r_f64(r, what);
	return p;
}

static void r_str(struct rd *r, char *out, size_t cap, const char *what)
{
	uint32_t n = r_u32(r, what);
	out[0] = '\0';
	if (!r->bad && n >= cap) {
		fail(r, "%s too long (%u bytes)", what, n);
		return;
	}
	const uint8_t *q = r_take(r, n, what);
	if (!q)
		return;
	if (memchr(q, '\0', n)) {
		fail(r, "NUL byte in %s", what);
		return;
	}
	memcpy(out, q, n);
	out[n] = '\0';
}

static void r_rng(struct rd *r, struct rng *g, const char *what)
{
	bool zero = true;
	for (int i = 0; i < 4; i++) {
		g->s[i] = r_u64(r, what);
		zero = zero && g->s[i] == 0;
	}
	g->spare = r_f64(r, what);
	g->has_spare = r_bool(r, what);
	if (!r->bad && zero) /* xoshiro's one forbidden state: it would stay at 0 */
		fail(r, "all-zero PRNG state in %s", what);
}

static uint32_t r_path(struct rd *r, struct vec2 *out, uint32_t cap, const char *what)
{
	uint32_t n = r_u32(r, what);
	if (!r->bad && n > cap) {
		fail(r, "%s: %u points, more than %u", what, n, cap);
		return 0;
	}
	for (uint32_t i = 0; i < n && !r->bad; i++) {
		out[i].x = r_f64(r, what);
		out[i].y = r_f64(r, what);
	}
	return r->bad ? 0 : n;
}

/* Header and CRC; positions r after the header. */
static void r_header(struct rd *r)
{
	if (r->n < CKPT_HEADER + 4u) {
		fail(r, "truncated: %zu bytes, not a checkpoint", r->n);
		return;
	}
	if (memcmp(r->p, CKPT_MAGIC, 8) != 0) {
		fail(r, "not a checkpoint (bad magic)");
		return;
	}
	r->at = 8;
	uint32_t ver = r_u32(r, "header");
	if (ver != CKPT_VERSION) {
		fail(r, "format version %u, this program reads %u", ver, CKPT_VERSION);
		return;
	}
	(void)r_u32(r, "header");
	uint64_t plen = r_u64(r, "header");
	if (plen != r->n - CKPT_HEADER - 4u) {
		fail(r,
		     "length mismatch: header says %llu payload bytes, file has %zu (truncated?)",
		     (unsigned long long)plen, r->n - CKPT_HEADER - 4u);
		return;
	}
	crc_init();
	size_t body = r->n - 4u;
	uint32_t want = crc_update(0, r->p, body);
	uint32_t got = 0;
	for (int i = 0; i < 4; i++)
		got |= (uint32_t)r->p[body + (size_t)i] << (8 * i);
	if (got != want) {
		fail(r, "CRC mismatch (stored %08x, computed %08x): corrupt", got, want);
		return;
	}
	r->n = body; /* the sections end where the CRC starts */
}

static void r_mission(struct rd *r, struct ckpt_state *st)
{
	st->steps = r_u32(r, "mission");
	st->distance_m = r_f64(r, "mission");
	st->turned_rad = r_f64(r, "mission");
	st->t_first_s = r_f64(r, "mission");
	st->t_last_s = r_f64(r, "mission");
	st->have_t = r_bool(r, "mission");
	st->have_truth = r_bool(r, "mission");
	st->truth_at_scan = r_pose(r, "mission");
	st->odom_now = r_pose(r, "mission");
	st->log_size = r_u64(r, "mission");
	st->log_lines = r_u64(r, "mission");
	st->blocked_run = r_u32(r, "mission");
	st->blocked_moves = r_u32(r, "mission");
	st->ended = r_bool(r, "mission");
	st->status = (int32_t)r_u32(r, "mission");
	st->exit_code = (int32_t)r_u32(r, "mission");
	r_str(r, st->end, sizeof st->end, "end reason");
	r_str(r, st->message, sizeof st->message, "end message");
	if (!r->bad && (st->distance_m < 0 || st->turned_rad < 0 || st->log_lines > st->log_size ||
			st->blocked_run > st->blocked_moves || st->blocked_moves > st->steps))
		fail(r, "mission bookkeeping out of range");
	if (!r->bad && (st->exit_code < 0 || st->exit_code > 4))
		fail(r, "bad exit code %d", (int)st->exit_code);
}

static void r_mapper(struct rd *r, struct mapper *m)
{
	uint32_t step = r_u32(r, "mapper");
	m->obs_pose = r_pose(r, "mapper");
	m->pose = r_pose(r, "mapper");
	m->odom_last = r_pose(r, "mapper");
	m->v_theta_rad = r_f64(r, "mapper");
	m->v_xy_m = r_f64(r, "mapper");
	for (int i = 0; i < 9; i++)
		m->cov[i / 3][i % 3] = r_f64(r, "mapper covariance");
	m->n_k = r_u32(r, "mapper");
	m->a_m = r_f64(r, "mapper");
	r_rng(r, &m->rng, "mapper rng");
	if (r->bad)
		return;
	if (step > m->prm.step_limit || m->v_theta_rad < 0 || m->v_xy_m < 0 || m->a_m < 0 ||
	    !(m->cov[0][0] >= 0) || !(m->cov[1][1] >= 0) || !(m->cov[2][2] >= 0) ||
	    m->n_k > MAPPER_PARTIAL_CAP) {
		fail(r, "mapper state out of range");
		return;
	}
	m->step = step;
	m->have_partial = false;
	m->localized = false;
	m->n_cands = 0;
	/* pmap */
	double cell = r_f64(r, "map");
	uint32_t n = r_u32(r, "map");
	if (r->bad)
		return;
	if (cell != m->global.cell_m) {
		fail(r, "map cell %g m, the configuration's is %g m", cell, m->global.cell_m);
		return;
	}
	if (n > m->global.cap) {
		fail(r, "map: %u points, capacity %u", n, m->global.cap);
		return;
	}
	pmap_clear(&m->global);
	for (uint32_t i = 0; i < n && !r->bad; i++) {
		double x = r_f64(r, "map point");
		double y = r_f64(r, "map point");
		double s = r_f64(r, "map point");
		uint32_t hits = r_u32(r, "map point");
		if (r->bad)
			return;
		if (!(s > 0) || hits == 0 || fabs(x) > 1e6 || fabs(y) > 1e6) {
			fail(r, "map point %u out of range", i);
			return;
		}
		int32_t k = pmap_add(&m->global, x, y, s);
		if (k < 0) {
			fail(r, "map point %u: %s", i, nbv_strerror(k));
			return;
		}
		m->global.pts[k].hits = hits;
	}
	/* raster */
	struct raster *ras = &m->ras;
	double rc = r_f64(r, "raster");
	double ox = r_f64(r, "raster");
	double oy = r_f64(r, "raster");
	uint32_t nf = r_u32(r, "raster"), no = r_u32(r, "raster");
	int32_t bb[4];
	for (int i = 0; i < 4; i++)
		bb[i] = (int32_t)r_u32(r, "raster");
	const uint8_t *bits = r_take(r, RASTER_BYTES, "raster cells");
	if (r->bad)
		return;
	if (rc != ras->cell_m || fabs(ox) > 1e6 || fabs(oy) > 1e6) {
		fail(r, "raster cell %g m, the configuration's is %g m", rc, ras->cell_m);
		return;
	}
	uint32_t cf = 0, co = 0;
	int32_t x0 = (int32_t)RASTER_DIM, y0 = (int32_t)RASTER_DIM, x1 = -1, y1 = -1;
	for (uint32_t i = 0; i < RASTER_CELLS; i++) {
		unsigned v = ((unsigned)bits[i / 4u] >> (2u * (i % 4u))) & 3u;
		if (v == 0)
			continue;
		if (v == 3) {
			fail(r, "raster: bad cell state");
			return;
		}
		if (v == RASTER_FREE)
			cf++;
		else
			co++;
		int32_t cx = (int32_t)(i % RASTER_DIM), cy = (int32_t)(i / RASTER_DIM);
		x0 = cx < x0 ? cx : x0;
		x1 = cx > x1 ? cx : x1;
		y0 = cy < y0 ? cy : y0;
		y1 = cy > y1 ? cy : y1;
	}
	if (cf != nf || co != no) {
		fail(r, "raster: counts %u/%u do not match the cells (%u/%u)", nf, no, cf, co);
		return;
	}
	/* the stored box may be wider than the cells' (cells never go back to unknown
	 * today, but a box grown by a trace is harmless): it must contain them */
	bool empty = bb[0] > bb[2] || bb[1] > bb[3];
	bool inside = bb[0] >= 0 && bb[1] >= 0 && bb[2] < (int32_t)RASTER_DIM &&
		      bb[3] < (int32_t)RASTER_DIM;
	if (cf + co > 0 ? (empty || !inside || bb[0] > x0 || bb[1] > y0 || bb[2] < x1 || bb[3] < y1)
			: !empty) {
		fail(r, "raster: bounding box does not match the cells");
		return;
	}
	ras->origin_x = ox;
	ras->origin_y = oy;
	ras->n_free = nf;
	ras->n_occ = no;
	ras->bb_x0 = bb[0];
	ras->bb_y0 = bb[1];
	ras->bb_x1 = bb[2];
	ras->bb_y1 = bb[3];
	memcpy(ras->bits, bits, RASTER_BYTES);
}

static void r_sim(struct rd *r, struct ckpt_state *st)
{
	st->sim = r_bool(r, "simulator");
	if (r->bad || !st->sim)
		return;
	struct sim_base_model *b = &st->base;
	b->t_s = r_f64(r, "simulator");
	b->steps = r_u64(r, "simulator");
	b->truth = r_pose(r, "simulator");
	b->odom = r_pose(r, "simulator");
	double *d[10] = {&b->v_mps,           &b->omega_radps,   &b->v_cmd_mps,
			 &b->omega_cmd_radps, &b->odom_v_mps,    &b->odom_omega_radps,
			 &b->wheel_left_m,    &b->wheel_right_m, &b->dist_m,
			 &b->turn_rad};
	for (int i = 0; i < 10; i++)
		*d[i] = r_f64(r, "simulator");
	b->collisions = r_u32(r, "simulator");
	b->blocked = r_bool(r, "simulator");
	r_rng(r, &b->rng, "simulator base rng");
	r_rng(r, &st->scan.rng, "simulator scanner rng");
	st->scan.scans = r_u32(r, "simulator");
	st->n_cells = r_u32(r, "simulator");
	if (r->bad)
		return;
	if (b->t_s < 0 || st->n_cells > CKPT_COV_CELLS_MAX) {
		fail(r, "simulator state out of range");
		return;
	}
	if (!st->seen && st->n_cells > 0) {
		fail(r, "simulator coverage present but no buffer for it");
		return;
	}
	size_t nb = (st->n_cells + 7u) / 8u;
	const uint8_t *q = r_take(r, nb, "coverage");
	if (q && nb)
		memcpy(st->seen, q, nb);
}

int ckpt_parse(const uint8_t *buf, size_t len, struct ckpt_state *st, char *err, size_t err_len)
{
	if (err && err_len)
		err[0] = '\0';
	if (!buf || !st) {
		if (err && err_len)
			snprintf(err, err_len, "invalid arguments");
		return NBV_EINVAL;
	}
	struct rd r = {buf, len, 0, false, err, err_len};
	r_header(&r);
	uint32_t cn = r_u32(&r, "config");
	if (!r.bad && cn >= CKPT_CONFIG_MAX)
		fail(&r, "configuration too long (%u bytes)", cn);
	const uint8_t *ct = r_take(&r, cn, "config");
	if (ct) {
		if (memchr(ct, '\0', cn)) {
			fail(&r, "NUL byte in the configuration");
		} else {
			memcpy(st->config, ct, cn);
			st->config[cn] = '\0';
			st->config_len = cn;
		}
	}
	if (!r.bad && st->mp) {
		r_mission(&r, st);
		r_mapper(&r, st->mp);
		st->n_est = r_path(&r, st->est, st->path_cap, "estimated path");
		st->n_true = r_path(&r, st->tru, st->path_cap, "true path");
		st->n_obs = r_path(&r, st->obs, st->path_cap, "observation positions");
		r_sim(&r, st);
		if (!r.bad && r.at != r.n)
			fail(&r, "%zu bytes left over after the last section", r.n - r.at);
		if (!r.bad && st->steps != st->mp->step)
			fail(&r, "mission steps %u but mapper step %u", st->steps, st->mp->step);
	}
	return r.bad ? NBV_EPARSE : NBV_OK;
}

int ckpt_load(const char *path, struct ckpt_state *st, char *err, size_t err_len)
{
	/* Static: read once at start-up; too large for a stack. */
	static uint8_t buf[CKPT_FILE_MAX + 1];
	if (!path || !st)
		return NBV_EINVAL;
	/* O_NONBLOCK: a FIFO (or a device) by that name must not block the open. */
	int fd = open(path, O_RDONLY | O_CLOEXEC | O_NONBLOCK);
	if (fd < 0) {
		int e = errno;
		snprintf(err, err_len, "%s: %s", path,
			 e == ENOENT ? "no checkpoint (was the mission run with this --out?)"
				     : strerror(e));
		return e == ENOENT ? NBV_ENOENT : NBV_EIO;
	}
	struct stat fst;
	if (fstat(fd, &fst) != 0 || !S_ISREG(fst.st_mode)) {
		snprintf(err, err_len, "%s: not a regular file (a checkpoint is one)", path);
		close(fd);
		return NBV_EPARSE;
	}
	(void)fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) & ~O_NONBLOCK);
	size_t len = 0;
	for (;;) { /* bounded by CKPT_FILE_MAX + 1 bytes */
		ssize_t k = read(fd, buf + len, sizeof buf - len);
		if (k < 0 && errno == EINTR)
			continue;
		if (k < 0) {
			snprintf(err, err_len, "%s: read failed: %s", path, strerror(errno));
			close(fd);
			return NBV_EIO;
		}
		if (k == 0)
			break;
		len += (size_t)k;
		if (len > CKPT_FILE_MAX) {
			snprintf(err, err_len, "%s: larger than %u bytes", path, CKPT_FILE_MAX);
			close(fd);
			return NBV_EFULL;
		}
	}
	close(fd);
	char why[256];
	int rc = ckpt_parse(buf, len, st, why, sizeof why);
	if (rc != NBV_OK)
		snprintf(err, err_len, "%s: %s", path, why);
	return rc;
}

int ckpt_resume_config(const char *dir, struct nbv_config *c, char *err, size_t err_len)
{
	static struct ckpt_state st; /* 32 KiB of config text: keep it off the stack */
	char path[ATOMIC_PATH_MAX];
	int n = snprintf(path, sizeof path, "%s/%s", dir, CKPT_NAME);
	if (n < 0 || (size_t)n >= sizeof path || strlen(dir) >= sizeof c->out) {
		snprintf(err, err_len, "--resume: directory name too long");
		return NBV_EINVAL;
	}
	memset(&st, 0, sizeof st);
	int rc = ckpt_load(path, &st, err, err_len);
	if (rc != NBV_OK)
		return rc;
	bool quiet = c->quiet;
	rc = cfg_defaults(c);
	if (rc == NBV_OK)
		rc = cfg_parse_buffer(c, path, st.config, st.config_len, err, err_len);
	if (rc == NBV_OK)
		rc = cfg_validate(c, err, err_len);
	if (rc != NBV_OK)
		return rc;
	memcpy(c->out, dir, strlen(dir) + 1);
	c->quiet = quiet;
	c->resume = true;
	return NBV_OK;
}

int ckpt_reopen_log(struct linelog *l, const char *path, uint64_t size, uint64_t lines)
{
	l->fd = -1;
	l->sys_errno = 0;
	int fd = open(path, O_WRONLY | O_APPEND | O_CLOEXEC | O_NONBLOCK);
	if (fd < 0) {
		l->sys_errno = errno;
		return NBV_EIO;
	}
	struct stat stt;
	if (fstat(fd, &stt) != 0) {
		l->sys_errno = errno;
		close(fd);
		return NBV_EIO;
	}
	if (!S_ISREG(stt.st_mode)) {
		close(fd);
		return NBV_ESTATE; /* a FIFO or device by that name is not our log */
	}
	(void)fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) & ~O_NONBLOCK);
	if ((uint64_t)stt.st_size < size) {
		close(fd);
		return NBV_ESTATE;
	}
	if ((uint64_t)stt.st_size > size && (ftruncate(fd, (off_t)size) != 0 || fsync(fd) != 0)) {
		l->sys_errno = errno;
		close(fd);
		return NBV_EIO;
	}
	l->fd = fd;
	l->size = size;
	l->lines = lines;
	return NBV_OK;
}

int ckpt_apply_sim(const struct ckpt_state *st, struct sim *sim)
{
	if (!st->sim || !sim)
		return NBV_EINVAL;
	size_t cells = sim_coverage_cells(sim);
	if (cells != st->n_cells)
		return NBV_EINVAL;
	struct sim_base_model *b = sim_base_model(sim);
	struct sim_base_params p = b->p; /* the running sim's: the configuration is the same */
	*b = st->base;
	b->p = p;
	sim_set_scan_state(sim, &st->scan);
	if (cells > 0) {
		/* unpack in chunks through a bounded buffer (no allocation) */
		static uint8_t unpacked[CKPT_COV_CELLS_MAX];
		for (size_t i = 0; i < cells; i++)
			unpacked[i] =
				(uint8_t)(((unsigned)st->seen[i / 8u] >> (unsigned)(i % 8u)) & 1u);
		return sim_set_coverage_seen(sim, unpacked, cells);
	}
	return NBV_OK;
}

void ckpt_rebase_odom(const struct ckpt_state *st, struct pose2 odom_now)
{
	/* T maps the checkpoint's odometry frame onto today's: T * odom_ckpt = odom_now. */
	struct pose2 t = pose_compose(odom_now, pose_inverse(st->odom_now));
	st->mp->odom_last = pose_compose(t, st->mp->odom_last);
}
