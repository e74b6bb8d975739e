/* Crash-safe output files (see atomic.h for the guarantees). */
#include "firmware/atomic.h"

#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/nbv_err.h"

static int fail(struct atomic_file *f, int code, int sys_errno)
{
	if (f->err == NBV_OK) {
		f->err = code;
		f->sys_errno = sys_errno;
	}
	return f->err;
}

static int errno_code(int e)
{
	if (e == ENOENT || e == ENOTDIR)
		return NBV_ENOENT;
	if (e == ENOSPC || e == EFBIG || e == EDQUOT)
		return NBV_EFULL;
	return NBV_EIO;
}

/* Split path into its directory (for mkstemp and the directory fsync) and base name. */
static int split_path(const char *path, char *dir, size_t dir_len, const char **base)
{
	const char *slash = strrchr(path, '/');
	if (!slash) {
		if (dir_len < 2)
			return NBV_EINVAL;
		memcpy(dir, ".", 2);
		*base = path;
		return NBV_OK;
	}
	size_t n = (size_t)(slash - path);
	if (n == 0)
		n = 1; /* "/name": the directory is "/" */
	if (n >= dir_len)
		return NBV_EINVAL;
	memcpy(dir, path, n);
	dir[n] = '\0';
	*base = slash + 1;
	return NBV_OK;
}

int atomic_open(struct atomic_file *f, const char *path)
{
	if (!f)
		return NBV_EINVAL;
	f->fd = -1;
	f->err = NBV_OK;
	f->sys_errno = 0;
	f->used = 0;
	f->written = 0;
	f->tmp[0] = '\0';
	if (!path || !path[0] || strlen(path) >= sizeof f->path)
		return fail(f, NBV_EINVAL, 0);
	char dir[ATOMIC_PATH_MAX];
	const char *base;
	if (split_path(path, dir, sizeof dir, &base) != NBV_OK || !base[0])
		return fail(f, NBV_EINVAL, 0);
	int n = snprintf(f->tmp, sizeof f->tmp, "%s/.%s.tmp.XXXXXX", dir, base);
	if (n < 0 || (size_t)n >= sizeof f->tmp) {
		f->tmp[0] = '\0';
		return fail(f, NBV_EINVAL, 0);
	}
	memcpy(f->path, path, strlen(path) + 1);
	int fd = mkstemp(f->tmp);
	if (fd < 0) {
		int e = errno;
		f->tmp[0] = '\0';
		return fail(f, errno_code(e), e);
	}
	/* mkstemp creates 0600; outputs are meant to be read by others. */
	if (fchmod(fd, 0644) != 0) {
		int e = errno;
		close(fd);
		unlink(f->tmp);
		f->tmp[0] = '\0';
		return fail(f, NBV_EIO, e);
	}
	f->fd = fd;
	return NBV_OK;
}

/* write() everything, retrying on EINTR and short writes (bounded by len). */
static int write_all(int fd, const char *p, size_t len, int *sys_errno)
{
	while (len > 0) {
		ssize_t w = write(fd, p, len);
		if (w < 0 && errno == EINTR)
			continue;
		if (w <= 0) {
			*sys_errno = w < 0 ? errno : ENOSPC;
			return errno_code(*sys_errno);
		}
		p += w;
		len -= (size_t)w;
	}
	return NBV_OK;
}

static int flush(struct atomic_file *f)
{
	if (f->err != NBV_OK)
		return f->err;
	if (f->used == 0)
		return NBV_OK;
	int e = 0;
	int rc = write_all(f->fd, f->buf, f->used, &e);
	if (rc != NBV_OK)
		return fail(f, rc, e);
	f->written += f->used;
	f->used = 0;
	return NBV_OK;
}

int atomic_write(struct atomic_file *f, const void *data, size_t len)
{
	if (!f || (!data && len))
		return NBV_EINVAL;
	if (f->fd < 0)
		return fail(f, NBV_ESTATE, 0);
	if (f->err != NBV_OK)
		return f->err;
	const char *p = data;
	/* Bounded: each pass moves min(len, free space) bytes or flushes a full buffer. */
	while (len > 0) {
		size_t room = sizeof f->buf - f->used;
		if (room == 0) {
			if (flush(f) != NBV_OK)
				return f->err;
			continue;
		}
		size_t n = len < room ? len : room;
		memcpy(f->buf + f->used, p, n);
		f->used += n;
		p += n;
		len -= n;
	}
	return NBV_OK;
}

