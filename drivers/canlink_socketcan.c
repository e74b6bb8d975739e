/* SocketCAN raw backend (see drivers/canlink_socketcan.h). */
#include "drivers/canlink_socketcan.h"

#include <errno.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <unistd.h>

#include "core/nbv_err.h"

#ifndef SO_RXQ_OVFL
#define SO_RXQ_OVFL 40
#endif

_Static_assert(sizeof(struct can_frame) == 16, "CAN_MTU is 16 bytes");
_Static_assert(CAN_ERR_BUSOFF == CANLINK_ERR_BUSOFF, "error classes mirror linux/can/error.h");
_Static_assert(CAN_ERR_CRTL == CANLINK_ERR_CRTL, "error classes mirror linux/can/error.h");
_Static_assert(CAN_ERR_CRTL_RX_PASSIVE == CANLINK_ERR_CRTL_RX_PASSIVE, "crtl bits mirror");

static const char *errno_name(int e)
{
	switch (e) {
	case EAFNOSUPPORT: return "EAFNOSUPPORT";
	case EPROTONOSUPPORT: return "EPROTONOSUPPORT";
	case ENODEV: return "ENODEV";
	case ENETDOWN: return "ENETDOWN";
	case ENOBUFS: return "ENOBUFS";
	case EPERM: return "EPERM";
	case EINVAL: return "EINVAL";
	case ECONNRESET: return "ECONNRESET";
	case EPIPE: return "EPIPE";
	case EAGAIN: return "EAGAIN";
	default: return "errno";
	}
}

/* Translate errno at the boundary; the detail goes into the message. */
static int fail(struct canlink_socketcan *s, int e, const char *what)
{
	s->st.last_errno = e;
	const char *hint = "";
	if (e == EAFNOSUPPORT)
		hint = ": this kernel has no CAN support; use slcan or candump";
	else if (e == EPROTONOSUPPORT)
		hint = ": CAN core present but CAN_RAW missing (modprobe can-raw)";
	else if (e == ENODEV)
		hint = ": no such CAN interface (ip link add dev vcan0 type vcan)";
	else if (e == ENETDOWN)
		hint = ": interface is down (ip link set can0 up type can bitrate 500000)";
	snprintf(s->err, sizeof s->err, "socketcan: %s%s%s: %s (%s%s)", what,
		 s->ifname[0] ? " " : "", s->ifname, strerror(e), errno_name(e), hint);
	switch (e) {
	case EAFNOSUPPORT:
	case EPROTONOSUPPORT: return NBV_EUNSUP;
	case ENODEV: return NBV_ENOENT;
	case ENETDOWN:
	case ECONNRESET:
	case EPIPE: return NBV_ECLOSED;
	case EAGAIN: return NBV_ETIMEDOUT;
	default: return NBV_EIO;
	}
}

void canlink_socketcan_init(struct canlink_socketcan *s)
{
	memset(s, 0, sizeof *s);
	s->fd = -1;
}

struct canlink canlink_socketcan_link(struct canlink_socketcan *s)
{
	return (struct canlink){.ops = &canlink_socketcan_ops, .ctx = s, .owned = false};
}

static int sc_open(void *ctx, const char *arg)
{
	struct canlink_socketcan *s = ctx;
	if (!arg || !arg[0] || strlen(arg) >= sizeof s->ifname) {
		snprintf(s->err, sizeof s->err, "socketcan: bad interface name");
		return NBV_EINVAL;
	}
	if (s->fd >= 0)
		close(s->fd);
	canlink_socketcan_init(s);
	memcpy(s->ifname, arg, strlen(arg) + 1);
	int fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
	if (fd < 0)
		return fail(s, errno, "socket(PF_CAN)");
	unsigned idx = if_nametoindex(s->ifname);
	if (idx == 0) {
		int e = errno;
		close(fd);
		return fail(s, e, "if_nametoindex");
	}
	can_err_mask_t em = CAN_ERR_TX_TIMEOUT | CAN_ERR_CRTL | CAN_ERR_ACK | CAN_ERR_BUSOFF |
			    CAN_ERR_BUSERROR | CAN_ERR_RESTARTED;
	if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &em, sizeof em) < 0) {
		int e = errno;
		close(fd);
		return fail(s, e, "setsockopt(CAN_RAW_ERR_FILTER)");
	}
	int one = 1;
	/* Drop counter: optional (old kernels), so a failure is not fatal. */
	(void)setsockopt(fd, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one);
	struct sockaddr_can addr;
	memset(&addr, 0, sizeof addr);
	addr.can_family = AF_CAN;
	addr.can_ifindex = (int)idx;
	if (bind(fd, (struct sockaddr *)&addr, sizeof addr) < 0) {
		int e = errno;
		close(fd);
		return fail(s, e, "bind");
	}
	s->fd = fd;
	s->st.state = CANLINK_STATE_ACTIVE;
	return NBV_OK;
}

