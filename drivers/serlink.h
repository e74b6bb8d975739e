/*
 * The byte link (SPEC 3): a serial line seen as a stream of bytes with timeouts, in
 * the STYLE.md pattern of an operation table plus a context. The LMS 2xx driver and
 * the slcan CAN transport talk only to this, so they run unchanged over a real port
 * (libserialport backend) or a pseudo-terminal (termios backend), which libserialport
 * 0.1.1 cannot open: ptys have no /sys/class/tty entry and no TIOCMGET
 * (reference/lms2xx.md 6.2).
 *
 * Line format is fixed 8N1, raw, no flow control (what the LMS and slcan adapters use).
 * Backends:
 *   serlink_termios  POSIX termios on a file descriptor (any tty, pty slaves); standard
 *                    rates with cfsetspeed, others (500000) with Linux termios2/BOTHER.
 *   serlink_sp       libserialport (real ports, USB adapters).
 * serlink_open() tries libserialport first and falls back to termios when it rejects
 * the path, recording why in a note (drivers never print).
 *
 * State structs are public and fixed-size so callers can place them statically; no
 * memory is allocated except what libserialport allocates inside serlink_sp_open().
 */
#ifndef NBV_SERLINK_H
#define NBV_SERLINK_H

#include <stddef.h>
#include <stdint.h>

#define SERLINK_PATH_LEN 96u  /* device path kept for messages (longer ones are cut) */
#define SERLINK_ERR_LEN  256u /* one error line: path, operation, errno text */
#define SERLINK_NOTE_LEN 600u /* two error lines (2 x SERLINK_ERR_LEN) and the words around */

/* Which buffers serlink_flush() discards. */
enum serlink_buf {
	SERLINK_BUF_INPUT = 1,  /* received, not yet read */
	SERLINK_BUF_OUTPUT = 2, /* written, not yet sent */
	SERLINK_BUF_BOTH = 3,
};

struct serlink_ops {
	/*
	 * Wait up to timeout_ms for at least one byte, then return what is available,
	 * at most cap bytes (timeout_ms 0: do not wait). Returns the count (> 0),
	 * NBV_ETIMEDOUT, NBV_ECLOSED (hang-up, EOF) or NBV_EIO.
	 */
	int (*read)(void *ctx, uint8_t *buf, size_t cap, uint32_t timeout_ms);
	/*
	 * Hand n bytes to the OS, waiting up to timeout_ms for room. Returns n,
	 * NBV_ETIMEDOUT (some bytes may have been written), NBV_ECLOSED or NBV_EIO.
	 */
	int (*write)(void *ctx, const uint8_t *buf, size_t n, uint32_t timeout_ms);
	/* Wait until written bytes have left the port. NBV_OK or NBV_EIO. */
	int (*drain)(void *ctx);
	/* Discard buffered bytes (enum serlink_buf). NBV_OK, NBV_EINVAL or NBV_EIO. */
	int (*flush)(void *ctx, unsigned which);
	/* Set the line rate (both directions). NBV_OK, NBV_EUNSUP (rate refused), NBV_EIO. */
	int (*set_baud)(void *ctx, unsigned baud);
	/* Close the port; the link is unusable afterwards. Safe to call twice. */
	void (*close)(void *ctx);
	/* Text of the last error with its detail ("" if none). Never NULL. */
	const char *(*last_error)(void *ctx);
};

struct serlink {
	const struct serlink_ops *ops;
	void *ctx;
};

/* Wrappers; they return NBV_EINVAL for a link without operations. */
int serlink_read(const struct serlink *l, uint8_t *buf, size_t cap, uint32_t timeout_ms);
int serlink_write(const struct serlink *l, const uint8_t *buf, size_t n, uint32_t timeout_ms);
int serlink_drain(const struct serlink *l);
int serlink_flush(const struct serlink *l, unsigned which);
int serlink_set_baud(const struct serlink *l, unsigned baud);
void serlink_close(const struct serlink *l);
const char *serlink_last_error(const struct serlink *l);

/*
 * Read exactly n bytes within timeout_ms in total. Returns n, or NBV_ETIMEDOUT with
 * *got (if not NULL) set to the bytes read so far, or another read error.
 */
int serlink_read_exact(const struct serlink *l, uint8_t *buf, size_t n, uint32_t timeout_ms,
		       size_t *got);

/* ---- termios backend (drivers/serlink_termios.c) ---------------------------------- */

