/*
 * CANopen (CiA 301) master side for a few drives on one CAN transport (reference/can.md
 * section 3): NMT commands, the controller's heartbeat producer and a heartbeat consumer
 * per drive, an SDO expedited client (aborts, short responses, timeouts), PDO
 * configuration by SDO, SYNC, EMCY decoding and a cache of the last TPDOs per node.
 *
 * Time comes from an injected clock (monotonic seconds), so the same code runs on real
 * time and on the virtual time of tests: every wait is "receive with a timeout until the
 * clock passes a deadline", and on the in-process bus the receive's idle hook advances
 * the virtual clock. While waiting, every received frame is processed and the heartbeat
 * is produced on time.
 *
 * Timeouts are judged on arrival times, never on when the master got round to looking: a
 * wait first drains every frame already waiting, then checks done() and the deadline, and
 * the heartbeat consumer judges a node by the arrival of its heartbeats. A frame's arrival
 * is its receive stamp (canlink_frame.t_s: SO_TIMESTAMP, an in-process bus's clock) when
 * rx_stamps says the stamps are on this master's clock, else the time it is read. So a
 * controller that was not scheduled for a while finds the heartbeats that came meanwhile
 * and is not told its drives are lost; a real silence (no heartbeat arrived for the
 * consumer time, seen in the gap between two stamped heartbeats or between the last one
 * and now after the drain) still is.
 *
 * COB-ids (predefined connection set): NMT 0x000, SYNC 0x080, EMCY 0x080+n, TPDOk
 * 0x180+0x100(k-1)+n, RPDOk 0x200+0x100(k-1)+n, SDO 0x600+n (request) / 0x580+n
 * (response), heartbeat 0x700+n.
 *
 * SDO expedited frames: byte 0 command, bytes 1-2 index (LE), 3 subindex, 4-7 data (LE).
 * Download 0x23/0x27/0x2B/0x2F (4/3/2/1 bytes) -> 0x60; upload 0x40 -> 0x43/0x47/0x4B/
 * 0x4F or 0x42 (size not indicated); abort 0x80 with the abort code in bytes 4-7.
 * Responses with DLC < 8 are accepted when they hold the bytes their command announces
 * (e.g. "4F 00 10 00 05", 5 bytes, an UNSIGNED8 without padding); a 0x42 response gives
 * the bytes present. Segmented uploads (0x41) are answered with an abort 0x05040001 and
 * reported as NBV_EUNSUP.
 */
#ifndef NBV_CANOPEN_H
#define NBV_CANOPEN_H

#include <stdbool.h>
#include <stdint.h>

#include "drivers/canlink.h"

#define CANOPEN_MAX_NODES 4u /* two wheel drives, with room for two more */
#define CANOPEN_MAX_PDO   4u /* TPDO1..4 per node */

#define CANOPEN_COB_NMT         0x000u
#define CANOPEN_COB_SYNC        0x080u
#define CANOPEN_COB_EMCY(n)     (0x080u + (n))
#define CANOPEN_COB_TPDO(k, n)  (0x180u + 0x100u * ((k)-1u) + (n))
#define CANOPEN_COB_RPDO(k, n)  (0x200u + 0x100u * ((k)-1u) + (n))
#define CANOPEN_COB_SDO_RESP(n) (0x580u + (n))
#define CANOPEN_COB_SDO_REQ(n)  (0x600u + (n))
#define CANOPEN_COB_HB(n)       (0x700u + (n))
#define CANOPEN_PDO_DISABLED    0x80000000u /* COB-id bit 31 */

enum canopen_nmt_cmd {
	CANOPEN_NMT_START = 0x01,
	CANOPEN_NMT_STOP = 0x02,
	CANOPEN_NMT_PREOP = 0x80,
	CANOPEN_NMT_RESET_NODE = 0x81,
	CANOPEN_NMT_RESET_COMM = 0x82,
};

/* Heartbeat states. */
enum canopen_nmt_state {
	CANOPEN_STATE_BOOTUP = 0x00,
	CANOPEN_STATE_STOPPED = 0x04,
	CANOPEN_STATE_OPERATIONAL = 0x05,
	CANOPEN_STATE_PREOP = 0x7F,
	CANOPEN_STATE_UNKNOWN = 0xFF, /* nothing heard yet */
};

