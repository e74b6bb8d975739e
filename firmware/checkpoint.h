/*
 * Mission checkpoints (`nbvmap explore --resume DIR`): after every mission step the
 * controller writes OUT/checkpoint atomically (firmware/atomic.h: temporary, fsync,
 * rename, directory fsync), so a crash, SIGKILL or power loss leaves either the previous
 * checkpoint or the new one, never a torn file. A resumed mission continues from the
 * step after the checkpoint.
 *
 * What a checkpoint holds (everything the next step depends on):
 *   - the effective configuration as text in file syntax (every table row, as
 *     --print-config writes it): resume REUSES it (only out and quiet come from the
 *     command line), so a resumed mission cannot run with different parameters;
 *   - mission bookkeeping: steps done, odometry distance / rotation, base clock of the
 *     first and last sample, the true pose at the last scan (simulated runs), the
 *     odometry pose when the checkpoint was taken, the size and line count of run.jsonl
 *     at that moment, and whether (and how) the mission had already ended;
 *   - the mapper's state: global map points (x y sigma hits, in index order), the
 *     free-space raster (geometry, counts, bounding box, all cells), step counter, pose
 *     estimate, pose of the first scan, odometry pose of the last scan (the odometry ->
 *     world relation), v_theta / v_xy, n_k, a_m and the PRNG state. Workspaces, the
 *     partial map and the last candidates are not needed: every step rebuilds them;
 *   - the estimated and true trajectories and the observation positions (map.svg);
 *   - for simulated runs the simulator's state: base model (true and odometry pose,
 *     speeds and commands, virtual time, odometry noise stream, wheel travel, distance,
 *     collisions), the scanner's noise stream and scan count, and the coverage raster's
 *     seen cells (coverage is a metric of the run). A resumed SIL mission therefore
 *     continues exactly as the uninterrupted one (up to point-map index order, which is
 *     rebuilt by insertion and may break nearest-neighbour ties differently).
 *
 * File format (all integers little-endian, doubles as IEEE 754 binary64 bit patterns
 * in little-endian order, so the file does not depend on the host's layout):
 *
 *     offset 0   8 bytes  magic "NBVCKPT\n"
 *            8   u32      format version (CKPT_VERSION)
 *            12  u32      0 (reserved)
 *            16  u64      payload length L
 *            24  L bytes  payload: the sections below, in this order
 *         24+L   u32      CRC-32 (IEEE 802.3, as zlib's crc32) of bytes [0, 24+L)
 *
 *     config   u32 n, n bytes of text (n <= CKPT_CONFIG_MAX - 1)
 *     mission  u32 steps, f64 distance_m turned_rad t_first_s t_last_s, u8 have_t,
 *              u8 have_truth, pose truth_at_scan, pose odom_now, u64 log_size log_lines,
 *              u32 blocked_run blocked_moves,
 *              u8 ended, i32 status exit_code, str end (< 32), str message (< 256)
 *     mapper   u32 step, pose obs_pose pose odom_last, f64 v_theta_rad v_xy_m,
 *              9 x f64 cov (the pose's covariance, row-major), u32 n_k, f64 a_m,
 *              rng (u64 s[4], f64 spare, u8 has_spare)
 *     pmap     f64 cell_m, u32 n, n x (f64 x y sigma, u32 hits)
 *     raster   f64 cell_m origin_x origin_y, u32 n_free n_occ, i32 bb_x0 bb_y0 bb_x1
 *              bb_y1, RASTER_BYTES bytes of cells
 *     paths    3 x (u32 n, n x (f64 x y)): estimated, true, observation positions
 *     sim      u8 present; if 1: base model (f64 t_s, u64 steps, pose truth odom, f64 v
 *              omega v_cmd omega_cmd odom_v odom_omega wheel_left wheel_right dist turn,
 *              u32 collisions, u8 blocked, rng), scanner rng, u32 scans, u32 n_cells,
 *              ceil(n_cells / 8) bytes of seen bits (bit i % 8 of byte i / 8)
 *     (pose = f64 x y theta; str = u32 n, n bytes; rng = u64 s[4], f64 spare, u8 flag)
 *
 * Loading checks the magic, version, length and CRC first, then every field: counts
 * against capacities, doubles finite, sigma > 0, the raster's counts and bounding box
 * against its cells, the map cell sizes against the configuration's, no bytes left
 * over. A corrupt, truncated or foreign file is rejected with a message saying what
 * is wrong; it never crashes (tests/fuzz/fuzz_checkpoint.c).
 *
 * run.jsonl on resume: the log is truncated back to the size recorded in the
 * checkpoint (a step logged after the last checkpoint is logged again when it is
 * redone), a {"type":"resume"} line is appended, and the mission keeps appending.
 * map.txt, map.svg and summary.json are rewritten atomically as usual.
 *
 * Hardware: the odometry frame of a restarted controller is not the old one, and the
 * robot may have coasted a little after the crash (the drives stop on heartbeat loss).
 * On resume the checkpoint's pose (the estimate at the last scan composed with the
 * odometry travelled since, i.e. where the robot was when the checkpoint was taken) is
 * taken as the odometry guess of the first step; localization against the restored
 * global map corrects the small offset. Technically the saved odom_last is carried into
 * the new odometry frame by the transform that maps the checkpoint's odometry pose onto
 * the current one (identity for a restored simulator).
 *
 * Memory: loading reads the file into a static buffer of CKPT_FILE_MAX bytes (once at
 * start-up); saving streams through the caller's struct atomic_file. No allocation.
 */
