/*
 * Configuration of `nbvmap explore` (SPEC 5): one table of parameters (name, type,
 * default, range, unit, help) drives the INI-style file parser, the command-line flags,
 * --help, --print-config and validation, so the four can never disagree.
 *
 * File grammar (one statement a line; '#' or ';' starts a comment anywhere):
 *
 *     line     := blank | section | pair
 *     section  := '[' name ']'            mission, icp, motion, lms, can, sim (optional)
 *     pair     := name '=' value          the same name as the flag --name
 *
 * Names are the table's (r_max_m, strategy, ...). Values are trimmed; strings keep inner
 * spaces; booleans are true/false/yes/no/on/off/1/0. A section header is optional, but a
 * key under a header must belong to that section. A key may be set once per file.
 * Worked examples (each is a test in tests/unit/test_config.c):
 *
 *     r_max_m = 8.0            ok
 *     [motion]
 *     v_max_mps = 0.3  # slow  ok (inline comment)
 *     r_maxx = 8               "robot.conf:3: unknown key 'r_maxx'"
 *     r_max_m = 8m             "robot.conf:4: bad number '8m' for r_max_m"
 *     r_max_m = 100            "robot.conf:5: r_max_m = 100 out of range [0.5, 81.83] m"
 *     r_max_m =                "robot.conf:6: missing value for r_max_m"
 *
 * Flags: --name VALUE, --name=VALUE, dashes and underscores alike (--r-max-m 8);
 * boolean flags may stand alone (--quiet). Flags override the file whatever their order.
 * Errors read "option --r_max_m: bad number 'x' for r_max_m".
 *
 * Memory: the configuration is one fixed-size struct; the file is read into a fixed
 * buffer (CFG_FILE_MAX). No allocation.
 */
#ifndef NBV_CONFIG_H
#define NBV_CONFIG_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#define CFG_STR_MAX  256u   /* string value incl. NUL: device paths, directories, worlds */
#define CFG_LINE_MAX 1024u  /* longest accepted configuration line */
#define CFG_FILE_MAX 65536u /* largest configuration file: ~40 keys with comments fit 50x */
#define CFG_ERR_MAX  512u   /* error text: file:line plus reason plus a value */
#define CFG_MAX_KEYS 160u   /* capacity of the per-key origin records (> table size) */

enum cfg_type {
	CFG_DOUBLE, /* double, finite, in [min, max] */
	CFG_INT,    /* long, decimal, in [min, max] */
	CFG_U64,    /* uint64_t, decimal (seeds) */
	CFG_BOOL,   /* bool */
	CFG_STRING, /* char[CFG_STR_MAX] */
	CFG_ENUM,   /* int index into choices[] */
};

/* Enumerations use the core's values (core/explore.h, core/mapper.h) and names. */
enum nbv_range_unit { NBV_UNIT_MM, NBV_UNIT_CM };
/* What a move blocked at an obstacle (stall or move timeout) does to the mission. */
enum nbv_on_blocked { NBV_BLOCKED_CONTINUE, NBV_BLOCKED_ABORT };

/* Where a value came from, for error messages of the cross-field checks. */
enum cfg_origin { CFG_FROM_DEFAULT, CFG_FROM_FILE, CFG_FROM_FLAG };

/*
 * The effective configuration of a run. Every field is a table entry (config.c), so
 * adding a parameter is one field here and one row there.
 */
