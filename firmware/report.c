/* report.html and the records it is built from (report.h). */
#include "firmware/report.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "core/nbv_err.h"
#include "core/raster.h"
#include "firmware/jsonw.h"

static char rec[REPORT_RECORD_MAX];

static int append(struct linelog *log, struct jsonw *w)
{
	long n = jw_finish(w);
	if (n < 0)
		return (int)n;
	if ((size_t)n + 1 >= sizeof rec)
		return NBV_EFULL;
	rec[n] = '\n';
	return linelog_append(log, rec, (size_t)n + 1);
}

int report_log_world(struct linelog *log, const struct vec2 *a, const struct vec2 *b, size_t n)
{
	struct jsonw w;
	jw_init(&w, rec, sizeof rec - 1);
	jw_obj(&w, NULL);
	jw_str(&w, "type", "world");
	jw_int(&w, "walls_total", (long long)n);
	jw_arr(&w, "walls");
	for (size_t i = 0; i < n && i < REPORT_WALLS_MAX; i++) {
		jw_fixed(&w, NULL, a[i].x, 3);
		jw_fixed(&w, NULL, a[i].y, 3);
		jw_fixed(&w, NULL, b[i].x, 3);
		jw_fixed(&w, NULL, b[i].y, 3);
	}
	jw_end(&w);
	jw_end(&w);
	return append(log, &w);
}

static void flat(struct jsonw *w, const char *key, const struct vec2 *p, size_t n)
{
	jw_arr(w, key);
	for (size_t i = 0; p && i < n; i++) {
		jw_fixed(w, NULL, p[i].x, 3);
		jw_fixed(w, NULL, p[i].y, 3);
	}
	jw_end(w);
}

/* Free runs of row cy from cx on: the next run's start and length (0: none left). */
static int32_t next_run(const struct raster *r, int32_t cy, int32_t *cx)
{
	while (*cx <= r->bb_x1 && raster_get(r, *cx, cy) != RASTER_FREE)
		(*cx)++;
	int32_t x0 = *cx;
	while (*cx <= r->bb_x1 && raster_get(r, *cx, cy) == RASTER_FREE)
		(*cx)++;
	return *cx - x0;
}

/* Numbers the raster's runs need (bounded by the raster's size). */
static size_t raster_numbers(const struct raster *r)
{
	size_t k = 0;
	for (int32_t cy = r->bb_y0; cy <= r->bb_y1 && r->bb_x0 <= r->bb_x1; cy++) {
		int32_t cx = r->bb_x0;
		size_t runs = 0;
		while (next_run(r, cy, &cx) > 0)
			runs++;
		k += runs ? 1 + 2 * runs : 0;
	}
	return k;
}

/* The raster's free cells as runs per row: [cy, cx, len, cx, len, ...]. */
static void raster_runs(struct jsonw *w, const struct raster *r)
{
	jw_obj(w, "raster");
	jw_num(w, "cell_m", r->cell_m);
	jw_num(w, "x0", r->origin_x);
	jw_num(w, "y0", r->origin_y);
	jw_arr(w, "rows");
	for (int32_t cy = r->bb_y0; cy <= r->bb_y1 && r->bb_x0 <= r->bb_x1; cy++) {
		int32_t cx = r->bb_x0, len;
		bool open = false;
		while ((len = next_run(r, cy, &cx)) > 0) {
			if (!open) {
				jw_arr(w, NULL);
				jw_int(w, NULL, cy);
				open = true;
			}
			jw_int(w, NULL, cx - len);
			jw_int(w, NULL, len);
		}
		if (open)
			jw_end(w);
	}
	jw_end(w);
	jw_end(w);
}