#ifndef NBV_CHECKPOINT_H
#define NBV_CHECKPOINT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/mapper.h"
#include "core/rng.h"
#include "firmware/atomic.h"
#include "firmware/config.h"
#include "sim/base_model.h"
#include "sim/sim.h"

#define CKPT_MAGIC      "NBVCKPT\n"
#define CKPT_VERSION    2u           /* 2: the mapper's pose covariance */
#define CKPT_NAME       "checkpoint" /* file name inside the output directory */
#define CKPT_HEADER     24u          /* magic, version, reserved, payload length */
#define CKPT_CONFIG_MAX 32768u       /* config text: ~100 rows of at most ~300 bytes */
/* Coverage cells a checkpoint can carry: 8 Mi cells (a 2900 x 2900 world), 1 MiB of bits. */
#define CKPT_COV_CELLS_MAX (8u * 1024u * 1024u)
#define CKPT_SEEN_BYTES    (CKPT_COV_CELLS_MAX / 8u)
/* Largest file: config 32 KiB + map 65536 x 28 B + raster 1 MiB + 3 paths of 16384 x
 * 16 B + seen 1 MiB + fixed fields, about 4.7 MiB; 8 MiB leaves room. */
#define CKPT_FILE_MAX (8u * 1024u * 1024u)

/*
 * The state a checkpoint saves and restores. Scalars live here; the mapper and the
 * path arrays are the caller's (pointers), so nothing large is copied.
 */
struct ckpt_state {
	char config[CKPT_CONFIG_MAX]; /* effective configuration, file syntax, NUL-terminated */
	uint32_t config_len;
	/* mission bookkeeping */
	uint32_t steps;                /* observation positions merged */
	double distance_m, turned_rad; /* odometry path length and rotation */
	double t_first_s, t_last_s;    /* base clock of the first and last sample */
	bool have_t;                   /* t_first_s is set */
	bool have_truth;               /* truth_at_scan is set (simulated) */
	struct pose2 truth_at_scan;    /* true pose at the last scan */
	struct pose2 odom_now;         /* odometry pose when the checkpoint was taken */
	uint64_t log_size, log_lines;  /* run.jsonl when the checkpoint was taken */
	uint32_t blocked_run;          /* consecutive blocked moves continued after */
	uint32_t blocked_moves;        /* blocked moves continued after, in all */
	bool ended;                    /* the mission had ended (a mission rule) */
	int32_t status, exit_code;     /* its summary status and exit code */
	char end[32], message[256];    /* its end reason and message */
	/* mapper: the caller's, set up by mapper_init() with this configuration */
	struct mapper *mp;
	/* trajectories for map.svg: the caller's arrays, path_cap entries each */
	struct vec2 *est, *tru, *obs;
	uint32_t n_est, n_true, n_obs, path_cap;
	/* simulator (save: read from sim; load: filled here, applied by ckpt_apply_sim) */
	bool sim;
	struct sim_base_model base; /* dynamic fields only; params stay the running sim's */
	struct sim_scan_state scan;
	uint32_t n_cells; /* coverage cells (0: coverage not tracked) */
	uint8_t *seen;    /* load: the caller's buffer of CKPT_SEEN_BYTES, packed bits */
};