struct nbv_config {
	/* [mission] */
	char world[CFG_STR_MAX]; /* simulated world: NAME or FILE */
	char start[CFG_STR_MAX]; /* "x_m y_m heading_deg" or "" for the world's start */
	char out[CFG_STR_MAX];   /* output directory */
	char bag[CFG_STR_MAX];   /* ROS bag of the mission, empty: none (firmware/bag_rec.h) */
	/* "": write to out; else a new run directory per mission (firmware/rundir.h) */
	char state_dir[CFG_STR_MAX];
	int strategy;            /* enum explore_strategy */
	int generator;           /* enum explore_generator */
	long k_circle;           /* K of the circle generator */
	long k_rim;              /* K of the rim generator */
	int motion;              /* enum mapper_motion_model */
	double r_max_m;          /* range cap of the mission */
	double sigma_m;          /* sensor accuracy, sigma of a fresh point */
	double sigma_min_m;      /* floor of fused sigmas */
	double d_fuse_m;         /* fusion threshold, 0: r_max/100 */
	double pmap_cell_m;      /* point-map index cell */
	long map_points_max;     /* point-map budget, <= PMAP_CAPACITY */
	double raster_cell_m;    /* free-space raster cell */
	double noecho_free_m;    /* no-echo beams are free up to this (capped at r_max) */
	bool icp;                /* align by ICP (else odometry only) */
	double map_length_p_m;   /* P, the non-informative density's length */
	double k_theta_radpm;    /* pose error growth, rotational, per metre */
	double k_xy_mpm;         /* pose error growth, translational, per metre */
	double v0_theta_rad;     /* floor of the current rotational pose error */
	double v0_xy_m;          /* floor of the current translational pose error */
	double gb_lambda_perm;   /* lambda of the gb strategy */
	double j_a_max_m;        /* j: cap of the path-cost length a, 0: none */
	double gain_min_nats;    /* j: stop when the best E[dH] is below this */
	double gb_area_min_m2;   /* gb: stop when the best A_u is below this */
	long view_rays;          /* rays of a candidate's raster view */
	int n_model;             /* enum explore_nmodel */
	double chain_gap_m;      /* point-chain break distance when measuring a */
	double robot_radius_m;   /* robot disc */
	double margin_m;         /* clearance around the disc */
	double free_halfwidth_m; /* half-width of the corridor that must be known free */
	double plan_cell_m;      /* planner grid cell (motion = planned) */
	double plan_clear_w;     /* planner clearance cost weight */
	double plan_clear_dm;    /* planner clearance cost decay (m) */
	long step_limit;         /* observation positions at most */
	uint64_t seed;           /* PRNG seed (rim candidates, random strategy, simulator) */
	long snapshot_every;     /* write map.txt/map.svg every n steps, 0: at the end only */
	bool quiet;              /* no progress lines */
	bool outputs;            /* write the files in out (false: none, the summary struct only) */
	long fuse_passes;        /* bound on clustering passes per step */
	double chi2_max;         /* localization: chi-square bound of a correction */
	double odo_xy_mpm;       /* localization prior: position error per metre */
	double odo_theta_radpm;  /* ... heading error per metre */
	double odo_xy_mprad;     /* ... position error per radian turned */
	double odo_theta_radprad; /* ... heading error per radian turned */
	bool corr_init;           /* localization: correlative retry after a failed ICP */
	bool corr_check;          /* localization: correlative check of an accepted ICP */
	bool corr_spread;         /* localization: ICP information widened by its spread */
	bool loop;                /* observation graph: loop closure and map rebuild */
	long loop_min_hops;       /* a loop closure spans at least this many graph edges */
	long loop_inject;         /* fault test: a wrong loop closure at this step, 0: off */
	/* [icp] (0 for a length: derived from r_max_m / sigma_m as icp_params_default) */
	int icp_metric;                /* enum icp_metric */
	double icp_d_max_m;            /* initial correspondence gate, 0: r_max/10 */
	double icp_d_min_m;            /* floor of the shrinking gate, 0: 5 sigma */
	double icp_shrink_k;           /* gate shrinks to this many RMS pair distances */
	long icp_max_iter;             /* iteration cap */
	double icp_eps_xy_m;           /* convergence: translation step */
	double icp_eps_theta_rad;      /* convergence: rotation step */
	long icp_min_pairs;            /* fewer pairs: the alignment fails */
	double icp_max_corr_xy_m;      /* |t - guess| beyond: divergence, 0: r_max/4 */
	double icp_max_corr_theta_rad; /* |theta - guess| beyond: divergence */
	double icp_degen_min;          /* smallest normalised information eigenvalue */
	double icp_normal_radius_m;    /* PCA normal neighbourhood, 0: r_max/32 */
	double icp_jump_m;             /* scan neighbours farther apart give no line, 0: r_max/20 */
	bool icp_corner_lines;         /* map ICP: lines, not point rows, near corners */
	/* [motion] */
	double v_max_mps;         /* forward speed limit */
	double omega_max_radps;   /* turn rate limit */
	double acc_max_mps2;      /* forward acceleration limit */
	double alpha_max_radps2;  /* angular acceleration limit */
	double pos_tol_m;         /* arrival tolerance of a straight move */
	double heading_tol_rad;   /* arrival tolerance of a rotation */
	double move_timeout_s;    /* a single move must finish within this */
	double stall_s;           /* commanded but not moving this long: blocked, 0: off */
	int blocked;              /* enum nbv_on_blocked */
	long odom_timeout_ms;     /* odometry sample deadline per control cycle */
	long scan_timeout_ms;     /* scan deadline */
	long scan_discard;        /* scans dropped after coming to rest (stale buffers) */
	double drive_localize_hz; /* localization rate while driving, 0: off */
	bool protect;             /* protective stop on new obstacles ahead */
	double backoff_m;         /* recovery back-off along the travelled path */
	/* [lms] */
	char lms[CFG_STR_MAX]; /* scanner device, "" for the simulator */
	long lms_baud;         /* session rate: 9600, 19200, 38400, 500000 */
	long lms_fov_deg;      /* 100 or 180 */
	double lms_res_deg;    /* 1, 0.5 or 0.25 */
	int lms_unit;          /* enum nbv_range_unit */
	long lms_interbyte_ms; /* silence that cuts a partial telegram (USB adapters: bursts) */
	/* [can] */
	/* CANopen timeouts (ms): a drive's SDO answer, the drives' heartbeat (our consumer),
	 * and the drives' consumer time on our heartbeat (written to their 0x1016) */
	long can_sdo_timeout_ms;
	long can_hb_timeout_ms;
	long can_drive_hb_timeout_ms;
	char can[CFG_STR_MAX];     /* CAN interface, "" for the simulator */
	long can_left_node;        /* CiA 402 node id of the left drive */
	long can_right_node;       /* node id of the right drive */
	double wheel_radius_m;     /* drive wheel radius */
	double track_m;            /* wheel separation */
	long sync_hz;              /* SYNC / control cycle rate */
	long can_controller_node;  /* the controller's own node id (heartbeat producer) */
	double can_counts_per_rev; /* encoder counts per motor revolution */
	double can_gear_ratio;     /* motor revolutions per wheel revolution */
	long can_sign_left;        /* +1 or -1: counts direction for forward motion */
	long can_sign_right;
	long can_stale_cycles; /* cycles without drive feedback before a quick stop */
	long rt_cycle_prio;    /* SCHED_FIFO priority of the base cycle thread, 0 = off */
	long rt_reader_prio;   /* SCHED_FIFO priority of the LMS reader thread, 0 = off */
	/* [sim] */
	double sim_sigma_m;             /* simulated range noise (0: noise-free) */
	double sim_dropout;             /* probability of a weak-return beam */
	double sim_odom_scale_dist;     /* odometry: systematic relative distance error */
	double sim_odom_scale_turn;     /* odometry: systematic relative turn error */
	double sim_odom_bias_radpm;     /* odometry: heading drift per metre */
	double sim_odom_sigma_dist;     /* odometry: random distance error, m/sqrt(m) */
	double sim_odom_sigma_turn_rad; /* odometry: random turn error, rad/sqrt(rad) */
	double sim_odom_sigma_turn_m;   /* odometry: random turn error, rad/sqrt(m) */

