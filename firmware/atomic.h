/*
 * Crash-safe output files. An interrupted run (crash, SIGKILL, power loss after the
 * last fsync) never leaves a torn file behind:
 *
 * - Whole files (map.txt, map.svg, summary.json) are written to a temporary file in the
 *   same directory (".NAME.tmp.XXXXXX"), fsync'ed, renamed over NAME (atomic on POSIX
 *   file systems) and the directory is fsync'ed. A reader sees the old file or the new
 *   one, never a mix; on any error the temporary is removed and the old file stays.
 * - The step log (run.jsonl) is append-only: each record is one whole line written by a
 *   single write() and followed by fsync(). If a write() is short (disk full, file size
 *   limit), the file is truncated back to its previous length, so it always ends with a
 *   complete line.
 *
 * Memory: struct atomic_file carries its write buffer (ATOMIC_BUF_BYTES) so nothing is
 * allocated; place it statically or in caller-owned storage. Not thread-safe.
 */
#ifndef NBV_ATOMIC_H
#define NBV_ATOMIC_H

#include <stddef.h>
#include <stdint.h>

#define ATOMIC_PATH_MAX  4096u  /* longest path (Linux PATH_MAX) */
#define ATOMIC_BUF_BYTES 65536u /* write buffer: one write() per 64 KiB of output */

struct atomic_file {
	int fd;                     /* temporary file, -1 when closed */
	int err;                    /* first error (negative enum nbv_err), sticky */
	int sys_errno;              /* errno of that error, 0 if none */
	size_t used;                /* bytes in buf */
	uint64_t written;           /* bytes handed to write() so far */
	char path[ATOMIC_PATH_MAX]; /* final name */
	char tmp[ATOMIC_PATH_MAX];  /* temporary name */
	char buf[ATOMIC_BUF_BYTES];
};

/*
 * Start replacing the file at path: creates the temporary (mode 0644) next to it.
 * Returns NBV_OK, NBV_EINVAL (path too long / NULL), NBV_ENOENT (no such directory) or
 * NBV_EIO (errno in f->sys_errno).
 */
int atomic_open(struct atomic_file *f, const char *path);

/* Append len bytes. NBV_OK or the sticky error (later calls keep failing). */
int atomic_write(struct atomic_file *f, const void *data, size_t len);

/* Append formatted text (longer than ATOMIC_BUF_BYTES per call is NBV_EFULL). */
int atomic_printf(struct atomic_file *f, const char *fmt, ...)
	__attribute__((format(printf, 2, 3)));

/*
 * Flush, fsync, rename the temporary over the final name and fsync the directory.
 * Returns NBV_OK, or the first error of the whole write (then the temporary is removed
 * and the old file, if any, is untouched). The struct is closed either way.
 */
int atomic_commit(struct atomic_file *f);

/* Give up: close and remove the temporary; the old file stays. Safe on a closed file. */
void atomic_abort(struct atomic_file *f);

/* Whole-file convenience: atomic_open + atomic_write + atomic_commit. */
int atomic_write_file(struct atomic_file *scratch, const char *path, const void *data, size_t len);

/* An append-only log of whole lines (run.jsonl). */
struct linelog {
	int fd;        /* -1 when closed */
	int sys_errno; /* errno of the last error */
	uint64_t size; /* bytes of complete lines in the file */
	uint64_t lines;
};

/*
 * Create (or atomically replace by an empty file) the log at path and open it for
 * appending. scratch is any closed struct atomic_file used for the replacement.
 * Returns NBV_OK or an error as atomic_open / atomic_commit.
 */
int linelog_create(struct linelog *l, struct atomic_file *scratch, const char *path);

/*
 * Append one record: line[0..len) must end with '\n' and contain no other newline
 * (NBV_EINVAL otherwise). One write() + fsync(). On a short or failed write the file is
 * truncated back to its previous size and NBV_EIO (or NBV_EFULL for ENOSPC / EFBIG) is
 * returned.
 */
int linelog_append(struct linelog *l, const char *line, size_t len);

/* Close the log. NBV_OK or NBV_EIO. Safe on a closed log. */
int linelog_close(struct linelog *l);

#endif