int atomic_printf(struct atomic_file *f, const char *fmt, ...)
{
	if (!f || !fmt)
		return NBV_EINVAL;
	if (f->fd < 0)
		return fail(f, NBV_ESTATE, 0);
	if (f->err != NBV_OK)
		return f->err;
	for (int pass = 0; pass < 2; pass++) {
		size_t room = sizeof f->buf - f->used;
		va_list ap;
		va_start(ap, fmt);
		int n = vsnprintf(f->buf + f->used, room, fmt, ap);
		va_end(ap);
		if (n < 0)
			return fail(f, NBV_EINVAL, 0);
		if ((size_t)n < room) {
			f->used += (size_t)n;
			return NBV_OK;
		}
		/* Did not fit: flush and try once more into the empty buffer. */
		if (pass == 0 && flush(f) != NBV_OK)
			return f->err;
	}
	return fail(f, NBV_EFULL, 0);
}

static void fsync_dir(const char *path)
{
	char dir[ATOMIC_PATH_MAX];
	const char *base;
	if (split_path(path, dir, sizeof dir, &base) != NBV_OK)
		return;
	int dfd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
	if (dfd < 0)
		return;
	/* Best effort: some file systems refuse fsync on directories (EINVAL). */
	(void)fsync(dfd);
	close(dfd);
}

void atomic_abort(struct atomic_file *f)
{
	if (!f)
		return;
	if (f->fd >= 0) {
		close(f->fd);
		f->fd = -1;
	}
	if (f->tmp[0]) {
		unlink(f->tmp);
		f->tmp[0] = '\0';
	}
	f->used = 0;
}

int atomic_commit(struct atomic_file *f)
{
	if (!f)
		return NBV_EINVAL;
	if (f->fd < 0) {
		atomic_abort(f);
		return f->err != NBV_OK ? f->err : NBV_ESTATE;
	}
	flush(f);
	if (f->err == NBV_OK && fsync(f->fd) != 0)
		fail(f, NBV_EIO, errno);
	if (close(f->fd) != 0)
		fail(f, NBV_EIO, errno);
	f->fd = -1;
	if (f->err == NBV_OK && rename(f->tmp, f->path) != 0)
		fail(f, errno_code(errno), errno);
	if (f->err != NBV_OK) {
		atomic_abort(f);
		return f->err;
	}
	f->tmp[0] = '\0';
	fsync_dir(f->path);
	return NBV_OK;
}

int atomic_write_file(struct atomic_file *scratch, const char *path, const void *data, size_t len)
{
	int rc = atomic_open(scratch, path);
	if (rc != NBV_OK)
		return rc;
	rc = atomic_write(scratch, data, len);
	if (rc != NBV_OK) {
		atomic_abort(scratch);
		return rc;
	}
	return atomic_commit(scratch);
}

int linelog_create(struct linelog *l, struct atomic_file *scratch, const char *path)
{
	if (!l || !scratch || !path)
		return NBV_EINVAL;
	l->fd = -1;
	l->sys_errno = 0;
	l->size = 0;
	l->lines = 0;
	int rc = atomic_write_file(scratch, path, "", 0);
	if (rc != NBV_OK) {
		l->sys_errno = scratch->sys_errno;
		return rc;
	}
	l->fd = open(path, O_WRONLY | O_APPEND | O_CLOEXEC);
	if (l->fd < 0) {
		l->sys_errno = errno;
		return errno_code(errno);
	}
	return NBV_OK;
}

int linelog_append(struct linelog *l, const char *line, size_t len)
{
	if (!l || !line || len == 0 || line[len - 1] != '\n' || memchr(line, '\n', len - 1))
		return NBV_EINVAL;
	if (l->fd < 0)
		return NBV_ESTATE;
	ssize_t w;
	do
		w = write(l->fd, line, len);
	while (w < 0 && errno == EINTR);
	if (w < 0 || (size_t)w != len) {
		/* A torn line is worse than a missing one: cut the file back. */
		int e = w < 0 ? errno : ENOSPC;
		if (ftruncate(l->fd, (off_t)l->size) != 0) {
			/* nothing better to do: the error below is reported anyway */
		}
		l->sys_errno = e;
		return errno_code(e);
	}
	if (fsync(l->fd) != 0) {
		l->sys_errno = errno;
		return NBV_EIO;
	}
	l->size += len;
	l->lines++;
	return NBV_OK;
}

int linelog_close(struct linelog *l)
{
	if (!l || l->fd < 0)
		return NBV_OK;
	int rc = close(l->fd) == 0 ? NBV_OK : NBV_EIO;
	if (rc != NBV_OK)
		l->sys_errno = errno;
	l->fd = -1;
	return rc;
}