	/* bookkeeping: where each table entry was last set (index = table row) */
	uint8_t from[CFG_MAX_KEYS];  /* enum cfg_origin */
	uint32_t line[CFG_MAX_KEYS]; /* file line, 0 otherwise */
	char file[CFG_STR_MAX];      /* the configuration file read, "" if none */
	bool resume; /* continue from out/checkpoint (--resume DIR; firmware/checkpoint.h) */
};

/* One row of the parameter table. */
struct cfg_entry {
	const char *name;    /* key and flag name */
	const char *section; /* "mission", "motion", "lms", "can", "sim" */
	enum cfg_type type;
	size_t offset;              /* of the field in struct nbv_config */
	const char *def;            /* default in file syntax (parsed like any value) */
	double min, max;            /* inclusive range for CFG_DOUBLE / CFG_INT */
	const char *unit;           /* "m", "rad/m", ... or "" */
	const char *help;           /* one line */
	const char *const *choices; /* CFG_ENUM: the names, NULL-terminated */
};

/* The table and its length. */
extern const struct cfg_entry cfg_table[];
extern const size_t cfg_table_len;

/* Options that are not parameters (they steer the command itself). */
struct cfg_cli {
	bool help;                /* --help / -h: print the options and exit 0 */
	bool print_config;        /* --print-config: print the effective configuration and exit 0 */
	bool help_markdown;       /* --help-markdown: the options as markdown tables, exit 0 */
	char resume[CFG_STR_MAX]; /* --resume DIR: continue the mission in DIR, "" if not */
	bool overwrite;           /* --overwrite: replace the mission already in out */
};

