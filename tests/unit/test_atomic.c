/* Atomic whole-file writes and the append-only line log. */
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <setjmp.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "firmware/atomic.h"

static struct atomic_file af;
static char dir[64];

static int setup(void **state)
{
	(void)state;
	snprintf(dir, sizeof dir, "/tmp/nbv_test_atomic_XXXXXX");
	return mkdtemp(dir) ? 0 : -1;
}

static int teardown(void **state)
{
	(void)state;
	DIR *d = opendir(dir);
	if (d) {
		struct dirent *e;
		while ((e = readdir(d)) != NULL) {
			if (e->d_name[0] == '.' && (!e->d_name[1] || e->d_name[1] == '.'))
				continue;
			char p[512];
			snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
			unlink(p);
		}
		closedir(d);
	}
	rmdir(dir);
	return 0;
}

/* Files in dir (including hidden temporaries). */
static int count_files(void)
{
	DIR *d = opendir(dir);
	assert_non_null(d);
	int n = 0;
	struct dirent *e;
	while ((e = readdir(d)) != NULL)
		if (!(e->d_name[0] == '.' && (!e->d_name[1] || e->d_name[1] == '.')))
			n++;
	closedir(d);
	return n;
}

static size_t slurp(const char *path, char *buf, size_t cap)
{
	FILE *fp = fopen(path, "rb");
	assert_non_null(fp);
	size_t n = fread(buf, 1, cap, fp);
	fclose(fp);
	return n;
}

static void path_of(char *out, size_t len, const char *name)
{
	snprintf(out, len, "%s/%s", dir, name);
}

static void test_write_replace(void **state)
{
	(void)state;
	char p[128], buf[256];
	path_of(p, sizeof p, "a.txt");
	assert_int_equal(atomic_write_file(&af, p, "old\n", 4), NBV_OK);
	assert_int_equal(atomic_open(&af, p), NBV_OK);
	assert_int_equal(count_files(), 2); /* a.txt and its temporary */
	/* readers still see the old file while the new one is written */
	assert_int_equal(slurp(p, buf, sizeof buf), 4);
	for (int i = 0; i < 3; i++)
		assert_int_equal(atomic_printf(&af, "line %d\n", i), NBV_OK);
	assert_int_equal(atomic_commit(&af), NBV_OK);
	size_t n = slurp(p, buf, sizeof buf);
	assert_int_equal(n, 21);
	assert_memory_equal(buf, "line 0\nline 1\nline 2\n", 21);
	assert_int_equal(count_files(), 1);
	struct stat st;
	assert_int_equal(stat(p, &st), 0);
	assert_int_equal(st.st_mode & 0777, 0644);
}

static void test_large_write(void **state)
{
	(void)state;
	char p[128];
	path_of(p, sizeof p, "big.txt");
	assert_int_equal(atomic_open(&af, p), NBV_OK);
	/* several buffer lengths, through both printf and write */
	for (unsigned i = 0; i < 30000; i++)
		assert_int_equal(atomic_printf(&af, "%08u\n", i), NBV_OK);
	static char blk[100000];
	memset(blk, 'z', sizeof blk);
	assert_int_equal(atomic_write(&af, blk, sizeof blk), NBV_OK);
	assert_int_equal(atomic_commit(&af), NBV_OK);
	static char back[400000];
	size_t n = slurp(p, back, sizeof back);
	assert_int_equal(n, 30000u * 9u + sizeof blk);
	assert_memory_equal(back + 9 * 12345, "00012345\n", 9);
	assert_int_equal(back[n - 1], 'z');
}

static void test_abort_keeps_old(void **state)
{
	(void)state;
	char p[128], buf[64];
	path_of(p, sizeof p, "keep.txt");
	assert_int_equal(atomic_write_file(&af, p, "precious\n", 9), NBV_OK);
	assert_int_equal(atomic_open(&af, p), NBV_OK);
	assert_int_equal(atomic_printf(&af, "half-written"), NBV_OK);
	atomic_abort(&af);
	atomic_abort(&af); /* idempotent */
	assert_int_equal(slurp(p, buf, sizeof buf), 9);
	assert_memory_equal(buf, "precious\n", 9);
	assert_int_equal(count_files(), 1);
}