/* SDO abort codes used here (CiA 301). */
#define CANOPEN_ABORT_TIMEOUT        0x05040000u
#define CANOPEN_ABORT_BAD_COMMAND    0x05040001u
#define CANOPEN_ABORT_WRITE_ONLY     0x06010001u
#define CANOPEN_ABORT_READ_ONLY      0x06010002u
#define CANOPEN_ABORT_NO_OBJECT      0x06020000u
#define CANOPEN_ABORT_NOT_MAPPABLE   0x06040041u
#define CANOPEN_ABORT_PARAM_INCOMPAT 0x06040043u
#define CANOPEN_ABORT_TYPE_LEN       0x06070010u
#define CANOPEN_ABORT_NO_SUBINDEX    0x06090011u
#define CANOPEN_ABORT_RANGE          0x06090030u
#define CANOPEN_ABORT_GENERAL        0x08000000u
#define CANOPEN_ABORT_STATE          0x08000022u /* not in the present device state */

/* A decoded emergency message. */
struct canopen_emcy {
	uint16_t code;   /* error code, 0x0000 = error reset / no error */
	uint8_t reg;     /* error register (copy of 0x1001) */
	uint8_t msef[5]; /* manufacturer-specific bytes 3-7 */
};

/* What the master knows about one node. */
struct canopen_node {
	uint8_t id;
	uint8_t nmt_state;        /* enum canopen_nmt_state from the last heartbeat */
	bool hb_seen;             /* at least one heartbeat since monitoring started */
	bool hb_lost;             /* consumer timeout expired (latched until re-armed) */
	uint32_t hb_timeout_ms;   /* consumer time, 0 = not monitored */
	double hb_t_s;            /* arrival of the last heartbeat (or time of arming) */
	bool bootup_seen;         /* a boot-up message (state 0) arrived */
	struct canopen_emcy emcy; /* last EMCY */
	uint32_t emcy_count;      /* EMCYs received */
	bool emcy_active;         /* last EMCY had a non-zero code */
	struct {
		uint8_t data[8];
		uint8_t dlc;
		uint32_t seq; /* incremented on every reception */
		double t_s;   /* arrival (receive stamp, or the clock when read) */
	} tpdo[CANOPEN_MAX_PDO];
};

struct canopen_master {
	struct canlink link;
	double (*clock)(void *user); /* monotonic seconds */
	void *clock_user;
	bool listen_only;      /* never transmit (replay of a recording) */
	bool rx_stamps;        /* frames' t_s are on this clock (set by init for the monotonic
				* clock; a test on virtual time sets it with a stamping bus) */
	uint8_t own_id;        /* controller node id (heartbeat 0x700 + own_id) */
	uint32_t hb_period_ms; /* controller heartbeat period, 0 = none */
	double next_hb_s;
	struct canopen_node nodes[CANOPEN_MAX_NODES];
	unsigned n_nodes;
	uint32_t sync_count; /* SYNCs sent */
	uint32_t sync_seen;  /* SYNCs received (another producer, or a recording) */
	double sync_seen_t_s;
	/* SDO client: one request outstanding at a time. */
	bool sdo_pending;
	uint8_t sdo_node;
	bool sdo_have_resp;
	struct canlink_frame sdo_resp;
	uint32_t last_abort; /* abort code of the last failed SDO, 0 if none */
	/* Sends of an expedited SDO transfer that times out (0 or 1: once): the request is
	 * aborted (0x05040000) and sent again; a late answer to an earlier send of the same
	 * request answers it (expedited transfers of one object are idempotent). */
	unsigned sdo_tries;
	/* Optional observer of every received frame (after the master processed it). */
	void (*on_frame)(void *user, const struct canlink_frame *f);
	void *on_frame_user;
	uint32_t rx_errors; /* error frames received */
	bool busoff;        /* a bus-off error frame was received (until restarted) */
	int link_err;       /* last hard transport error, 0 if none */
	char err[200];
};

/* Monotonic wall clock (CLOCK_MONOTONIC seconds), the default for real use. */
double canopen_clock_monotonic(void *user);

/*
 * Initialise a master on link (copied). clock NULL = canopen_clock_monotonic. NBV_OK or
 * NBV_EINVAL (own_id outside 1..127).
 */
int canopen_init(struct canopen_master *m, struct canlink link, double (*clock)(void *user),
		 void *clock_user, uint8_t own_id, uint32_t hb_period_ms);
/* Add a node to watch. Index (>= 0), NBV_EFULL, NBV_EINVAL (id outside 1..127, twice). */
int canopen_add_node(struct canopen_master *m, uint8_t id, uint32_t hb_timeout_ms);
/* The node record of id, or NULL. */
struct canopen_node *canopen_node(struct canopen_master *m, uint8_t id);
/* (Re)start consumer monitoring of all nodes now (clears hb_lost). */
void canopen_arm_heartbeat(struct canopen_master *m);
double canopen_now(const struct canopen_master *m);