/* The table row for name (dashes count as underscores), or NULL. */
const struct cfg_entry *cfg_find(const char *name);

/* Every parameter at its default. Returns NBV_OK, or NBV_EINVAL if the table is broken. */
int cfg_defaults(struct nbv_config *c);

/*
 * Set one parameter from its text value. `where` prefixes the message ("robot.conf:12"
 * or "option --r_max_m"); from/line record the origin. Returns NBV_OK, NBV_ENOENT
 * (unknown name), NBV_EPARSE (bad number / value, missing value, too long) or NBV_EINVAL
 * (out of range); err gets "<where>: <reason>".
 */
int cfg_set(struct nbv_config *c, const char *name, const char *value, const char *where,
	    enum cfg_origin from, uint32_t line, char *err, size_t err_len);

/*
 * Parse configuration text buf[0..len) named fname (for messages) on top of *c.
 * Returns NBV_OK, or the error of the first bad line (see cfg_set, plus NBV_EPARSE
 * for syntax) with "fname:line: reason" in err. Stops at the first error.
 */
int cfg_parse_buffer(struct nbv_config *c, const char *fname, const char *buf, size_t len,
		     char *err, size_t err_len);

/* Read and parse the file at path. NBV_ENOENT / NBV_EIO / NBV_EFULL or cfg_parse_buffer's. */
int cfg_load_file(struct nbv_config *c, const char *path, char *err, size_t err_len);

/*
 * The whole command line of `nbvmap explore` (argv[0] is the command name): defaults,
 * then --config FILE if given, then every flag. Then cfg_validate(). Returns NBV_OK or
 * a negative error with the message in err (cli->help is honoured before validation).
 */
int cfg_parse_args(struct nbv_config *c, struct cfg_cli *cli, int argc, char **argv, char *err,
		   size_t err_len);

/*
 * Cross-field checks (values that are each in range but do not go together, discrete
 * sets such as the LMS bauds). NBV_OK or NBV_EINVAL with the origin of the offending
 * value in err.
 */
int cfg_validate(const struct nbv_config *c, char *err, size_t err_len);

/* Value of row e as text in file syntax (what --print-config writes). */
void cfg_format_value(const struct nbv_config *c, const struct cfg_entry *e, char *out,
		      size_t out_len);

/* Write the configuration in file syntax (it parses back to the same values). */
int cfg_print(const struct nbv_config *c, FILE *fp);

/* Write the options of `nbvmap explore`, generated from the table. */
void cfg_print_help(FILE *fp);

/* The options as man page (troff) paragraphs, one .SS per section (nbvmap --man). */
void cfg_print_man_options(FILE *fp);

/* The same as markdown tables, one per section (for the README: --help-markdown). */
void cfg_print_markdown(FILE *fp);

/* Derived values (0 in the file means "derived from r_max_m"). */
double cfg_d_fuse_m(const struct nbv_config *c);

struct mapper_params;
/*
 * The mapper's parameters from the configuration (derived values resolved). Returns
 * NBV_OK, or NBV_EINVAL when the mapper rejects them (then err names the key).
 */
int cfg_mapper_params(const struct nbv_config *c, struct mapper_params *out, char *err,
		      size_t err_len);

/* Parse the start string: true with *x, *y (m), *heading_rad when set, false if empty. */
bool cfg_start_pose(const struct nbv_config *c, double *x_m, double *y_m, double *heading_rad);

#endif