int canlink_socketcan_attach_fd(struct canlink_socketcan *s, int fd, const char *ifname)
{
	if (!s || fd < 0 || !ifname || strlen(ifname) >= sizeof s->ifname)
		return NBV_EINVAL;
	canlink_socketcan_init(s);
	memcpy(s->ifname, ifname, strlen(ifname) + 1);
	s->fd = fd;
	s->st.state = CANLINK_STATE_ACTIVE;
	return NBV_OK;
}

int canlink_socketcan_set_filters(struct canlink_socketcan *s,
				  const struct canlink_socketcan_filter *f, unsigned n)
{
	if (!s || n > CANLINK_SOCKETCAN_MAX_FILTERS || (n && !f))
		return NBV_EINVAL;
	if (s->fd < 0)
		return NBV_ESTATE;
	struct can_filter kf[CANLINK_SOCKETCAN_MAX_FILTERS];
	for (unsigned i = 0; i < n; i++) {
		/* Match the frame format too (EFF flag in the mask), and never RTR. */
		if (f[i].ext) {
			kf[i].can_id = (f[i].id & CAN_EFF_MASK) | CAN_EFF_FLAG;
			kf[i].can_mask = (f[i].mask & CAN_EFF_MASK) | CAN_EFF_FLAG | CAN_RTR_FLAG;
		} else {
			kf[i].can_id = f[i].id & CAN_SFF_MASK;
			kf[i].can_mask = (f[i].mask & CAN_SFF_MASK) | CAN_EFF_FLAG | CAN_RTR_FLAG;
		}
	}
	if (setsockopt(s->fd, SOL_CAN_RAW, CAN_RAW_FILTER, n ? kf : NULL,
		       (socklen_t)(n * sizeof kf[0])) < 0)
		return fail(s, errno, "setsockopt(CAN_RAW_FILTER)");
	return NBV_OK;
}

static int sc_send(void *ctx, const struct canlink_frame *f, uint32_t timeout_ms)
{
	struct canlink_socketcan *s = ctx;
	int rc = canlink_frame_check(f);
	if (rc)
		return rc;
	if (s->fd < 0)
		return NBV_ESTATE;
	if (s->st.state == CANLINK_STATE_BUSOFF) {
		s->st.tx_errors++;
		snprintf(s->err, sizeof s->err, "socketcan: %s is bus-off", s->ifname);
		return NBV_ESTATE;
	}
	struct can_frame cf;
	memset(&cf, 0, sizeof cf);
	cf.can_id = f->ext ? (f->id & CAN_EFF_MASK) | CAN_EFF_FLAG : f->id & CAN_SFF_MASK;
	if (f->rtr)
		cf.can_id |= CAN_RTR_FLAG;
	cf.len = f->dlc;
	if (!f->rtr)
		memcpy(cf.data, f->data, f->dlc);
	/*
	 * Never block in the kernel (MSG_DONTWAIT): EAGAIN = the socket's send buffer is full,
	 * POLLOUT says when it has room; ENOBUFS = the interface's TX queue is full, which
	 * POLLOUT does not report (the socket is writable), so retry every millisecond. Both
	 * for at most timeout_ms, then NBV_ETIMEDOUT (verified on a plugged vcan queue).
	 */
	for (uint32_t waited_ms = 0;; waited_ms++) {
		ssize_t k = send(s->fd, &cf, sizeof cf, MSG_DONTWAIT);
		if (k == (ssize_t)sizeof cf) {
			s->st.tx_frames++;
			return NBV_OK;
		}
		int e = k < 0 ? errno : EIO;
		if (e != ENOBUFS && e != EAGAIN) {
			s->st.tx_errors++;
			return fail(s, e, "write");
		}
		if (waited_ms >= timeout_ms) {
			s->st.tx_errors++;
			s->st.last_errno = e;
			snprintf(s->err, sizeof s->err,
				 "socketcan: %s TX queue full (%s) for %u ms", s->ifname,
				 errno_name(e), timeout_ms);
			return NBV_ETIMEDOUT;
		}
		struct pollfd p = {.fd = s->fd, .events = POLLOUT};
		if (e == ENOBUFS)
			(void)poll(NULL, 0, 1);
		else
			(void)poll(&p, 1, 1);
	}
}