/* CRC-32 (IEEE 802.3, zlib's crc32(0, p, n)) of p[0..n): the file's trailer. */
uint32_t ckpt_crc32(const uint8_t *p, size_t n);

/* The configuration as text in file syntax (every row). Returns the length or NBV_EFULL. */
long ckpt_config_text(const struct nbv_config *c, char *out, size_t cap);

/*
 * Write st (and the simulator's state when sim is not NULL) to path atomically through
 * the closed scratch file af. NBV_OK, NBV_EINVAL (counts above capacities), NBV_EFULL
 * (coverage raster too large) or atomic_open / atomic_commit's error (errno in
 * af->sys_errno). *bytes (if not NULL) gets the file size.
 */
int ckpt_save(const char *path, struct atomic_file *af, const struct ckpt_state *st,
	      const struct sim *sim, uint64_t *bytes);

/*
 * Parse a checkpoint image buf[0..len) into st. With st->mp NULL only the header, CRC
 * and configuration section are read (to learn the configuration before the mapper
 * exists); otherwise st->mp (initialised by mapper_init() with the same configuration)
 * gets the mapper state, st->est/tru/obs the paths (at most st->path_cap each) and
 * st->seen (CKPT_SEEN_BYTES, may be NULL: then a simulator section is rejected) the
 * coverage bits. NBV_OK, or NBV_EPARSE with the reason in err. On error st and the
 * mapper hold partial data and must not be used.
 */
int ckpt_parse(const uint8_t *buf, size_t len, struct ckpt_state *st, char *err, size_t err_len);

/*
 * Read the file at path into the module's static buffer and parse it (ckpt_parse).
 * NBV_OK, NBV_ENOENT (no checkpoint), NBV_EIO, NBV_EFULL (larger than CKPT_FILE_MAX) or
 * NBV_EPARSE; err says why.
 */
int ckpt_load(const char *path, struct ckpt_state *st, char *err, size_t err_len);

/*
 * For --resume DIR: load DIR/checkpoint's configuration into *c (defaults, then the
 * saved text), keep quiet as given, set out = DIR and resume = true. NBV_OK or the
 * error of ckpt_load / the configuration parser, with "DIR/checkpoint: reason" in err.
 */
int ckpt_resume_config(const char *dir, struct nbv_config *c, char *err, size_t err_len);

/*
 * Reopen run.jsonl for appending at the checkpoint's size: a longer file is truncated
 * back (the lines after the checkpoint are logged again when their steps are redone).
 * NBV_OK, NBV_EIO (errno in l->sys_errno) or NBV_ESTATE (the file is shorter than the
 * checkpoint says: l->sys_errno 0).
 */
int ckpt_reopen_log(struct linelog *l, const char *path, uint64_t size, uint64_t lines);

/* Apply a loaded simulator state to sim. NBV_OK, or NBV_EINVAL (coverage size differs:
 * not the same world, or no simulator state saved). */
int ckpt_apply_sim(const struct ckpt_state *st, struct sim *sim);

/*
 * Carry the mapper's odometry relation into the current odometry frame: odom_now is
 * the odometry pose now, st->odom_now the one when the checkpoint was taken.
 */
void ckpt_rebase_odom(const struct ckpt_state *st, struct pose2 odom_now);

#endif