int report_log_trace(struct linelog *log, const struct report_trace *t, const struct mapper *mp,
		     const struct nbv_devices *dev)
{
	if (!log || !t || !mp)
		return NBV_EINVAL;
	struct jsonw w;
	jw_init(&w, rec, sizeof rec - 1);
	jw_obj(&w, NULL);
	jw_str(&w, "type", "trace");
	jw_int(&w, "step", t->step);
	jw_num(&w, "distance_m", t->distance_m);
	struct dev_truth_metrics tm;
	if (dev && dev->simulated && dev_truth_metrics(dev, &mp->global, &tm) == NBV_OK) {
		jw_num(&w, "coverage", tm.coverage);
		jw_num(&w, "map_err_mean_m", tm.map_err_mean_m);
		jw_num(&w, "map_err_rms_m", tm.map_err_rms_m);
		jw_num(&w, "completeness", tm.completeness);
	}
	flat(&w, "est", t->est, t->n_est);
	flat(&w, "true", t->tru, t->n_tru);
	jw_bool(&w, "blocked", t->blocked);
	const struct pmap *m = &mp->global;
	uint32_t stride = m->n > REPORT_MAP_MAX ? (m->n + REPORT_MAP_MAX - 1) / REPORT_MAP_MAX : 1;
	jw_obj(&w, "map");
	jw_int(&w, "n", m->n);
	jw_int(&w, "stride", stride);
	jw_arr(&w, "pts");
	for (uint32_t i = 0; i < m->n; i += stride) {
		jw_fixed(&w, NULL, m->pts[i].x, 3);
		jw_fixed(&w, NULL, m->pts[i].y, 3);
	}
	jw_end(&w);
	jw_end(&w);
	if (raster_numbers(&mp->ras) <= REPORT_RASTER_MAX) {
		raster_runs(&w, &mp->ras);
	} else {
		jw_null(&w, "raster");
		jw_bool(&w, "raster_truncated", true);
	}
	jw_end(&w);
	return append(log, &w);
}

/* Copy run.jsonl into the page: every '<' as the JSON escape of U+003C (it can only
 * stand inside a string), so no "</script>" or "<!--" can end the block. */
static int embed_log(struct atomic_file *f, FILE *in)
{
	static char buf[65536], out[6 * 65536];
	unsigned long long total = 0;
	size_t n;
	while ((n = fread(buf, 1, sizeof buf, in)) > 0) {
		total += n;
		if (total > REPORT_LOG_MAX)
			return NBV_EFULL;
		size_t k = 0;
		for (size_t i = 0; i < n; i++) {
			if (buf[i] == '<') {
				memcpy(out + k, "\\u003c", 6);
				k += 6;
			} else {
				out[k++] = buf[i];
			}
		}
		int rc = atomic_write(f, out, k);
		if (rc != NBV_OK)
			return rc;
	}
	return ferror(in) ? NBV_EIO : NBV_OK;
}

int report_write(struct atomic_file *f, const char *dir)
{
	char in_path[ATOMIC_PATH_MAX], out_path[ATOMIC_PATH_MAX];
	int a = snprintf(in_path, sizeof in_path, "%s/run.jsonl", dir);
	int b = snprintf(out_path, sizeof out_path, "%s/report.html", dir);
	if (!f || !dir || a < 0 || b < 0 || (size_t)a >= sizeof in_path ||
	    (size_t)b >= sizeof out_path)
		return NBV_EINVAL;
	FILE *in = fopen(in_path, "rb");
	if (!in)
		return errno == ENOENT ? NBV_ENOENT : NBV_EIO;
	int rc = atomic_open(f, out_path);
	if (rc != NBV_OK) {
		fclose(in);
		return rc;
	}
	for (size_t i = 0; report_page_head[i]; i++)
		atomic_printf(f, "%s", report_page_head[i]);
	atomic_printf(f, "<script id=\"log\" type=\"application/x-ndjson\">\n");
	rc = embed_log(f, in);
	fclose(in);
	if (rc != NBV_OK) {
		atomic_abort(f);
		return rc;
	}
	for (size_t i = 0; report_page_tail[i]; i++)
		atomic_printf(f, "%s", report_page_tail[i]);
	return atomic_commit(f);
}
