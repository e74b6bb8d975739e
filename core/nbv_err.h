/*
 * The project's one error enum (modelled on libserialport's enum sp_return):
 * 0 is success, negative values are errors, positive values are counts where a
 * function documents them. Drivers translate errno / sp_return at their boundary
 * and keep the detail (errno, message) in their own state for the caller to print.
 */
#ifndef NBV_ERR_H
#define NBV_ERR_H

enum nbv_err {
	NBV_OK = 0,
	NBV_EINVAL = -1,    /* bad argument: a caller bug */
	NBV_EIO = -2,       /* operating-system I/O error (errno kept by the driver) */
	NBV_ETIMEDOUT = -3, /* no answer within the timeout */
	NBV_EPROTO = -4,    /* the peer broke the protocol (bad CRC, NAK, bad reply) */
	NBV_EFULL = -5,     /* a fixed capacity is exhausted; nothing was written past it */
	NBV_EUNSUP = -6,    /* not supported by this device, kernel or build */
	NBV_ESTATE = -7,    /* not allowed in the current state (not started, faulted) */
	NBV_EDEGEN = -8,    /* degenerate input: too few points, no constraint */
	NBV_EPARSE = -9,    /* malformed input text or data */
	NBV_ENOENT = -10,   /* no such file, device, key or item */
	NBV_EFAULT = -11,   /* the device reports a fault */
	NBV_ESAFETY = -12,  /* refused or aborted to keep the robot safe */
	NBV_ECLOSED = -13,  /* the peer closed the link (EOF, hang-up, unplugged) */
};

/* A static English description of code (never NULL; "unknown error" if unknown). */
const char *nbv_strerror(int code);

#endif