static void note_error_frame(struct canlink_socketcan *s, const struct can_frame *cf)
{
	s->st.err_frames++;
	uint32_t cls = cf->can_id & CAN_ERR_MASK;
	if (cls & CAN_ERR_BUSOFF)
		s->st.state = CANLINK_STATE_BUSOFF;
	else if (cls & CAN_ERR_RESTARTED)
		s->st.state = CANLINK_STATE_ACTIVE;
	else if (cls & CAN_ERR_CRTL) {
		uint8_t d = cf->data[1];
		if (d & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE))
			s->st.state = CANLINK_STATE_PASSIVE;
		else if (d & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING))
			s->st.state = CANLINK_STATE_WARNING;
		else if (d & CAN_ERR_CRTL_ACTIVE)
			s->st.state = CANLINK_STATE_ACTIVE;
	}
}

static int sc_recv(void *ctx, struct canlink_frame *f, uint32_t timeout_ms)
{
	struct canlink_socketcan *s = ctx;
	if (s->fd < 0)
		return NBV_ESTATE;
	struct pollfd p = {.fd = s->fd, .events = POLLIN};
	int pr = poll(&p, 1, (int)timeout_ms);
	if (pr == 0)
		return NBV_ETIMEDOUT;
	if (pr < 0)
		return errno == EINTR ? NBV_ETIMEDOUT : fail(s, errno, "poll");
	struct can_frame cf;
	char cbuf[CMSG_SPACE(sizeof(uint32_t))];
	struct iovec iov = {.iov_base = &cf, .iov_len = sizeof cf};
	struct msghdr msg;
	memset(&msg, 0, sizeof msg);
	msg.msg_iov = &iov;
	msg.msg_iovlen = 1;
	msg.msg_control = cbuf;
	msg.msg_controllen = sizeof cbuf;
	ssize_t k = recvmsg(s->fd, &msg, 0);
	if (k < 0)
		return fail(s, errno, "recvmsg");
	if (k == 0) {
		snprintf(s->err, sizeof s->err, "socketcan: %s: end of stream", s->ifname);
		s->st.state = CANLINK_STATE_CLOSED;
		return NBV_ECLOSED;
	}
	if (k != (ssize_t)sizeof cf) {
		snprintf(s->err, sizeof s->err, "socketcan: short frame (%zd bytes, CAN_MTU 16)",
			 k);
		return NBV_EPROTO;
	}
	for (struct cmsghdr *c = CMSG_FIRSTHDR(&msg); c; c = CMSG_NXTHDR(&msg, c)) {
		if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL) {
			uint32_t drops;
			memcpy(&drops, CMSG_DATA(c), sizeof drops);
			if (drops > s->kernel_drops)
				s->st.rx_dropped += drops - s->kernel_drops;
			s->kernel_drops = drops;
		}
	}
	memset(f, 0, sizeof *f);
	f->err = (cf.can_id & CAN_ERR_FLAG) != 0;
	f->ext = !f->err && (cf.can_id & CAN_EFF_FLAG) != 0;
	f->rtr = !f->err && (cf.can_id & CAN_RTR_FLAG) != 0;
	f->id = f->err ? cf.can_id & CAN_ERR_MASK
		       : (f->ext ? cf.can_id & CAN_EFF_MASK : cf.can_id & CAN_SFF_MASK);
	f->dlc = cf.len > 8 ? 8 : cf.len;
	if (!f->rtr)
		memcpy(f->data, cf.data, f->dlc);
	s->st.rx_frames++;
	if (f->err)
		note_error_frame(s, &cf);
	return NBV_OK;
}

static int sc_status(void *ctx, struct canlink_status *out)
{
	struct canlink_socketcan *s = ctx;
	*out = s->st;
	return NBV_OK;
}

static int sc_close(void *ctx)
{
	struct canlink_socketcan *s = ctx;
	int rc = NBV_OK;
	if (s->fd >= 0 && close(s->fd) < 0)
		rc = NBV_EIO;
	s->fd = -1;
	s->st.state = CANLINK_STATE_CLOSED;
	return rc;
}

static const char *sc_last_error(void *ctx)
{
	struct canlink_socketcan *s = ctx;
	return s->err;
}

const struct canlink_ops canlink_socketcan_ops = {
	.name = "socketcan",
	.open = sc_open,
	.send = sc_send,
	.recv = sc_recv,
	.status = sc_status,
	.close = sc_close,
	.last_error = sc_last_error,
};

int canlink_socketcan_probe(const char *ifname, char *why, size_t why_len)
{
	struct canlink_socketcan s;
	canlink_socketcan_init(&s);
	int rc = sc_open(&s, ifname);
	if (why && why_len)
		snprintf(why, why_len, "%s", rc ? s.err : "ok");
	sc_close(&s);
	return rc;
}