/* NMT command to node (0 = all). NBV_OK or the transport's error. */
int canopen_nmt(struct canopen_master *m, enum canopen_nmt_cmd cmd, uint8_t node);
/* Send SYNC (DLC 0). NBV_OK or the transport's error. */
int canopen_sync(struct canopen_master *m);
/* Send RPDO k (1..4) to node with len bytes. NBV_OK, NBV_EINVAL, transport error. */
int canopen_send_rpdo(struct canopen_master *m, unsigned k, uint8_t node, const uint8_t *data,
		      uint8_t len);

/* Process one received frame (heartbeat, EMCY, TPDO, SDO response, SYNC, error). */
void canopen_process(struct canopen_master *m, const struct canlink_frame *f);
/*
 * Receive and process frames until done(user) is true or timeout_ms has passed on the
 * clock; produces the heartbeat meanwhile. done may be NULL (wait the whole time).
 * NBV_OK (done), NBV_ETIMEDOUT, NBV_ECLOSED (end of a log), or another transport error.
 */
int canopen_wait(struct canopen_master *m, uint32_t timeout_ms, bool (*done)(void *user),
		 void *user);

/*
 * SDO expedited download of size (1..4) bytes of value to node:index:sub. NBV_OK;
 * NBV_EPROTO with m->last_abort set when the server aborts (or 0 for a malformed reply);
 * NBV_ETIMEDOUT (an abort 0x05040000 is then sent to the server); NBV_EINVAL.
 */
int canopen_sdo_download(struct canopen_master *m, uint8_t node, uint16_t index, uint8_t sub,
			 uint32_t value, unsigned size, uint32_t timeout_ms);
/*
 * SDO expedited upload. *value gets the data (zero-extended), *size (may be NULL) the
 * byte count (1..4). Return values as for the download, plus NBV_EUNSUP (segmented).
 */
int canopen_sdo_upload(struct canopen_master *m, uint8_t node, uint16_t index, uint8_t sub,
		       uint32_t *value, unsigned *size, uint32_t timeout_ms);

/*
 * Configure PDO k (1..4) of node by SDO, in the order CiA 301 requires: disable (COB-id
 * bit 31), clear the mapping count, write the entries (0xIIIISSLL: index, subindex,
 * length in bits), set the count, the transmission type, then enable with cob_id.
 * tpdo true: 0x1800/0x1A00 (drive transmits), false: 0x1400/0x1600. NBV_OK or the
 * first SDO error.
 */
int canopen_config_pdo(struct canopen_master *m, uint8_t node, bool tpdo, unsigned k,
		       uint32_t cob_id, uint8_t trans_type, const uint32_t *map, unsigned n_map,
		       uint32_t timeout_ms);

/* Pure codecs (no state; fuzzed by tests/fuzz/fuzz_canopen.c). */
/* Build an expedited download / upload request. NBV_OK or NBV_EINVAL. */
int canopen_sdo_req_download(uint8_t node, uint16_t index, uint8_t sub, uint32_t value,
			     unsigned size, struct canlink_frame *out);
int canopen_sdo_req_upload(uint8_t node, uint16_t index, uint8_t sub, struct canlink_frame *out);
/*
 * Decode a server response to a request for index:sub. NBV_OK (value and size set for an
 * upload); 1 = a response for another object (ignore it); NBV_EPROTO (abort: *abort_code
 * set; or a malformed/unexpected response: *abort_code 0); NBV_EUNSUP (segmented).
 */
int canopen_sdo_decode(const struct canlink_frame *f, bool upload, uint16_t index, uint8_t sub,
		       uint32_t *value, unsigned *size, uint32_t *abort_code);
/* Decode an EMCY frame (COB 0x081..0x0FF, DLC >= 3; missing bytes read as 0). NBV_OK,
 * NBV_EINVAL (not an EMCY id), NBV_EPROTO (too short). *node gets the sender. */
int canopen_emcy_decode(const struct canlink_frame *f, uint8_t *node, struct canopen_emcy *out);
/* The CiA 301 class of an EMCY error code ("generic", "current", "voltage", ...). */
const char *canopen_emcy_text(uint16_t code);
/* Text of an SDO abort code. */
const char *canopen_abort_text(uint32_t code);

#endif
