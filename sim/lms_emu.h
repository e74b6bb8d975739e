/*
 * SICK LMS 2xx wire-level emulator (SPEC 4): answers the telegram protocol on the
 * master side of a pty, so the real driver runs unchanged against it.
 *
 * It keeps its own line rate. On Linux the two sides of a pty share one termios, so
 * the emulator cannot set a speed of its own on the master (that would reconfigure
 * the host's side); instead it reads the host's configured rate (termios2 on the
 * master) and, while that differs from the device's rate, garbles and drops bytes in
 * both directions, as a UART at the wrong rate would. Output is paced at the device's
 * rate (10 bits per byte), so 9600 Bd really takes ~1 ms per byte, and scans stream
 * at the device's rotation rate (75 Hz at 1 deg, 2 and 4 rotations per scan at 0.5
 * and 0.25 deg), skipping rotations while the line is busy (TL Table 10-17).
 * `speedup` compresses both clocks for tests (documented where used).
 *
 * Scans come from a struct scanner (the in-process simulator, or a synthetic source in
 * a test); they are resampled to the current variant by nearest angle and encoded as
 * LMS values (mm/cm, special codes for invalid beams). Every B0 payload sent is
 * recorded (before fault injection) so a test can check that what the driver
 * delivered is exactly what was sent.
 *
 * Supported requests: 10 reset, 20 00 (password) / 24 / 25 / 40 41 42 48 (baud),
 * 30 01, 31, 32, 3A, 3B, 66, 74, 77. Anything else gets a logical NAK (92h). Not
 * emulated: partial/interlaced, mean-value, sub-range and reflectivity streams.
 */
#ifndef NBV_LMS_EMU_H
#define NBV_LMS_EMU_H

#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>

#include "core/rng.h"
#include "core/scan.h"
#include "drivers/lms_proto.h"
#include "drivers/scanner.h"

/* sent B0s kept for comparison (> scans in flight, lost ones counted) */
#define LMS_EMU_REC   1024u
#define LMS_EMU_TXQ   16384u /* device transmit queue (bytes): > 20 frames */
#define LMS_EMU_ENDS  128u   /* telegram boundaries remembered in the queue */
#define LMS_EMU_BURST 64u    /* longest injected garbage burst */

/* Fault injection; all probabilities in [0, 1], zero = off. */
struct lms_emu_faults {
	double tx_corrupt;     /* per byte sent: one bit flipped */
	double tx_drop;        /* per byte sent: lost */
	double rx_corrupt;     /* per byte received: one bit flipped */
	double garbage;        /* per frame sent: a burst of 1..64 random bytes before it */
	double truncate;       /* per frame sent: cut at a random point */
	double flip;           /* per frame sent: one bit flipped (a checksum-detected error) */
	double ack_drop;       /* per request: no ACK (the reply still follows) */
	uint32_t ack_delay_ms; /* delay before each ACK */
	uint32_t reset_after_scans; /* unsolicited reset after this many B0s (0: never) */
	uint8_t status;             /* status byte of every reply (0: a healthy 10h) */
	uint32_t burst_ms;          /* a USB-serial adapter: bytes held and delivered every burst_ms
				     * (FTDI's latency timer, 16 ms by default), 0: byte by byte */
};

struct lms_emu_params {
	unsigned power_on_baud;      /* rate after power-on / reset (9600) */
	unsigned initial_baud;       /* rate at start: a unit left at another rate (9600) */
	int send_power_on;           /* send the 90h telegram at start (1) */
	uint32_t power_on_delay_ms;  /* from start/reset to 90h (50; a real LMS200 takes <= 60 s) */
	int streaming_at_start;      /* already streaming (a host left it so) (0) */
	char type[LMS_TYPE_MAX + 1]; /* "LMS200;301063;V02.10 " */
	unsigned fov_deg;            /* 180 */
	unsigned res_cdeg;           /* 100 */
	uint8_t config[LMS_CONFIG_LEN]; /* TL 77 example: mode 00, mm */
	double speedup;                 /* 1: real time; > 1 compresses rotation and line clocks */
	uint64_t seed;                  /* fault injection PRNG */
	struct lms_emu_faults faults;
	struct scanner source; /* scan source (ops may be NULL: all beams "not valid") */
};

