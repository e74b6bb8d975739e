#include "firmware/gridmap.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <yaml.h>

#include "core/nbv_err.h"

static struct gridmap g_static; /* gridmap_save_mapper / gridmap_of_mapper (4 MiB) */

static void grow(double *lo, double *hi, double v)
{
	if (v < *lo)
		*lo = v;
	if (v > *hi)
		*hi = v;
}

int gridmap_build(struct gridmap *g, const struct raster *ras, const struct pmap *map, double res_m)
{
	if (!g || !ras || !map || (res_m > 0.0 && !isfinite(res_m)))
		return NBV_EINVAL;
	if (!(res_m > 0.0))
		res_m = GRIDMAP_DEFAULT_RES_M;
	double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
	if (ras->bb_x0 <= ras->bb_x1) {
		grow(&x0, &x1, ras->origin_x + (double)ras->bb_x0 * ras->cell_m);
		grow(&x0, &x1, ras->origin_x + (double)(ras->bb_x1 + 1) * ras->cell_m);
		grow(&y0, &y1, ras->origin_y + (double)ras->bb_y0 * ras->cell_m);
		grow(&y0, &y1, ras->origin_y + (double)(ras->bb_y1 + 1) * ras->cell_m);
	}
	for (uint32_t i = 0; i < map->n && i < PMAP_CAPACITY; i++) {
		grow(&x0, &x1, map->pts[i].x);
		grow(&y0, &y1, map->pts[i].y);
	}
	if (!(x0 <= x1)) { /* nothing known: a small grid around the raster centre */
		x0 = x1 = ras->origin_x + 0.5 * RASTER_DIM * ras->cell_m;
		y0 = y1 = ras->origin_y + 0.5 * RASTER_DIM * ras->cell_m;
	}
	/* coarser until it fits (bounded: each pass doubles the cell) */
	const double inner = (double)(GRIDMAP_MAX_SIDE - 2u * GRIDMAP_PAD_CELLS - 1u);
	for (int k = 0; k < 40 && (x1 - x0 > inner * res_m || y1 - y0 > inner * res_m); k++)
		res_m *= 2.0;
	/* snap the origin to the resolution so successive grids line up */
	double ox = (floor(x0 / res_m) - GRIDMAP_PAD_CELLS) * res_m;
	double oy = (floor(y0 / res_m) - GRIDMAP_PAD_CELLS) * res_m;
	ox = round(ox * 1e9) / 1e9; /* -0.15, not -0.15000000000000002, in map.yaml */
	oy = round(oy * 1e9) / 1e9;
	g->res_m = res_m;
	g->ox_m = ox;
	g->oy_m = oy;
	g->w = (uint32_t)(floor((x1 - ox) / res_m)) + 1u + GRIDMAP_PAD_CELLS;
	g->h = (uint32_t)(floor((y1 - oy) / res_m)) + 1u + GRIDMAP_PAD_CELLS;
	if (g->w > GRIDMAP_MAX_SIDE)
		g->w = GRIDMAP_MAX_SIDE;
	if (g->h > GRIDMAP_MAX_SIDE)
		g->h = GRIDMAP_MAX_SIDE;
	for (uint32_t j = 0; j < g->h; j++) {
		double y = oy + ((double)j + 0.5) * res_m;
		int8_t *row = g->cell + (size_t)j * g->w;
		for (uint32_t i = 0; i < g->w; i++) {
			double x = ox + ((double)i + 0.5) * res_m;
			row[i] = raster_at(ras, x, y) == RASTER_FREE ? GRIDMAP_FREE
								     : GRIDMAP_UNKNOWN;
		}
	}
	for (uint32_t k = 0; k < map->n && k < PMAP_CAPACITY; k++) {
		double fi = floor((map->pts[k].x - ox) / res_m);
		double fj = floor((map->pts[k].y - oy) / res_m);
		if (fi >= 0 && fj >= 0 && fi < (double)g->w && fj < (double)g->h)
			g->cell[(size_t)fj * g->w + (size_t)fi] = GRIDMAP_OCCUPIED;
	}
	return NBV_OK;
}

/* ---- YAML (libyaml's emitter, so quoting follows YAML's rules) ------------------------- */

struct ybuf {
	char *p;
	size_t cap, len;
	bool full;
};

static int ybuf_write(void *data, unsigned char *buffer, size_t size)
{
	struct ybuf *b = data;
	if (b->len + size >= b->cap) {
		b->full = true;
		return 0;
	}
	memcpy(b->p + b->len, buffer, size);
	b->len += size;
	return 1;
}

/* plain: a number or keyword; otherwise text the emitter quotes where YAML needs it */
static int emit_scalar(yaml_emitter_t *em, const char *text, bool plain)
{
	yaml_event_t ev;
	if (!yaml_scalar_event_initialize(&ev, NULL, NULL, (yaml_char_t *)(uintptr_t)text,
					  (int)strlen(text), 1, 1,
					  plain ? YAML_PLAIN_SCALAR_STYLE : YAML_ANY_SCALAR_STYLE))
		return 0;
	return yaml_emitter_emit(em, &ev);
}

static int emit_kv(yaml_emitter_t *em, const char *key, const char *val, bool plain)
{
	return emit_scalar(em, key, true) && emit_scalar(em, val, plain);
}

/* Shortest %g text that reads back as v (map origins and resolutions stay readable). */
static void num_text(char *buf, size_t n, double v)
{
	for (int prec = 6; prec <= 17; prec++) {
		snprintf(buf, n, "%.*g", prec, v);
		if (strtod(buf, NULL) == v)
			return;
	}
}

