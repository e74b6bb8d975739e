/* Run directories (rundir.h). */
#include "firmware/rundir.h"

#include <dirent.h>
#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "core/nbv_err.h"
#include "firmware/checkpoint.h"

#define RUNDIR_PATH_MAX   4096u
#define RUNDIR_SUFFIX_MAX 999 /* "-2" .. "-999": missions started within one second */

static bool exists_in(const char *dir, const char *name)
{
	char p[RUNDIR_PATH_MAX];
	int n = snprintf(p, sizeof p, "%s/%s", dir, name);
	struct stat st;
	return n > 0 && (size_t)n < sizeof p && stat(p, &st) == 0;
}

bool rundir_holds_mission(const char *dir)
{
	return dir && (exists_in(dir, "run.jsonl") || exists_in(dir, "summary.json") ||
		       exists_in(dir, CKPT_NAME));
}

int rundir_new(const char *state_dir, char *out, size_t out_len, char *err, size_t err_len)
{
	if (!state_dir || !state_dir[0] || !out)
		return NBV_EINVAL;
	if (mkdir(state_dir, 0755) != 0 && errno != EEXIST) {
		snprintf(err, err_len, "cannot create the state directory %s: %s", state_dir,
			 strerror(errno));
		return NBV_EIO;
	}
	time_t now = time(NULL);
	struct tm tm;
	char stamp[RUNDIR_NAME_MAX], name[RUNDIR_NAME_MAX + 8];
	if (!gmtime_r(&now, &tm) || strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &tm) == 0)
		return NBV_EINVAL;
	for (int k = 1; k <= RUNDIR_SUFFIX_MAX; k++) {
		if (k == 1)
			snprintf(name, sizeof name, "%s", stamp);
		else
			snprintf(name, sizeof name, "%s-%d", stamp, k);
		int n = snprintf(out, out_len, "%s/%s", state_dir, name);
		if (n < 0 || (size_t)n >= out_len)
			return NBV_EINVAL;
		if (mkdir(out, 0755) == 0)
			break;
		if (errno != EEXIST || k == RUNDIR_SUFFIX_MAX) {
			snprintf(err, err_len, "cannot create %s: %s", out, strerror(errno));
			return NBV_EIO;
		}
	}
	/* latest: a new symlink renamed over the old one, so it is never missing. */
	char tmp[RUNDIR_PATH_MAX], link[RUNDIR_PATH_MAX];
	int a = snprintf(tmp, sizeof tmp, "%s/.latest.tmp.%ld", state_dir, (long)getpid());
	int b = snprintf(link, sizeof link, "%s/latest", state_dir);
	if (a < 0 || (size_t)a >= sizeof tmp || b < 0 || (size_t)b >= sizeof link)
		return NBV_EINVAL;
	(void)unlink(tmp);
	if (symlink(name, tmp) != 0 || rename(tmp, link) != 0) {
		snprintf(err, err_len, "cannot point %s at %s: %s", link, name, strerror(errno));
		(void)unlink(tmp);
		return NBV_EIO;
	}
	return NBV_OK;
}

/* Finished: summary.json says exit_code 0 (the mission ended by a mission rule). */
static bool finished(const char *dir)
{
	char p[RUNDIR_PATH_MAX], buf[4096];
	int n = snprintf(p, sizeof p, "%s/summary.json", dir);
	if (n < 0 || (size_t)n >= sizeof p)
		return false;
	FILE *f = fopen(p, "r");
	if (!f)
		return false;
	size_t k = fread(buf, 1, sizeof buf - 1, f);
	fclose(f);
	buf[k] = '\0';
	return strstr(buf, "\"exit_code\":0") != NULL;
}

int rundir_last_unfinished(const char *state_dir, char *out, size_t out_len, char *err,
			   size_t err_len)
{
	DIR *d = state_dir ? opendir(state_dir) : NULL;
	if (!d) {
		snprintf(err, err_len, "cannot read the state directory %s: %s",
			 state_dir ? state_dir : "", strerror(errno));
		return NBV_ENOENT;
	}
	char best[RUNDIR_NAME_MAX] = "";
	struct dirent *e;
	for (unsigned i = 0; i < RUNDIR_SCAN_MAX && (e = readdir(d)) != NULL; i++) {
		/* the names sort by time: "2026..." */
		if (e->d_name[0] < '0' || e->d_name[0] > '9' || strlen(e->d_name) >= sizeof best ||
		    strcmp(e->d_name, best) <= 0)
			continue;
		char p[RUNDIR_PATH_MAX];
		int n = snprintf(p, sizeof p, "%s/%s", state_dir, e->d_name);
		if (n < 0 || (size_t)n >= sizeof p || !exists_in(p, CKPT_NAME) || finished(p))
			continue;
		snprintf(best, sizeof best, "%s", e->d_name);
	}
	closedir(d);
	if (!best[0]) {
		snprintf(err, err_len, "no unfinished mission with a checkpoint in %s", state_dir);
		return NBV_ENOENT;
	}
	int n = snprintf(out, out_len, "%s/%s", state_dir, best);
	return n > 0 && (size_t)n < out_len ? NBV_OK : NBV_EINVAL;
}