struct lms_emu_stats {
	uint32_t requests;      /* good frames received */
	uint32_t naks_sent;     /* bad CRC received */
	uint32_t logical_naks;  /* 92h sent */
	uint32_t scans_sent;    /* B0 frames queued */
	uint32_t scans_skipped; /* rotations lost while the line was busy */
	uint32_t config_writes; /* 77 accepted (EPROM writes) */
	uint32_t variant_sets;  /* 3B accepted */
	uint32_t baud_switches;
	uint32_t resets;
	uint64_t garbled_rx; /* bytes received while the host's rate differed */
	uint64_t bytes_tx;
	uint64_t tx_overflow; /* bytes lost because the host's buffer was full */
};

/* A B0 payload as sent (data after the B0 code, before STATUS). */
struct lms_emu_rec {
	uint32_t seq; /* 1, 2, ... per B0 */
	uint16_t len;
	uint8_t meas_mode;
	uint8_t payload[2 + 2 * SCAN_MAX_BEAMS + 2];
};

/* Emulator state: caller-placed (large: ~0.9 MB with the record ring). */
struct lms_emu {
	struct lms_emu_params prm;
	int fd;
	pthread_t thread;
	int running;
	atomic_int stop;
	pthread_mutex_t mu; /* guards rec, stats, faults, inject_reset */

	/* device state (emulator thread only) */
	unsigned baud;
	uint8_t op_mode;
	unsigned fov_deg, res_cdeg;
	uint8_t config[LMS_CONFIG_LEN];
	struct lms_parser rxp;
	struct rng rng;
	uint8_t txq[LMS_EMU_TXQ];
	size_t tx_head, tx_n;
	uint64_t tx_enq, tx_sent; /* byte counters */
	/* Ends of the queued telegrams (tx_enq after each one): the line writes whole
	 * telegrams once their line time has passed, never a part and then a pause. */
	uint64_t tx_ends[LMS_EMU_ENDS];
	unsigned tx_ends_head, tx_ends_n;
	uint64_t switch_at; /* tx_sent value after which to switch baud (0: none) */
	unsigned switch_to;
	uint64_t reset_at;    /* tx_sent value after which to reset (0: none) */
	double tx_credit;     /* bytes the line may send now */
	double last_s;        /* loop clock */
	double hold_until_s;  /* delayed ACK: no output before */
	double power_on_at_s; /* pending 90h (0: none) */
	double next_scan_s;
	uint32_t seq;
	uint8_t scan_index, tel_index;
	int inject_reset;
	struct scan ws; /* source scan workspace */
	uint8_t frame[LMS_FRAME_MAX];
	uint8_t flip_buf[LMS_FRAME_MAX]; /* a frame with its flipped bit (faults.flip) */
	uint8_t lat[LMS_EMU_TXQ];        /* faults.burst_ms: bytes held by the "adapter" */
	size_t lat_n;
	double lat_flush_s; /* when the held bytes go out */

	struct lms_emu_stats stats;
	struct lms_emu_rec rec[LMS_EMU_REC];
};

/* Defaults as noted in struct lms_emu_params. */
void lms_emu_params_default(struct lms_emu_params *p);

/*
 * Start the emulator thread on the pty master fd (non-blocking is set). Returns
 * NBV_OK, NBV_EINVAL (bad parameters) or NBV_EIO (thread).
 */
int lms_emu_start(struct lms_emu *e, int master_fd, const struct lms_emu_params *p);

/* Stop and join the thread (safe to call twice). */
void lms_emu_stop(struct lms_emu *e);

/* Copy of the B0 with sequence number seq. NBV_OK or NBV_ENOENT (not sent or gone). */
int lms_emu_sent(struct lms_emu *e, uint32_t seq, struct lms_emu_rec *out);

/* Counters (a consistent copy). */
void lms_emu_get_stats(struct lms_emu *e, struct lms_emu_stats *out);

/* Change fault injection while running. */
void lms_emu_set_faults(struct lms_emu *e, const struct lms_emu_faults *f);

/* Reset the device now, as a power glitch would (90h follows at the power-on rate). */
void lms_emu_inject_reset(struct lms_emu *e);

/*
 * Encode scan src as the B0 values of a variant (fov, res in 1/100 deg) for measuring
 * mode and unit: nearest source beam per output angle, specials for invalid beams.
 * Returns the value count or NBV_EINVAL / NBV_EUNSUP (mode) / NBV_EFULL (cap).
 */
int lms_emu_encode(const struct scan *src, unsigned fov_deg, unsigned res_cdeg, uint8_t meas_mode,
		   uint8_t unit, uint16_t *words, size_t cap);

#endif