int gridmap_yaml(const struct gridmap *g, const char *image, char *buf, size_t cap)
{
	if (!g || !image || !buf || cap == 0)
		return NBV_EINVAL;
	struct ybuf b = {buf, cap, 0, false};
	yaml_emitter_t em;
	yaml_event_t ev;
	if (!yaml_emitter_initialize(&em))
		return NBV_EIO;
	yaml_emitter_set_output(&em, ybuf_write, &b);
	yaml_emitter_set_unicode(&em, 1);
	char res[32], ox[32], oy[32], occ[32], fr[32];
	num_text(res, sizeof res, g->res_m);
	num_text(ox, sizeof ox, g->ox_m);
	num_text(oy, sizeof oy, g->oy_m);
	num_text(occ, sizeof occ, GRIDMAP_OCC_TH);
	num_text(fr, sizeof fr, GRIDMAP_FREE_TH);
	int ok =
		yaml_stream_start_event_initialize(&ev, YAML_UTF8_ENCODING) &&
		yaml_emitter_emit(&em, &ev) &&
		yaml_document_start_event_initialize(&ev, NULL, NULL, NULL, 1) &&
		yaml_emitter_emit(&em, &ev) &&
		yaml_mapping_start_event_initialize(&ev, NULL, NULL, 1, YAML_BLOCK_MAPPING_STYLE) &&
		yaml_emitter_emit(&em, &ev) && emit_kv(&em, "image", image, false) &&
		emit_kv(&em, "mode", "trinary", true) && emit_kv(&em, "resolution", res, true) &&
		emit_scalar(&em, "origin", true) &&
		yaml_sequence_start_event_initialize(&ev, NULL, NULL, 1,
						     YAML_FLOW_SEQUENCE_STYLE) &&
		yaml_emitter_emit(&em, &ev) && emit_scalar(&em, ox, true) &&
		emit_scalar(&em, oy, true) && emit_scalar(&em, "0", true) &&
		yaml_sequence_end_event_initialize(&ev) && yaml_emitter_emit(&em, &ev) &&
		emit_kv(&em, "negate", "0", true) && emit_kv(&em, "occupied_thresh", occ, true) &&
		emit_kv(&em, "free_thresh", fr, true) && yaml_mapping_end_event_initialize(&ev) &&
		yaml_emitter_emit(&em, &ev) && yaml_document_end_event_initialize(&ev, 1) &&
		yaml_emitter_emit(&em, &ev) && yaml_stream_end_event_initialize(&ev) &&
		yaml_emitter_emit(&em, &ev) && yaml_emitter_flush(&em);
	yaml_emitter_delete(&em);
	if (b.full)
		return NBV_EFULL;
	if (!ok)
		return NBV_EIO;
	if (b.len > 0 && buf[b.len - 1] != '\n') {
		if (b.len + 1 >= cap)
			return NBV_EFULL;
		buf[b.len++] = '\n';
	}
	buf[b.len] = '\0';
	return (int)b.len;
}

static int join(char *dst, const char *dir, const char *name)
{
	int n = snprintf(dst, ATOMIC_PATH_MAX, "%s/%s", dir, name);
	return n < 0 || (size_t)n >= ATOMIC_PATH_MAX ? NBV_EINVAL : NBV_OK;
}

int gridmap_write(struct atomic_file *f, const char *dir, const struct gridmap *g)
{
	static char path[ATOMIC_PATH_MAX];
	static uint8_t row[GRIDMAP_MAX_SIDE];
	if (!f || !dir || !g || g->w == 0 || g->h == 0)
		return NBV_EINVAL;
	int rc = join(path, dir, "map.pgm");
	if (rc == NBV_OK)
		rc = atomic_open(f, path);
	if (rc != NBV_OK)
		return rc;
	atomic_printf(f, "P5\n# CREATOR: nbvmap %.4f m/pix\n%u %u\n255\n", g->res_m, g->w, g->h);
	for (uint32_t j = g->h; j-- > 0;) {
		const int8_t *c = g->cell + (size_t)j * g->w;
		for (uint32_t i = 0; i < g->w; i++)
			row[i] = c[i] == GRIDMAP_OCCUPIED ? 0u : c[i] == GRIDMAP_FREE ? 254u : 205u;
		atomic_write(f, row, g->w);
	}
	if ((rc = atomic_commit(f)) != NBV_OK)
		return rc;
	char yaml[GRIDMAP_YAML_MAX];
	int n = gridmap_yaml(g, "map.pgm", yaml, sizeof yaml);
	if (n < 0)
		return n;
	if ((rc = join(path, dir, "map.yaml")) != NBV_OK)
		return rc;
	return atomic_write_file(f, path, yaml, (size_t)n);
}

const struct gridmap *gridmap_of_mapper(const struct mapper *mp)
{
	if (!mp || gridmap_build(&g_static, &mp->ras, &mp->global, GRIDMAP_DEFAULT_RES_M))
		return NULL;
	return &g_static;
}

const struct gridmap *gridmap_last(void)
{
	return g_static.w ? &g_static : NULL;
}

int gridmap_save_mapper(struct atomic_file *f, const char *dir, const struct mapper *mp)
{
	const struct gridmap *g = gridmap_of_mapper(mp);
	return g ? gridmap_write(f, dir, g) : NBV_EINVAL;
}