/* A write that really fails (file size limit) leaves the old file intact. */
static void test_failed_write_keeps_old(void **state)
{
	(void)state;
	char p[128], buf[64];
	path_of(p, sizeof p, "limit.txt");
	assert_int_equal(atomic_write_file(&af, p, "old content\n", 12), NBV_OK);
	struct rlimit old, lim;
	assert_int_equal(getrlimit(RLIMIT_FSIZE, &old), 0);
	void (*prev)(int) = signal(SIGXFSZ, SIG_IGN);
	lim = old;
	lim.rlim_cur = 4096;
	assert_int_equal(setrlimit(RLIMIT_FSIZE, &lim), 0);
	assert_int_equal(atomic_open(&af, p), NBV_OK);
	static char blk[200000];
	memset(blk, 'x', sizeof blk);
	int rc = atomic_write(&af, blk, sizeof blk); /* may fail at a buffer flush */
	int rc2 = atomic_commit(&af);
	assert_int_equal(setrlimit(RLIMIT_FSIZE, &old), 0);
	signal(SIGXFSZ, prev);
	assert_true(rc == NBV_EFULL || rc == NBV_OK);
	assert_int_equal(rc2, NBV_EFULL);
	assert_int_equal(af.sys_errno, EFBIG);
	assert_int_equal(slurp(p, buf, sizeof buf), 12);
	assert_memory_equal(buf, "old content\n", 12);
	assert_int_equal(count_files(), 1); /* no temporary left */
}

static void test_rename_failure(void **state)
{
	(void)state;
	char p[128], f[160];
	path_of(p, sizeof p, "adir");
	assert_int_equal(mkdir(p, 0755), 0);
	snprintf(f, sizeof f, "%s/inner", p);
	assert_int_equal(atomic_write_file(&af, f, "x", 1), NBV_OK);
	/* renaming a file over a non-empty directory fails: error, temporary removed */
	assert_int_equal(atomic_open(&af, p), NBV_OK);
	assert_int_equal(atomic_printf(&af, "data"), NBV_OK);
	assert_true(atomic_commit(&af) < 0);
	assert_int_equal(count_files(), 1);
	unlink(f);
	rmdir(p);
	/* bad paths */
	assert_int_equal(atomic_open(&af, "/nonexistent-dir/x"), NBV_ENOENT);
	assert_int_equal(atomic_open(&af, ""), NBV_EINVAL);
	path_of(p, sizeof p, "");
	assert_int_equal(atomic_open(&af, p), NBV_EINVAL);       /* "dir/" has no name */
	assert_int_equal(atomic_write(&af, "x", 1), NBV_EINVAL); /* sticky */
	assert_int_equal(count_files(), 0);
}

static void test_linelog(void **state)
{
	(void)state;
	char p[128];
	static char buf[300000];
	path_of(p, sizeof p, "run.jsonl");
	assert_int_equal(atomic_write_file(&af, p, "stale\n", 6), NBV_OK);
	struct linelog l;
	assert_int_equal(linelog_create(&l, &af, p), NBV_OK);
	assert_int_equal(slurp(p, buf, sizeof buf), 0); /* replaced by an empty log */
	assert_int_equal(linelog_append(&l, "{\"a\":1}\n", 8), NBV_OK);
	assert_int_equal(linelog_append(&l, "{\"a\":2}\n", 8), NBV_OK);
	assert_int_equal(linelog_append(&l, "no newline", 10), NBV_EINVAL);
	assert_int_equal(linelog_append(&l, "two\nlines\n", 10), NBV_EINVAL);
	assert_int_equal(slurp(p, buf, sizeof buf), 16);
	/* a line cut short by the file size limit is removed again */
	struct rlimit old, lim;
	assert_int_equal(getrlimit(RLIMIT_FSIZE, &old), 0);
	void (*prev)(int) = signal(SIGXFSZ, SIG_IGN);
	lim = old;
	lim.rlim_cur = 100;
	assert_int_equal(setrlimit(RLIMIT_FSIZE, &lim), 0);
	memset(buf, 'y', 199);
	buf[199] = '\n';
	int rc = linelog_append(&l, buf, 200);
	assert_int_equal(setrlimit(RLIMIT_FSIZE, &old), 0);
	signal(SIGXFSZ, prev);
	assert_int_equal(rc, NBV_EFULL);
	size_t n = slurp(p, buf, sizeof buf);
	assert_int_equal(n, 16);
	assert_memory_equal(buf, "{\"a\":1}\n{\"a\":2}\n", 16);
	/* the log keeps working after the failure */
	assert_int_equal(linelog_append(&l, "{\"a\":3}\n", 8), NBV_OK);
	assert_int_equal(l.lines, 3);
	assert_int_equal(linelog_close(&l), NBV_OK);
	assert_int_equal(linelog_close(&l), NBV_OK);
	assert_int_equal(linelog_append(&l, "x\n", 2), NBV_ESTATE);
	assert_int_equal(slurp(p, buf, sizeof buf), 24);
	assert_int_equal(count_files(), 1);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup_teardown(test_write_replace, setup, teardown),
		cmocka_unit_test_setup_teardown(test_large_write, setup, teardown),
		cmocka_unit_test_setup_teardown(test_abort_keeps_old, setup, teardown),
		cmocka_unit_test_setup_teardown(test_failed_write_keeps_old, setup, teardown),
		cmocka_unit_test_setup_teardown(test_rename_failure, setup, teardown),
		cmocka_unit_test_setup_teardown(test_linelog, setup, teardown),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