struct serlink_termios {
	int fd;                      /* -1 when closed */
	int owns_fd;                 /* close() closes fd (opened by path) */
	unsigned baud;               /* last rate set */
	int sys_errno;               /* errno of the last failure */
	char err[SERLINK_ERR_LEN];   /* last error text */
	char path[SERLINK_PATH_LEN]; /* for messages */
};

/*
 * Open path (O_RDWR | O_NOCTTY | O_NONBLOCK), set raw 8N1, no flow control, at baud.
 * Returns NBV_OK, NBV_ENOENT (no such device), NBV_EUNSUP (not a tty or rate refused),
 * NBV_EIO; the reason is in t->err.
 */
int serlink_termios_open(struct serlink_termios *t, const char *path, unsigned baud);

/*
 * Use an already open tty descriptor (e.g. a pty slave from serlink_pty_open()); it is
 * made non-blocking, raw 8N1 at baud. close() does not close it. Returns as above.
 */
int serlink_termios_attach(struct serlink_termios *t, int fd, unsigned baud);

/* The link operating on t (valid while t lives). */
struct serlink serlink_termios_link(struct serlink_termios *t);

/*
 * The rate currently configured on any tty descriptor (termios2 c_ospeed, so 500000
 * reads back exactly). On a Linux pty master this is the rate the slave side set, which
 * the LMS emulator compares with its own. Returns the rate (> 0) or NBV_EIO.
 */
long serlink_fd_get_baud(int fd);

/* ---- libserialport backend (drivers/serlink_sp.c) --------------------------------- */

struct sp_port; /* libserialport's opaque port; only serlink_sp.c sees its definition */

struct serlink_sp {
	struct sp_port *port;      /* NULL when closed */
	unsigned baud;             /* last rate set */
	int sp_code;               /* last enum sp_return (< 0) */
	int sys_errno;             /* libserialport's OS error code */
	char err[SERLINK_ERR_LEN]; /* last error text */
};

/*
 * Open a real serial port by name with libserialport, raw 8N1, no flow control, at
 * baud. Returns NBV_OK, NBV_ENOENT (libserialport does not know the port), NBV_EUNSUP
 * (it cannot configure it: e.g. no TIOCMGET), NBV_EIO; the reason is in s->err.
 */
int serlink_sp_open(struct serlink_sp *s, const char *path, unsigned baud);

/* The link operating on s (valid while s lives). */
struct serlink serlink_sp_link(struct serlink_sp *s);

/* ---- open by path ------------------------------------------------------------------ */

enum serlink_backend {
	SERLINK_NONE = 0,
	SERLINK_SP = 1,      /* libserialport */
	SERLINK_TERMIOS = 2, /* POSIX termios */
};

/* Called with each note line serlink_open() records (optional). */
typedef void (*serlink_log_fn)(void *log_ctx, const char *line);

/* A port opened by path with whichever backend accepted it. */
struct serlink_port {
	struct serlink link;          /* use this */
	enum serlink_backend backend; /* which one accepted the path */
	struct serlink_sp sp;         /* state of the libserialport backend */
	struct serlink_termios tio;   /* state of the termios backend */
	char note[SERLINK_NOTE_LEN];  /* why this backend ("" if libserialport took it) */
	char err[SERLINK_NOTE_LEN];   /* both backends' reasons when the open failed */
};

/*
 * Open path at baud: libserialport first; if it rejects the path (as 0.1.1 does for
 * ptys), POSIX termios, recording the fallback and libserialport's reason in p->note
 * and passing it to log (if not NULL). Returns NBV_OK, or the termios backend's error
 * with both reasons in p->err.
 */
int serlink_open(struct serlink_port *p, const char *path, unsigned baud, serlink_log_fn log,
		 void *log_ctx);

/* ---- pseudo-terminal pair for tests and the emulator ------------------------------ */

struct serlink_pty {
	int master_fd;  /* the emulator's side (device) */
	int slave_fd;   /* kept open so the pair survives the host closing its side */
	char path[128]; /* the slave's name, for serlink_open() / --dev */
};

/*
 * Create a pty pair (openpty) with the slave in raw 8N1 mode at 9600, so no echo or
 * line editing touches the bytes before the host configures it. Both descriptors are
 * close-on-exec. Returns NBV_OK or NBV_EIO.
 */
int serlink_pty_open(struct serlink_pty *p);

/* Close both sides (safe on a closed pair). */
void serlink_pty_close(struct serlink_pty *p);

/* True when baud is one termios can set with cfsetspeed (no BOTHER needed). */
int serlink_baud_is_standard(unsigned baud);

#endif
