/*
 * The parameter table and everything it drives (see config.h for the grammar).
 */
#include "firmware/config.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/explore.h"
#include "core/geom.h"
#include "core/icp.h"
#include "core/mapper.h"
#include "core/nbv_err.h"
#include "core/pmap.h"

#define OFF(field) offsetof(struct nbv_config, field)

/* In the order of the core's enums (test_config checks them against the core's names). */
static const char *const strategy_names[] = {"j", "gb", "frontier", "random", NULL};
static const char *const generator_names[] = {"circle", "rim", NULL};
static const char *const motion_names[] = {"straight", "planned", NULL};
static const char *const nmodel_names[] = {"count", "raster", "hit", NULL};
static const char *const unit_names[] = {"mm", "cm", NULL};
static const char *const metric_names[] = {"point_to_point", "point_to_line", NULL};
static const char *const blocked_names[] = {"continue", "abort", NULL};

/*
 * Ranges are sanity bounds, not tuning advice: they reject typing errors (a sigma of
 * 10 m, a negative speed) and values the code cannot honour (more candidates than the
 * mapper's capacity, an r_max beyond the LMS's 81.83 m).
 */
const struct cfg_entry cfg_table[] = {
	/* [mission] */
	{"world", "mission", CFG_STRING, OFF(world), "office", 0, 0, "",
	 "simulated world: NAME (sim/worlds/NAME.world or .yaml) or a FILE", NULL},
	{"start", "mission", CFG_STRING, OFF(start), "", 0, 0, "",
	 "start pose 'x_m y_m heading_deg' in the world, empty: the world's own", NULL},
	{"out", "mission", CFG_STRING, OFF(out), "out", 0, 0, "",
	 "output directory (map.txt, map.svg, report.html, run.jsonl, summary.json); a "
	 "directory that holds a mission is refused (--resume, --overwrite)",
	 NULL},
	{"state_dir", "mission", CFG_STRING, OFF(state_dir), "", 0, 0, "",
	 "robot: each mission in a new STATE_DIR/<UTC time> (STATE_DIR/latest links it; "
	 "--resume last continues the newest unfinished), empty: use out",
	 NULL},
	{"bag", "mission", CFG_STRING, OFF(bag), "", 0, 0, "",
	 "record the mission as a ROS bag FILE (/scan /odom /tf /map ...), empty: none", NULL},
	{"strategy", "mission", CFG_ENUM, OFF(strategy), "j", 0, 0, "",
	 "scoring: j (relative entropy per effort), gb, frontier, random", strategy_names},
	{"generator", "mission", CFG_ENUM, OFF(generator), "circle", 0, 0, "",
	 "candidates: circle (K on r_max/2) or rim (K random in r_max/4..r_max/2)",
	 generator_names},
	{"k_circle", "mission", CFG_INT, OFF(k_circle), "16", 1, 64, "",
	 "K, candidates of the circle generator", NULL},
	{"k_rim", "mission", CFG_INT, OFF(k_rim), "32", 1, 64, "",
	 "K, candidates of the rim generator", NULL},
	{"motion", "mission", CFG_ENUM, OFF(motion), "straight", 0, 0, "",
	 "motion model: straight (rotate, one straight move) or planned (configuration-space path)",
	 motion_names},
	{"r_max_m", "mission", CFG_DOUBLE, OFF(r_max_m), "8.0", 0.5, 81.83, "m",
	 "range cap of the mission (beams beyond are invalid)", NULL},
	{"sigma_m", "mission", CFG_DOUBLE, OFF(sigma_m), "0.01", 1e-4, 0.5, "m",
	 "sensor accuracy: sigma of a fresh point", NULL},
	{"sigma_min_m", "mission", CFG_DOUBLE, OFF(sigma_min_m), "0.002", 1e-5, 0.5, "m",
	 "floor of a fused point's sigma", NULL},
	{"d_fuse_m", "mission", CFG_DOUBLE, OFF(d_fuse_m), "0", 0, 0.99, "m",
	 "fusion distance, 0: r_max_m/100", NULL},
	{"pmap_cell_m", "mission", CFG_DOUBLE, OFF(pmap_cell_m), "0.25", 0.01, 10.0, "m",
	 "cell of the point map's spatial index", NULL},
	{"raster_cell_m", "mission", CFG_DOUBLE, OFF(raster_cell_m), "0.1", 0.01, 1.0, "m",
	 "cell of the free-space raster (2048 cells a side, centred on the start)", NULL},
	{"map_points_max", "mission", CFG_INT, OFF(map_points_max), "65536", 100, PMAP_CAPACITY,
	 "points",
	 "point-map budget (at most PMAP_CAPACITY); reaching it ends the mission as map_full",
	 NULL},
	{"noecho_free_m", "mission", CFG_DOUBLE, OFF(noecho_free_m), "81.83", 0, 81.83, "m",
	 "beams without echo count as free up to this (capped at r_max_m), 0: dark surfaces", NULL},
	{"icp", "mission", CFG_BOOL, OFF(icp), "true", 0, 0, "",
	 "align scans and maps by ICP (false: trust odometry)", NULL},
	{"map_length_p_m", "mission", CFG_DOUBLE, OFF(map_length_p_m), "100", 1.0, 1e6, "m",
	 "P, length of the non-informative uniform density", NULL},
	{"k_theta_radpm", "mission", CFG_DOUBLE, OFF(k_theta_radpm), "0.02", 0, 0.99, "rad/m",
	 "growth of the rotational pose error with travel", NULL},
	{"k_xy_mpm", "mission", CFG_DOUBLE, OFF(k_xy_mpm), "0.02", 0, 0.99, "m/m",
	 "growth of the translational pose error with travel", NULL},
	{"v0_theta_rad", "mission", CFG_DOUBLE, OFF(v0_theta_rad), "0", 0, 0.99, "rad",
	 "floor of the current rotational pose error", NULL},
	{"v0_xy_m", "mission", CFG_DOUBLE, OFF(v0_xy_m), "0", 0, 9.99, "m",
	 "floor of the current translational pose error", NULL},
	{"j_a_max_m", "mission", CFG_DOUBLE, OFF(j_a_max_m), "0", 0, 1000.0, "m",
	 "j: cap of a, the length that prices the path in J = -E[dH] / (1 + C/a) (0: SPEC, "
	 "a >= r_max, no cap)",
	 NULL},
	{"gb_lambda_perm", "mission", CFG_DOUBLE, OFF(gb_lambda_perm), "0.2", 0, 100.0, "1/m",
	 "lambda of the gb strategy, A_u * exp(-lambda * L)", NULL},
	{"gain_min_nats", "mission", CFG_DOUBLE, OFF(gain_min_nats), "10", -1e9, 1e9, "nat",
	 "j: stop when the best candidate's E[dH] is below this", NULL},
	{"gb_area_min_m2", "mission", CFG_DOUBLE, OFF(gb_area_min_m2), "1", 0, 1e6, "m^2",
	 "gb: stop when the best unexplored visible area is below this", NULL},
	{"view_rays", "mission", CFG_INT, OFF(view_rays), "180", 8, 4096, "",
	 "rays of a candidate's raster view (gb, frontier, n_model raster)", NULL},
	{"n_model", "mission", CFG_ENUM, OFF(n_model), "raster", 0, 0, "",
	 "N(q) estimate: count (paper, N_k - |A|), raster (virtual beams reaching unknown) or hit "
	 "(beams meeting a surface in unknown space)",
	 nmodel_names},
	{"chain_gap_m", "mission", CFG_DOUBLE, OFF(chain_gap_m), "0.3", 0.01, 10.0, "m",
	 "neighbours farther apart break a point chain when measuring a", NULL},
	{"robot_radius_m", "mission", CFG_DOUBLE, OFF(robot_radius_m), "0.3", 0.05, 4.99, "m",
	 "radius of the robot disc", NULL},
	{"margin_m", "mission", CFG_DOUBLE, OFF(margin_m), "0.1", 0, 4.99, "m",
	 "safety margin kept around the robot disc", NULL},
	{"free_halfwidth_m", "mission", CFG_DOUBLE, OFF(free_halfwidth_m), "0.2", 0, 4.99, "m",
	 "half-width of the corridor along a move that must be known free", NULL},
	{"plan_cell_m", "mission", CFG_DOUBLE, OFF(plan_cell_m), "0.05", 0.01, 1.0, "m",
	 "configuration-space planner cell (planned paths, far frontiers)", NULL},
	{"plan_clear_weight", "mission", CFG_DOUBLE, OFF(plan_clear_w), "2", 0, 100, "",
	 "planner: extra cost per metre at the clearance limit r+m (0: shortest path)", NULL},
	{"plan_clear_decay_m", "mission", CFG_DOUBLE, OFF(plan_clear_dm), "0.3", 0.01, 10, "m",
	 "planner: the extra cost falls by e per this much clearance beyond r+m; legs keep it",
	 NULL},
	{"step_limit", "mission", CFG_INT, OFF(step_limit), "200", 1, 100000, "",
	 "step limit: observation positions at most", NULL},
	{"seed", "mission", CFG_U64, OFF(seed), "1", 0, 0, "",
	 "PRNG seed: rim candidates, random strategy, simulator noise", NULL},
	{"snapshot_every", "mission", CFG_INT, OFF(snapshot_every), "1", 0, 100000, "steps",
	 "rewrite map.txt and map.svg every n steps, 0: at the end only", NULL},
	{"quiet", "mission", CFG_BOOL, OFF(quiet), "false", 0, 0, "",
	 "no progress line per step on stderr", NULL},
	{"outputs", "mission", CFG_BOOL, OFF(outputs), "true", 0, 0, "",
	 "write the files in out (false: run the same mission, write nothing; benchmarks)", NULL},
	{"fuse_passes", "mission", CFG_INT, OFF(fuse_passes), "8", 1, 64, "",
	 "bound on the clustering passes of the fusion per step", NULL},
	{"chi2_max", "mission", CFG_DOUBLE, OFF(chi2_max), "16.27", 0.1, 1e6, "",
	 "localization: a correction whose chi-square (3 dof) against the odometry prior is "
	 "above this is rejected and the observation not fused",
	 NULL},
	{"odo_xy_mpm", "mission", CFG_DOUBLE, OFF(odo_xy_mpm), "0.02", 0, 0.99, "m/m",
	 "localization prior: odometry position error per metre driven", NULL},
	{"odo_theta_radpm", "mission", CFG_DOUBLE, OFF(odo_theta_radpm), "0.005", 0, 0.99, "rad/m",
	 "localization prior: odometry heading error per metre driven", NULL},
	{"odo_xy_mprad", "mission", CFG_DOUBLE, OFF(odo_xy_mprad), "0.001", 0, 0.99, "m/rad",
	 "localization prior: odometry position error per radian turned", NULL},
	{"odo_theta_radprad", "mission", CFG_DOUBLE, OFF(odo_theta_radprad), "0.02", 0, 0.99,
	 "rad/rad", "localization prior: odometry heading error per radian turned", NULL},
	{"corr_init", "mission", CFG_BOOL, OFF(corr_init), "true", 0, 0, "",
	 "localization: when ICP fails or is rejected, retry from the correlative matcher's peak",
	 NULL},
	{"corr_check", "mission", CFG_BOOL, OFF(corr_check), "false", 0, 0, "",
	 "localization: an accepted ICP pose must score near the correlative matcher's best in "
	 "the prior window, else ICP reruns from that peak or the observation is not fused",
	 NULL},
	{"corr_spread", "mission", CFG_BOOL, OFF(corr_spread), "false", 0, 0, "",
	 "localization, with corr_check: ICP's information is widened by the correlative score "
	 "surface's spread (a direction few points constrain)",
	 NULL},
	{"loop", "mission", CFG_BOOL, OFF(loop), "false", 0, 0, "",
	 "pose graph of the observation positions: loop closure, map rebuild", NULL},
	{"loop_min_hops", "mission", CFG_INT, OFF(loop_min_hops), "6", 2, 512, "",
	 "a loop closure joins nodes at least this many graph edges apart", NULL},
	{"loop_inject", "mission", CFG_INT, OFF(loop_inject), "0", 0, 100000, "",
	 "fault test: add a wrong loop closure (1 m, 10 deg off) at this step, 0: off", NULL},
	/* [icp] */
	{"icp_metric", "icp", CFG_ENUM, OFF(icp_metric), "point_to_line", 0, 0, "",
	 "error metric: point_to_line (Censi's PL-ICP) or point_to_point", metric_names},
	{"icp_d_max_m", "icp", CFG_DOUBLE, OFF(icp_d_max_m), "0", 0, 10.0, "m",
	 "initial correspondence gate d_max, 0: r_max_m/10", NULL},
	{"icp_d_min_m", "icp", CFG_DOUBLE, OFF(icp_d_min_m), "0", 0, 10.0, "m",
	 "floor of the shrinking gate, 0: 5 sigma_m", NULL},
	{"icp_shrink_k", "icp", CFG_DOUBLE, OFF(icp_shrink_k), "0", 0, 100.0, "",
	 "the gate shrinks to this many RMS pair distances, 0: ICP default", NULL},
	{"icp_max_iter", "icp", CFG_INT, OFF(icp_max_iter), "0", 0, 1000, "",
	 "iteration cap, 0: ICP default", NULL},
	{"icp_eps_xy_m", "icp", CFG_DOUBLE, OFF(icp_eps_xy_m), "0", 0, 0.1, "m",
	 "convergence: translation step below this, 0: ICP default", NULL},
	{"icp_eps_theta_rad", "icp", CFG_DOUBLE, OFF(icp_eps_theta_rad), "0", 0, 0.1, "rad",
	 "convergence: rotation step below this, 0: ICP default", NULL},
	{"icp_min_pairs", "icp", CFG_INT, OFF(icp_min_pairs), "0", 0, 8192, "",
	 "fewer pairs: the alignment fails (odometry is used), 0: ICP default", NULL},
	{"icp_max_corr_xy_m", "icp", CFG_DOUBLE, OFF(icp_max_corr_xy_m), "0", 0, 100.0, "m",
	 "a correction beyond this is divergence, 0: r_max_m/4", NULL},
	{"icp_max_corr_theta_rad", "icp", CFG_DOUBLE, OFF(icp_max_corr_theta_rad), "0", 0, 3.15,
	 "rad", "a rotation correction beyond this is divergence, 0: ICP default", NULL},
	{"icp_degen_min", "icp", CFG_DOUBLE, OFF(icp_degen_min), "0", 0, 1.0, "",
	 "least normalised information eigenvalue (degenerate below), 0: ICP default", NULL},
	{"icp_normal_radius_m", "icp", CFG_DOUBLE, OFF(icp_normal_radius_m), "0", 0, 10.0, "m",
	 "neighbourhood of a map point's PCA normal, 0: r_max_m/32", NULL},
	{"icp_jump_m", "icp", CFG_DOUBLE, OFF(icp_jump_m), "0", 0, 10.0, "m",
	 "neighbouring beams farther apart give no line, 0: r_max_m/20", NULL},
	{"icp_corner_lines", "icp", CFG_BOOL, OFF(icp_corner_lines), "false", 0, 0, "",
	 "map ICP: wall samples near a corner get lines, not point rows (issue 14 bias)", NULL},
	/* [motion] */
	{"v_max_mps", "motion", CFG_DOUBLE, OFF(v_max_mps), "0.5", 0.01, 3.0, "m/s",
	 "forward speed limit", NULL},
	{"omega_max_radps", "motion", CFG_DOUBLE, OFF(omega_max_radps), "1.0", 0.01, 6.0, "rad/s",
	 "turn rate limit", NULL},
	{"acc_max_mps2", "motion", CFG_DOUBLE, OFF(acc_max_mps2), "0.5", 0.01, 10.0, "m/s^2",
	 "forward acceleration limit", NULL},
	{"alpha_max_radps2", "motion", CFG_DOUBLE, OFF(alpha_max_radps2), "1.5", 0.01, 20.0,
	 "rad/s^2", "angular acceleration limit", NULL},
	{"pos_tol_m", "motion", CFG_DOUBLE, OFF(pos_tol_m), "0.01", 0.001, 0.5, "m",
	 "arrival tolerance of a straight move", NULL},
	{"heading_tol_rad", "motion", CFG_DOUBLE, OFF(heading_tol_rad), "0.005", 1e-4, 0.5, "rad",
	 "arrival tolerance of a rotation", NULL},
	{"move_timeout_s", "motion", CFG_DOUBLE, OFF(move_timeout_s), "120", 1.0, 3600.0, "s",
	 "a single rotation or move must finish within this (mission clock)", NULL},
	{"stall_s", "motion", CFG_DOUBLE, OFF(stall_s), "2", 0, 60.0, "s",
	 "commanded to move but not moving for this long: blocked, stop (0: off)", NULL},
	{"blocked", "motion", CFG_ENUM, OFF(blocked), "continue", 0, 0, "",
	 "a move blocked (stall, move timeout): quick stop, then continue (re-enable, scan "
	 "where it stands, replan) or abort (exit 4)",
	 blocked_names},
	{"odom_timeout_ms", "motion", CFG_INT, OFF(odom_timeout_ms), "200", 10, 10000, "ms",
	 "deadline of each odometry sample; missing feedback stops the base", NULL},
	{"scan_timeout_ms", "motion", CFG_INT, OFF(scan_timeout_ms), "2000", 10, 60000, "ms",
	 "deadline of each scan", NULL},
	{"scan_discard", "motion", CFG_INT, OFF(scan_discard), "0", 0, 10, "",
	 "extra scans dropped after coming to rest (the robot's scanner reads only fresh ones)",
	 NULL},
	{"drive_localize_hz", "motion", CFG_DOUBLE, OFF(drive_localize_hz), "4", 0, 75.0, "Hz",
	 "while driving: localize the streamed scan against the map this often (0: off)", NULL},
	{"protect", "motion", CFG_BOOL, OFF(protect), "true", 0, 0, "",
	 "while driving: protective stop when a point not in the map comes within "
	 "robot_radius_m + margin_m of the path ahead, then replan",
	 NULL},
	{"backoff_m", "motion", CFG_DOUBLE, OFF(backoff_m), "0.4", 0, 5.0, "m",
	 "recovery: after a blocked move or where the robot cannot turn, back off this far "
	 "along the travelled path before the scans (0: off)",
	 NULL},
	/* [lms] */
	{"lms", "lms", CFG_STRING, OFF(lms), "", 0, 0, "",
	 "LMS 2xx serial device (e.g. /dev/ttyUSB0), empty: the simulator", NULL},
	{"lms_baud", "lms", CFG_INT, OFF(lms_baud), "38400", 9600, 500000, "baud",
	 "session line speed: 9600, 19200, 38400 or 500000 (the device's is detected)", NULL},
	{"lms_fov_deg", "lms", CFG_INT, OFF(lms_fov_deg), "180", 100, 180, "deg",
	 "scanner field of view: 100 or 180", NULL},
	{"lms_res_deg", "lms", CFG_DOUBLE, OFF(lms_res_deg), "1", 0.25, 1.0, "deg",
	 "angular resolution: 1, 0.5 or 0.25 (0.25 with 100 deg only)", NULL},
	{"lms_unit", "lms", CFG_ENUM, OFF(lms_unit), "mm", 0, 0, "",
	 "range unit: mm (8.183 m max) or cm (81.83 m max)", unit_names},
	{"lms_interbyte_ms", "lms", CFG_INT, OFF(lms_interbyte_ms), "40", 1, 1000, "ms",
	 "silence that cuts a partial telegram (USB-serial adapters deliver in 16 ms bursts)",
	 NULL},
	{"rt_reader_prio", "lms", CFG_INT, OFF(rt_reader_prio), "0", 0, 99, "",
	 "SCHED_FIFO priority of the scanner reader thread, 0: normal scheduling (robot: 70)",
	 NULL},
	/* [can] */
	{"can", "can", CFG_STRING, OFF(can), "", 0, 0, "",
	 "CAN interface of the base (e.g. can0), empty: the simulator", NULL},
	{"can_left_node", "can", CFG_INT, OFF(can_left_node), "1", 1, 127, "",
	 "CANopen node id of the left wheel drive", NULL},
	{"can_right_node", "can", CFG_INT, OFF(can_right_node), "2", 1, 127, "",
	 "CANopen node id of the right wheel drive", NULL},
	{"wheel_radius_m", "can", CFG_DOUBLE, OFF(wheel_radius_m), "0.12", 0.01, 1.0, "m",
	 "drive wheel radius", NULL},
	{"track_m", "can", CFG_DOUBLE, OFF(track_m), "0.60", 0.05, 5.0, "m",
	 "distance between the drive wheels", NULL},
	{"sync_hz", "can", CFG_INT, OFF(sync_hz), "50", 1, 1000, "Hz",
	 "SYNC rate = control cycle (the simulator steps at this rate too)", NULL},
	{"can_controller_node", "can", CFG_INT, OFF(can_controller_node), "5", 1, 127, "",
	 "the controller's own node id (its heartbeat is 0x700 + id)", NULL},
	{"can_counts_per_rev", "can", CFG_DOUBLE, OFF(can_counts_per_rev), "8024", 1, 1e7, "",
	 "encoder counts per motor revolution", NULL},
	{"can_gear_ratio", "can", CFG_DOUBLE, OFF(can_gear_ratio), "1", 0.001, 1000.0, "",
	 "motor revolutions per wheel revolution", NULL},
	{"can_sign_left", "can", CFG_INT, OFF(can_sign_left), "1", -1, 1, "",
	 "+1 or -1: direction of the left encoder counts when driving forward", NULL},
	{"can_sign_right", "can", CFG_INT, OFF(can_sign_right), "-1", -1, 1, "",
	 "+1 or -1: the same for the right wheel (mirrored motor: -1)", NULL},
	{"can_sdo_timeout_ms", "can", CFG_INT, OFF(can_sdo_timeout_ms), "100", 10, 10000, "ms",
	 "wait for a drive's SDO answer (bring-up: PDO mapping, modes, limits)", NULL},
	{"can_hb_timeout_ms", "can", CFG_INT, OFF(can_hb_timeout_ms), "300", 50, 10000, "ms",
	 "a drive silent this long (heartbeat lost) quick-stops the base", NULL},
	{"can_drive_hb_timeout_ms", "can", CFG_INT, OFF(can_drive_hb_timeout_ms), "250", 50, 10000,
	 "ms", "the drives quick-stop when the controller is silent this long (0x1016)", NULL},
	{"can_stale_cycles", "can", CFG_INT, OFF(can_stale_cycles), "5", 1, 1000, "",
	 "control cycles without drive feedback (TPDOs) before the base is quick-stopped", NULL},
	{"rt_cycle_prio", "can", CFG_INT, OFF(rt_cycle_prio), "0", 0, 99, "",
	 "SCHED_FIFO priority of the base's cycle thread (and mlockall), 0: normal "
	 "scheduling (robot: 80)",
	 NULL},
	/* [sim] */
	{"sim_sigma_m", "sim", CFG_DOUBLE, OFF(sim_sigma_m), "0.01", 0, 0.5, "m",
	 "simulated LMS range noise (1 sigma), 0: noise-free", NULL},
	{"sim_dropout", "sim", CFG_DOUBLE, OFF(sim_dropout), "0", 0, 1.0, "",
	 "probability that a simulated beam reports a weak return", NULL},
	{"sim_odom_scale_dist", "sim", CFG_DOUBLE, OFF(sim_odom_scale_dist), "0.005", -0.5, 0.5, "",
	 "simulated odometry: systematic relative distance error", NULL},
	{"sim_odom_scale_turn", "sim", CFG_DOUBLE, OFF(sim_odom_scale_turn), "0.01", -0.5, 0.5, "",
	 "simulated odometry: systematic relative turn error", NULL},
	{"sim_odom_bias_radpm", "sim", CFG_DOUBLE, OFF(sim_odom_bias_radpm), "0.002", -1.0, 1.0,
	 "rad/m", "simulated odometry: heading drift per metre driven", NULL},
	{"sim_odom_sigma_dist", "sim", CFG_DOUBLE, OFF(sim_odom_sigma_dist), "0.01", 0, 1.0,
	 "m/sqrt(m)", "simulated odometry: random distance error", NULL},
	{"sim_odom_sigma_turn_rad", "sim", CFG_DOUBLE, OFF(sim_odom_sigma_turn_rad), "0.01", 0, 1.0,
	 "rad/sqrt(rad)", "simulated odometry: random turn error per turn", NULL},
	{"sim_odom_sigma_turn_m", "sim", CFG_DOUBLE, OFF(sim_odom_sigma_turn_m), "0.005", 0, 1.0,
	 "rad/sqrt(m)", "simulated odometry: random turn error per metre driven", NULL},
};
const size_t cfg_table_len = sizeof(cfg_table) / sizeof(cfg_table[0]);

/* The sections in the order --print-config writes them. */
static const char *const section_names[] = {"mission", "icp", "motion", "lms", "can", "sim"};
#define N_SECTIONS (sizeof(section_names) / sizeof(section_names[0]))

static void errf(char *err, size_t err_len, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
static void errf(char *err, size_t err_len, const char *fmt, ...)
{
	if (!err || err_len == 0)
		return;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(err, err_len, fmt, ap);
	va_end(ap);
}

/* Shortest %g text that reads back to exactly v (so print-config round-trips). */
static void fmt_double(double v, char *out, size_t out_len)
{
	if (v == floor(v) && fabs(v) < 1e15) { /* integral: "10000", not "1e+04" */
		snprintf(out, out_len, "%.0f", v);
		return;
	}
	for (int prec = 1; prec <= 17; prec++) {
		snprintf(out, out_len, "%.*g", prec, v);
		if (strtod(out, NULL) == v)
			return;
	}
}

/* Name comparison where '-' and '_' are the same character. */
static bool name_eq(const char *a, const char *b)
{
	for (size_t i = 0; i < CFG_LINE_MAX; i++) {
		char ca = a[i] == '-' ? '_' : a[i];
		char cb = b[i] == '-' ? '_' : b[i];
		if (ca != cb)
			return false;
		if (ca == '\0')
			return true;
	}
	return false;
}

const struct cfg_entry *cfg_find(const char *name)
{
	if (!name)
		return NULL;
	for (size_t i = 0; i < cfg_table_len; i++)
		if (name_eq(cfg_table[i].name, name))
			return &cfg_table[i];
	return NULL;
}

static size_t row_of(const struct cfg_entry *e)
{
	return (size_t)(e - cfg_table);
}

/* Only digits, one sign, '.', exponent: rejects "nan", "inf", hex floats, "8m", " 8". */
static bool looks_decimal(const char *s, bool allow_frac)
{
	size_t n = strlen(s);
	if (n == 0)
		return false;
	bool digit = false;
	for (size_t i = 0; i < n; i++) {
		char ch = s[i];
		if (ch >= '0' && ch <= '9')
			digit = true;
		else if ((ch == '+' || ch == '-') &&
			 (i == 0 || (allow_frac && (s[i - 1] == 'e' || s[i - 1] == 'E'))))
			continue;
		else if (allow_frac && (ch == '.' || ch == 'e' || ch == 'E'))
			continue;
		else
			return false;
	}
	return digit;
}

static bool parse_double(const char *s, double *out)
{
	if (!looks_decimal(s, true))
		return false;
	char *end = NULL;
	errno = 0;
	double v = strtod(s, &end);
	if (end == s || *end != '\0' || errno == ERANGE || !isfinite(v))
		return false;
	*out = v;
	return true;
}

static bool parse_long(const char *s, long *out)
{
	if (!looks_decimal(s, false))
		return false;
	char *end = NULL;
	errno = 0;
	long v = strtol(s, &end, 10);
	if (end == s || *end != '\0' || errno == ERANGE)
		return false;
	*out = v;
	return true;
}

static bool parse_u64(const char *s, uint64_t *out)
{
	if (!looks_decimal(s, false) || s[0] == '-' || s[0] == '+')
		return false;
	char *end = NULL;
	errno = 0;
	unsigned long long v = strtoull(s, &end, 10);
	if (end == s || *end != '\0' || errno == ERANGE)
		return false;
	*out = (uint64_t)v;
	return true;
}

static bool parse_bool(const char *s, bool *out)
{
	static const char *const yes[] = {"true", "yes", "on", "1"};
	static const char *const no[] = {"false", "no", "off", "0"};
	for (size_t i = 0; i < 4; i++) {
		if (strcmp(s, yes[i]) == 0) {
			*out = true;
			return true;
		}
		if (strcmp(s, no[i]) == 0) {
			*out = false;
			return true;
		}
	}
	return false;
}

static void choices_text(const struct cfg_entry *e, char *out, size_t out_len)
{
	size_t used = 0;
	out[0] = '\0';
	for (size_t i = 0; e->choices && e->choices[i] && used < out_len; i++) {
		int n = snprintf(out + used, out_len - used, "%s%s", i ? ", " : "", e->choices[i]);
		if (n < 0)
			break;
		used += (size_t)n;
	}
}

int cfg_set(struct nbv_config *c, const char *name, const char *value, const char *where,
	    enum cfg_origin from, uint32_t line, char *err, size_t err_len)
{
	if (!c || !name || !where)
		return NBV_EINVAL;
	const struct cfg_entry *e = cfg_find(name);
	if (!e) {
		if (from == CFG_FROM_FLAG)
			errf(err, err_len, "%s: unknown option", where);
		else
			errf(err, err_len, "%s: unknown key '%s'", where, name);
		return NBV_ENOENT;
	}
	if (!value || value[0] == '\0') {
		/* An empty string is a value for strings ("" selects the simulator). */
		if (e->type != CFG_STRING || !value) {
			errf(err, err_len, "%s: missing value for %s", where, e->name);
			return NBV_EPARSE;
		}
	}
	char *field = (char *)c + e->offset;
	char lo[32], hi[32];
	fmt_double(e->min, lo, sizeof lo);
	fmt_double(e->max, hi, sizeof hi);
	switch (e->type) {
	case CFG_DOUBLE: {
		double v;
		if (!parse_double(value, &v)) {
			errf(err, err_len, "%s: bad number '%s' for %s", where, value, e->name);
			return NBV_EPARSE;
		}
		if (v < e->min || v > e->max) {
			errf(err, err_len, "%s: %s = %s out of range [%s, %s]%s%s", where, e->name,
			     value, lo, hi, e->unit[0] ? " " : "", e->unit);
			return NBV_EINVAL;
		}
		memcpy(field, &v, sizeof v);
		break;
	}
	case CFG_INT: {
		long v;
		if (!parse_long(value, &v)) {
			errf(err, err_len, "%s: bad number '%s' for %s (an integer)", where, value,
			     e->name);
			return NBV_EPARSE;
		}
		if ((double)v < e->min || (double)v > e->max) {
			errf(err, err_len, "%s: %s = %s out of range [%s, %s]%s%s", where, e->name,
			     value, lo, hi, e->unit[0] ? " " : "", e->unit);
			return NBV_EINVAL;
		}
		memcpy(field, &v, sizeof v);
		break;
	}
	case CFG_U64: {
		uint64_t v;
		if (!parse_u64(value, &v)) {
			errf(err, err_len, "%s: bad number '%s' for %s (0 to 2^64-1)", where, value,
			     e->name);
			return NBV_EPARSE;
		}
		memcpy(field, &v, sizeof v);
		break;
	}
	case CFG_BOOL: {
		bool v;
		if (!parse_bool(value, &v)) {
			errf(err, err_len, "%s: bad value '%s' for %s (true or false)", where,
			     value, e->name);
			return NBV_EPARSE;
		}
		memcpy(field, &v, sizeof v);
		break;
	}
	case CFG_STRING: {
		size_t n = strlen(value);
		if (n >= CFG_STR_MAX) {
			errf(err, err_len, "%s: value for %s too long (%zu characters, max %u)",
			     where, e->name, n, CFG_STR_MAX - 1u);
			return NBV_EPARSE;
		}
		memcpy(field, value, n + 1);
		break;
	}
	case CFG_ENUM: {
		int idx = -1;
		for (int i = 0; e->choices && e->choices[i]; i++)
			if (strcmp(e->choices[i], value) == 0)
				idx = i;
		if (idx < 0) {
			char list[128];
			choices_text(e, list, sizeof list);
			errf(err, err_len, "%s: bad value '%s' for %s (one of: %s)", where, value,
			     e->name, list);
			return NBV_EPARSE;
		}
		memcpy(field, &idx, sizeof idx);
		break;
	}
	default: return NBV_EINVAL;
	}
	c->from[row_of(e)] = (uint8_t)from;
	c->line[row_of(e)] = line;
	return NBV_OK;
}

int cfg_defaults(struct nbv_config *c)
{
	if (!c || cfg_table_len > CFG_MAX_KEYS)
		return NBV_EINVAL;
	memset(c, 0, sizeof *c);
	for (size_t i = 0; i < cfg_table_len; i++) {
		char err[CFG_ERR_MAX];
		if (cfg_set(c, cfg_table[i].name, cfg_table[i].def, "default", CFG_FROM_DEFAULT, 0,
			    err, sizeof err) != NBV_OK)
			return NBV_EINVAL;
	}
	return NBV_OK;
}

static bool is_space(char ch)
{
	return ch == ' ' || ch == '\t' || ch == '\r' || ch == '\f' || ch == '\v';
}

/* Trim s[0..n) in place; returns the new start and sets *n. */
static char *trim(char *s, size_t *n)
{
	while (*n > 0 && is_space(s[0])) {
		s++;
		(*n)--;
	}
	while (*n > 0 && is_space(s[*n - 1]))
		(*n)--;
	s[*n] = '\0';
	return s;
}

static bool valid_name(const char *s)
{
	if (!s[0])
		return false;
	for (const char *p = s; *p; p++) {
		char ch = *p;
		if (!((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') ||
		      (ch >= '0' && ch <= '9') || ch == '_' || ch == '-'))
			return false;
	}
	return true;
}

static int find_section(const char *name)
{
	for (size_t i = 0; i < N_SECTIONS; i++)
		if (strcmp(section_names[i], name) == 0)
			return (int)i;
	return -1;
}

/* One line (NUL-terminated, no newline, may be modified). */
static int parse_line(struct nbv_config *c, const char *fname, uint32_t lineno, char *text,
		      int *section, uint32_t *set_at, char *err, size_t err_len)
{
	char where[CFG_STR_MAX + 16];
	snprintf(where, sizeof where, "%s:%u", fname, (unsigned)lineno);
	size_t n = strlen(text);
	for (size_t i = 0; i < n; i++) {
		if (text[i] == '#' || text[i] == ';') {
			n = i;
			break;
		}
		/* Control characters other than tab/CR are never part of a valid line. */
		if ((unsigned char)text[i] < 0x20 && !is_space(text[i])) {
			errf(err, err_len, "%s: invalid character 0x%02x", where,
			     (unsigned)(unsigned char)text[i]);
			return NBV_EPARSE;
		}
	}
	char *s = trim(text, &n);
	if (n == 0)
		return NBV_OK;
	if (s[0] == '[') {
		if (s[n - 1] != ']') {
			errf(err, err_len, "%s: expected ']' to close the section header", where);
			return NBV_EPARSE;
		}
		s[n - 1] = '\0';
		size_t m = n - 2;
		char *name = trim(s + 1, &m);
		int sec = find_section(name);
		if (sec < 0) {
			errf(err, err_len,
			     "%s: unknown section [%s] (mission, icp, motion, lms, can, sim)",
			     where, name);
			return NBV_EPARSE;
		}
		*section = sec;
		return NBV_OK;
	}
	char *eq = strchr(s, '=');
	if (!eq) {
		errf(err, err_len, "%s: expected 'name = value'", where);
		return NBV_EPARSE;
	}
	*eq = '\0';
	size_t kn = (size_t)(eq - s), vn = strlen(eq + 1);
	char *key = trim(s, &kn);
	char *val = trim(eq + 1, &vn);
	if (!valid_name(key)) {
		errf(err, err_len, "%s: expected 'name = value'", where);
		return NBV_EPARSE;
	}
	const struct cfg_entry *e = cfg_find(key);
	if (!e) {
		errf(err, err_len, "%s: unknown key '%s'", where, key);
		return NBV_ENOENT;
	}
	if (*section >= 0 && strcmp(section_names[*section], e->section) != 0) {
		errf(err, err_len, "%s: %s belongs in [%s], not [%s]", where, e->name, e->section,
		     section_names[*section]);
		return NBV_EPARSE;
	}
	size_t row = row_of(e);
	if (set_at[row]) {
		errf(err, err_len, "%s: %s already set at line %u", where, e->name,
		     (unsigned)set_at[row]);
		return NBV_EPARSE;
	}
	if (vn == 0 && e->type != CFG_STRING) {
		errf(err, err_len, "%s: missing value for %s", where, e->name);
		return NBV_EPARSE;
	}
	int rc = cfg_set(c, key, val, where, CFG_FROM_FILE, lineno, err, err_len);
	if (rc == NBV_OK)
		set_at[row] = lineno;
	return rc;
}

int cfg_parse_buffer(struct nbv_config *c, const char *fname, const char *buf, size_t len,
		     char *err, size_t err_len)
{
	if (!c || !fname || (!buf && len))
		return NBV_EINVAL;
	uint32_t set_at[CFG_MAX_KEYS] = {0};
	int section = -1;
	char line[CFG_LINE_MAX + 1];
	uint32_t lineno = 0;
	size_t pos = 0;
	/* Bounded: each iteration consumes at least one byte or ends. */
	while (pos < len) {
		lineno++;
		size_t start = pos;
		while (pos < len && buf[pos] != '\n')
			pos++;
		size_t n = pos - start;
		if (pos < len)
			pos++; /* the newline */
		if (n > CFG_LINE_MAX) {
			errf(err, err_len, "%s:%u: line too long (max %u characters)", fname,
			     (unsigned)lineno, CFG_LINE_MAX);
			return NBV_EPARSE;
		}
		memcpy(line, buf + start, n);
		line[n] = '\0';
		if (memchr(buf + start, '\0', n)) {
			errf(err, err_len, "%s:%u: invalid character 0x00", fname,
			     (unsigned)lineno);
			return NBV_EPARSE;
		}
		int rc = parse_line(c, fname, lineno, line, &section, set_at, err, err_len);
		if (rc != NBV_OK)
			return rc;
	}
	return NBV_OK;
}

int cfg_load_file(struct nbv_config *c, const char *path, char *err, size_t err_len)
{
	/* Static: read once at start-up, before the mission; keeps 64 KiB off the stack. */
	static char buf[CFG_FILE_MAX + 1];
	if (!c || !path)
		return NBV_EINVAL;
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0) {
		errf(err, err_len, "%s: cannot open: %s", path, strerror(errno));
		return errno == ENOENT ? NBV_ENOENT : NBV_EIO;
	}
	size_t len = 0;
	for (;;) { /* bounded by CFG_FILE_MAX + 1 bytes */
		ssize_t r = read(fd, buf + len, sizeof buf - len);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0) {
			errf(err, err_len, "%s: read failed: %s", path, strerror(errno));
			close(fd);
			return NBV_EIO;
		}
		if (r == 0)
			break;
		len += (size_t)r;
		if (len > CFG_FILE_MAX) {
			errf(err, err_len, "%s: file too large (max %u bytes)", path, CFG_FILE_MAX);
			close(fd);
			return NBV_EFULL;
		}
	}
	close(fd);
	size_t pn = strlen(path);
	if (pn >= sizeof c->file)
		pn = sizeof c->file - 1;
	memcpy(c->file, path, pn);
	c->file[pn] = '\0';
	return cfg_parse_buffer(c, path, buf, len, err, err_len);
}

static bool is_flag(const char *arg, const char *name)
{
	size_t n = strlen(name);
	return strncmp(arg, "--", 2) == 0 && strncmp(arg + 2, name, n) == 0 &&
	       (arg[2 + n] == '\0' || arg[2 + n] == '=');
}

int cfg_parse_args(struct nbv_config *c, struct cfg_cli *cli, int argc, char **argv, char *err,
		   size_t err_len)
{
	if (!c || !cli || argc < 0 || (argc > 0 && !argv))
		return NBV_EINVAL;
	memset(cli, 0, sizeof *cli);
	int rc = cfg_defaults(c);
	if (rc != NBV_OK) {
		errf(err, err_len, "internal error: bad default in the parameter table");
		return rc;
	}
	/* Pass 1: --help and --config, so that flags override the file in any order. */
	const char *config_path = NULL;
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i];
		if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
			cli->help = true;
			return NBV_OK;
		}
		if (strcmp(a, "--help-markdown") == 0) {
			cli->help_markdown = true;
			return NBV_OK;
		}
		if (is_flag(a, "config")) {
			if (a[8] == '=') {
				config_path = a + 9;
			} else if (i + 1 < argc) {
				config_path = argv[++i];
			} else {
				errf(err, err_len, "option --config: missing value");
				return NBV_EPARSE;
			}
			if (!config_path[0]) {
				errf(err, err_len, "option --config: missing value");
				return NBV_EPARSE;
			}
		}
	}
	if (config_path) {
		rc = cfg_load_file(c, config_path, err, err_len);
		if (rc != NBV_OK)
			return rc;
	}
	/* Pass 2: every other flag. */
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i];
		if (is_flag(a, "config")) {
			if (a[8] != '=')
				i++;
			continue;
		}
		if (strcmp(a, "--overwrite") == 0) {
			cli->overwrite = true;
			continue;
		}
		if (strcmp(a, "--print-config") == 0 || strcmp(a, "--print_config") == 0) {
			cli->print_config = true;
			continue;
		}
		if (is_flag(a, "resume")) { /* firmware/checkpoint.h: not a file key */
			const char *dir = a[8] == '=' ? a + 9 : i + 1 < argc ? argv[++i] : "";
			size_t dn = strlen(dir);
			if (dn == 0 || dn >= sizeof cli->resume) {
				errf(err, err_len, "option --resume: %s",
				     dn ? "directory name too long" : "missing value");
				return NBV_EPARSE;
			}
			memcpy(cli->resume, dir, dn + 1);
			continue;
		}
		if (strcmp(a, "-q") == 0) {
			c->quiet = true;
			c->from[row_of(cfg_find("quiet"))] = CFG_FROM_FLAG;
			continue;
		}
		if (strncmp(a, "--", 2) != 0 || a[2] == '\0') {
			errf(err, err_len, "unexpected argument '%s' (options start with --)", a);
			return NBV_EPARSE;
		}
		char name[CFG_LINE_MAX];
		const char *eq = strchr(a + 2, '=');
		size_t nn = eq ? (size_t)(eq - (a + 2)) : strlen(a + 2);
		if (nn >= sizeof name)
			nn = sizeof name - 1;
		memcpy(name, a + 2, nn);
		name[nn] = '\0';
		char where[CFG_LINE_MAX + 16];
		snprintf(where, sizeof where, "option --%s", name);
		const struct cfg_entry *e = cfg_find(name);
		if (!e) {
			errf(err, err_len, "%s: unknown option (see nbvmap explore --help)", where);
			return NBV_ENOENT;
		}
		const char *val;
		if (eq) {
			val = eq + 1;
		} else if (e->type == CFG_BOOL &&
			   (i + 1 >= argc || !parse_bool(argv[i + 1], &(bool){false}))) {
			val = "true"; /* a lone boolean flag */
		} else if (i + 1 < argc) {
			val = argv[++i];
		} else {
			errf(err, err_len, "%s: missing value for %s", where, e->name);
			return NBV_EPARSE;
		}
		rc = cfg_set(c, name, val, where, CFG_FROM_FLAG, 0, err, err_len);
		if (rc != NBV_OK)
			return rc;
	}
	return cfg_validate(c, err, err_len);
}

/* "robot.conf:12", "option --name" or "default" for the row's origin. */
static void origin_text(const struct nbv_config *c, const char *name, char *out, size_t out_len)
{
	const struct cfg_entry *e = cfg_find(name);
	size_t row = e ? row_of(e) : 0;
	switch (e ? c->from[row] : CFG_FROM_DEFAULT) {
	case CFG_FROM_FILE: snprintf(out, out_len, "%s:%u", c->file, (unsigned)c->line[row]); break;
	case CFG_FROM_FLAG: snprintf(out, out_len, "option --%s", name); break;
	default: snprintf(out, out_len, "configuration"); break;
	}
}

/* The later-set of two rows (a flag beats a file line beats a default). */
static const char *blame(const struct nbv_config *c, const char *a, const char *b)
{
	const struct cfg_entry *ea = cfg_find(a), *eb = cfg_find(b);
	if (!ea || !eb)
		return a;
	uint8_t fa = c->from[row_of(ea)], fb = c->from[row_of(eb)];
	if (fa != fb)
		return fa > fb ? a : b;
	return c->line[row_of(ea)] >= c->line[row_of(eb)] ? a : b;
}

int cfg_validate(const struct nbv_config *c, char *err, size_t err_len)
{
	if (!c)
		return NBV_EINVAL;
	char where[CFG_STR_MAX + 32];
	const char *k;

	static const long bauds[] = {9600, 19200, 38400, 500000};
	bool baud_ok = false;
	for (size_t i = 0; i < sizeof bauds / sizeof bauds[0]; i++)
		baud_ok = baud_ok || c->lms_baud == bauds[i];
	if (!baud_ok) {
		origin_text(c, "lms_baud", where, sizeof where);
		errf(err, err_len, "%s: lms_baud = %ld is not one of 9600, 19200, 38400, 500000",
		     where, c->lms_baud);
		return NBV_EINVAL;
	}
	if (c->lms_fov_deg != 100 && c->lms_fov_deg != 180) {
		origin_text(c, "lms_fov_deg", where, sizeof where);
		errf(err, err_len, "%s: lms_fov_deg = %ld is not 100 or 180", where,
		     c->lms_fov_deg);
		return NBV_EINVAL;
	}
	if (c->lms_res_deg != 1.0 && c->lms_res_deg != 0.5 && c->lms_res_deg != 0.25) {
		origin_text(c, "lms_res_deg", where, sizeof where);
		errf(err, err_len, "%s: lms_res_deg must be 1, 0.5 or 0.25", where);
		return NBV_EINVAL;
	}
	if (c->lms_res_deg == 0.25 && c->lms_fov_deg != 100) {
		k = blame(c, "lms_res_deg", "lms_fov_deg");
		origin_text(c, k, where, sizeof where);
		errf(err, err_len, "%s: lms_res_deg = 0.25 needs lms_fov_deg = 100 (401 beams max)",
		     where);
		return NBV_EINVAL;
	}
	double unit_max_m = c->lms_unit == NBV_UNIT_MM ? 8.183 : 81.83;
	if (c->r_max_m > unit_max_m) {
		k = blame(c, "r_max_m", "lms_unit");
		origin_text(c, k, where, sizeof where);
		errf(err, err_len, "%s: r_max_m = %g exceeds the LMS range %g m in unit %s", where,
		     c->r_max_m, unit_max_m, c->lms_unit == NBV_UNIT_MM ? "mm" : "cm");
		return NBV_EINVAL;
	}
	if (c->sigma_min_m > c->sigma_m) {
		k = blame(c, "sigma_min_m", "sigma_m");
		origin_text(c, k, where, sizeof where);
		errf(err, err_len, "%s: sigma_min_m = %g must not exceed sigma_m = %g", where,
		     c->sigma_min_m, c->sigma_m);
		return NBV_EINVAL;
	}
	/* Candidates lie at r_max/4 .. r_max/2: a robot wider than that can never move. */
	if (c->robot_radius_m + c->margin_m >= c->r_max_m / 4.0) {
		k = blame(c, "robot_radius_m", "r_max_m");
		origin_text(c, k, where, sizeof where);
		errf(err, err_len,
		     "%s: robot_radius_m + margin_m = %g must be below r_max_m/4 = %g", where,
		     c->robot_radius_m + c->margin_m, c->r_max_m / 4.0);
		return NBV_EINVAL;
	}
	if (c->can_sign_left == 0 || c->can_sign_right == 0) {
		k = c->can_sign_left == 0 ? "can_sign_left" : "can_sign_right";
		origin_text(c, k, where, sizeof where);
		errf(err, err_len, "%s: %s must be +1 or -1", where, k);
		return NBV_EINVAL;
	}
	if (c->can_controller_node == c->can_left_node ||
	    c->can_controller_node == c->can_right_node) {
		k = blame(c, "can_controller_node",
			  c->can_controller_node == c->can_left_node ? "can_left_node"
								     : "can_right_node");
		origin_text(c, k, where, sizeof where);
		errf(err, err_len, "%s: can_controller_node = %ld is a drive's node id", where,
		     c->can_controller_node);
		return NBV_EINVAL;
	}
	if (c->can_left_node == c->can_right_node) {
		k = blame(c, "can_left_node", "can_right_node");
		origin_text(c, k, where, sizeof where);
		errf(err, err_len, "%s: can_left_node and can_right_node must differ (both %ld)",
		     where, c->can_left_node);
		return NBV_EINVAL;
	}
	bool real_lms = c->lms[0] != '\0', real_can = c->can[0] != '\0';
	if (real_lms != real_can) {
		k = real_lms ? "lms" : "can";
		origin_text(c, k, where, sizeof where);
		errf(err, err_len,
		     "%s: set both lms and can (real robot) or neither (simulator): the simulated "
		     "scanner needs the simulated base",
		     where);
		return NBV_EINVAL;
	}
	if (!real_lms && c->world[0] == '\0') {
		origin_text(c, "world", where, sizeof where);
		errf(err, err_len, "%s: world is empty (a NAME or FILE is needed without lms/can)",
		     where);
		return NBV_EINVAL;
	}
	if (c->out[0] == '\0') {
		origin_text(c, "out", where, sizeof where);
		errf(err, err_len, "%s: out is empty (an output directory is needed)", where);
		return NBV_EINVAL;
	}
	double x, y, h;
	if (c->start[0] && !cfg_start_pose(c, &x, &y, &h)) {
		origin_text(c, "start", where, sizeof where);
		errf(err, err_len, "%s: start = '%s' is not 'x_m y_m heading_deg'", where,
		     c->start);
		return NBV_EINVAL;
	}
	/* The table's ranges lie inside the mapper's; this catches any drift between them. */
	struct mapper_params prm;
	return cfg_mapper_params(c, &prm, err, err_len);
}

bool cfg_start_pose(const struct nbv_config *c, double *x_m, double *y_m, double *heading_rad)
{
	if (!c || !c->start[0])
		return false;
	char buf[CFG_STR_MAX];
	memcpy(buf, c->start, sizeof buf);
	double v[3];
	int n = 0;
	char *save = NULL;
	for (char *tok = strtok_r(buf, " \t,", &save); tok; tok = strtok_r(NULL, " \t,", &save)) {
		if (n >= 3 || !parse_double(tok, &v[n]))
			return false;
		n++;
	}
	if (n != 3)
		return false;
	if (x_m)
		*x_m = v[0];
	if (y_m)
		*y_m = v[1];
	if (heading_rad)
		*heading_rad = geom_angle_norm(geom_deg2rad(v[2]));
	return true;
}

void cfg_format_value(const struct nbv_config *c, const struct cfg_entry *e, char *out,
		      size_t out_len)
{
	const char *field = (const char *)c + e->offset;
	switch (e->type) {
	case CFG_DOUBLE: {
		double v;
		memcpy(&v, field, sizeof v);
		fmt_double(v, out, out_len);
		break;
	}
	case CFG_INT: {
		long v;
		memcpy(&v, field, sizeof v);
		snprintf(out, out_len, "%ld", v);
		break;
	}
	case CFG_U64: {
		uint64_t v;
		memcpy(&v, field, sizeof v);
		snprintf(out, out_len, "%llu", (unsigned long long)v);
		break;
	}
	case CFG_BOOL: {
		bool v;
		memcpy(&v, field, sizeof v);
		snprintf(out, out_len, "%s", v ? "true" : "false");
		break;
	}
	case CFG_STRING: snprintf(out, out_len, "%s", field); break;
	case CFG_ENUM: {
		int v;
		memcpy(&v, field, sizeof v);
		snprintf(out, out_len, "%s", e->choices[v]);
		break;
	}
	default: snprintf(out, out_len, "?"); break;
	}
}

static void range_text(const struct cfg_entry *e, char *out, size_t out_len)
{
	char lo[32], hi[32], list[128];
	switch (e->type) {
	case CFG_DOUBLE:
	case CFG_INT:
		fmt_double(e->min, lo, sizeof lo);
		fmt_double(e->max, hi, sizeof hi);
		snprintf(out, out_len, "[%s, %s]%s%s", lo, hi, e->unit[0] ? " " : "", e->unit);
		break;
	case CFG_ENUM:
		choices_text(e, list, sizeof list);
		snprintf(out, out_len, "one of: %s", list);
		break;
	case CFG_BOOL: snprintf(out, out_len, "true or false"); break;
	case CFG_U64: snprintf(out, out_len, "0 to 2^64-1"); break;
	default: snprintf(out, out_len, "text"); break;
	}
}

/* Rows whose 0 means "derived": where the mapper's value lives (for print-config). */
static const struct {
	const char *name;
	size_t offset; /* in struct mapper_params */
	bool is_unsigned;
} derived_rows[] = {
	{"d_fuse_m", offsetof(struct mapper_params, d_fuse_m), false},
	{"noecho_free_m", offsetof(struct mapper_params, noecho_free_m), false},
	{"icp_d_max_m", offsetof(struct mapper_params, icp.d_max_m), false},
	{"icp_d_min_m", offsetof(struct mapper_params, icp.d_min_m), false},
	{"icp_shrink_k", offsetof(struct mapper_params, icp.shrink_k), false},
	{"icp_max_iter", offsetof(struct mapper_params, icp.max_iter), true},
	{"icp_eps_xy_m", offsetof(struct mapper_params, icp.eps_xy_m), false},
	{"icp_eps_theta_rad", offsetof(struct mapper_params, icp.eps_theta_rad), false},
	{"icp_min_pairs", offsetof(struct mapper_params, icp.min_pairs), true},
	{"icp_max_corr_xy_m", offsetof(struct mapper_params, icp.max_corr_xy_m), false},
	{"icp_max_corr_theta_rad", offsetof(struct mapper_params, icp.max_corr_theta_rad), false},
	{"icp_degen_min", offsetof(struct mapper_params, icp.degen_min), false},
	{"icp_normal_radius_m", offsetof(struct mapper_params, icp.normal_radius_m), false},
	{"icp_jump_m", offsetof(struct mapper_params, icp.jump_m), false},
};

/* The value the mapper will use for row e when it is a derived row; false otherwise. */
static bool effective_text(const struct mapper_params *prm, const struct cfg_entry *e, char *out,
			   size_t len)
{
	for (size_t i = 0; i < sizeof derived_rows / sizeof derived_rows[0]; i++) {
		if (strcmp(derived_rows[i].name, e->name) != 0)
			continue;
		const char *field = (const char *)prm + derived_rows[i].offset;
		if (derived_rows[i].is_unsigned) {
			unsigned u;
			memcpy(&u, field, sizeof u);
			snprintf(out, len, "%u", u);
		} else {
			double d;
			memcpy(&d, field, sizeof d);
			fmt_double(d, out, len);
		}
		return true;
	}
	return false;
}

int cfg_print(const struct nbv_config *c, FILE *fp)
{
	if (!c || !fp)
		return NBV_EINVAL;
	struct mapper_params prm;
	bool have_prm = cfg_mapper_params(c, &prm, NULL, 0) == NBV_OK;
	fprintf(fp, "# nbvmap explore configuration (nbvmap explore --print-config)\n");
	for (size_t s = 0; s < N_SECTIONS; s++) {
		fprintf(fp, "\n[%s]\n", section_names[s]);
		for (size_t i = 0; i < cfg_table_len; i++) {
			const struct cfg_entry *e = &cfg_table[i];
			if (strcmp(e->section, section_names[s]) != 0)
				continue;
			char val[CFG_STR_MAX], range[160];
			cfg_format_value(c, e, val, sizeof val);
			range_text(e, range, sizeof range);
			char eff[48];
			bool derived = have_prm && strcmp(val, "0") == 0 &&
				       effective_text(&prm, e, eff, sizeof eff);
			fprintf(fp, "# %s; %s%s%s\n%s =%s%s\n", e->help, range,
				derived ? "; now " : "", derived ? eff : "", e->name,
				val[0] ? " " : "", val);
		}
	}
	return ferror(fp) ? NBV_EIO : NBV_OK;
}

void cfg_print_help(FILE *fp)
{
	static struct nbv_config defaults;
	struct mapper_params prm;
	bool have_prm = cfg_defaults(&defaults) == NBV_OK &&
			cfg_mapper_params(&defaults, &prm, NULL, 0) == NBV_OK;
	fprintf(fp, "usage: nbvmap explore [--config FILE] [--print-config] [--OPTION VALUE ...]\n"
		    "\n"
		    "Runs the mapping mission: on the in-process simulator (default, world\n"
		    "'office'), or on the robot when lms and can are set. Options override the\n"
		    "configuration file; every option is also a key of the file (same name).\n"
		    "\n"
		    "  --config FILE      read parameters from FILE (INI style, see README)\n"
		    "  --print-config     print the effective configuration and exit\n"
		    "  --resume DIR       continue the mission in DIR from its checkpoint (its\n"
		    "                     configuration is reused; implies --out DIR); with\n"
		    "                     state_dir set, --resume last: the newest unfinished\n"
		    "  --overwrite        replace the mission already in --out (else refused)\n"
		    "  --help-markdown    these options as markdown tables (for the README)\n"
		    "  -q                 same as --quiet\n"
		    "  -h, --help         this text\n");
	for (size_t s = 0; s < N_SECTIONS; s++) {
		fprintf(fp, "\n[%s]\n", section_names[s]);
		for (size_t i = 0; i < cfg_table_len; i++) {
			const struct cfg_entry *e = &cfg_table[i];
			if (strcmp(e->section, section_names[s]) != 0)
				continue;
			char range[160], arg[48], def[CFG_STR_MAX + 8];
			range_text(e, range, sizeof range);
			if (e->type == CFG_STRING || e->type == CFG_BOOL || e->type == CFG_U64)
				range[0] = '\0'; /* the help line says what the text is */
			snprintf(def, sizeof def, "%s%s%s", e->def[0] ? e->def : "\"\"",
				 (e->type == CFG_DOUBLE || e->type == CFG_INT) && e->unit[0] ? " "
											     : "",
				 (e->type == CFG_DOUBLE || e->type == CFG_INT) ? e->unit : "");
			switch (e->type) {
			case CFG_BOOL: snprintf(arg, sizeof arg, "--%s", e->name); break;
			case CFG_STRING: snprintf(arg, sizeof arg, "--%s TEXT", e->name); break;
			case CFG_ENUM: snprintf(arg, sizeof arg, "--%s NAME", e->name); break;
			default: snprintf(arg, sizeof arg, "--%s N", e->name); break;
			}
			char eff[48];
			bool derived = have_prm && strcmp(e->def, "0") == 0 &&
				       effective_text(&prm, e, eff, sizeof eff);
			fprintf(fp, "  %-24s %s\n  %-24s default %s%s%s%s%s%s\n", arg, e->help, "",
				def, derived ? " (= " : "", derived ? eff : "", derived ? ")" : "",
				range[0] ? "; " : "", range);
		}
	}
	fprintf(fp, "\nexit codes: 0 done, 2 usage/configuration, 3 device failure, 4 aborted "
		    "for safety, 1 output or internal error\n");
}

void cfg_print_markdown(FILE *fp)
{
	static struct nbv_config defaults;
	struct mapper_params prm;
	bool have_prm = cfg_defaults(&defaults) == NBV_OK &&
			cfg_mapper_params(&defaults, &prm, NULL, 0) == NBV_OK;
	for (size_t s = 0; s < N_SECTIONS; s++) {
		fprintf(fp,
			"%s#### `[%s]`\n\n| option | default | range | unit | meaning |\n"
			"|---|---|---|---|---|\n",
			s ? "\n" : "", section_names[s]);
		for (size_t i = 0; i < cfg_table_len; i++) {
			const struct cfg_entry *e = &cfg_table[i];
			if (strcmp(e->section, section_names[s]) != 0)
				continue;
			char range[160], eff[48], lo[32], hi[32];
			if (e->type == CFG_DOUBLE || e->type == CFG_INT) {
				fmt_double(e->min, lo, sizeof lo);
				fmt_double(e->max, hi, sizeof hi);
				snprintf(range, sizeof range, "%s .. %s", lo, hi);
			} else if (e->type == CFG_ENUM) {
				choices_text(e, range, sizeof range);
			} else if (e->type == CFG_BOOL) {
				snprintf(range, sizeof range, "true, false");
			} else if (e->type == CFG_U64) {
				snprintf(range, sizeof range, "0 .. 2^64-1");
			} else {
				snprintf(range, sizeof range, "text");
			}
			bool derived = have_prm && strcmp(e->def, "0") == 0 &&
				       effective_text(&prm, e, eff, sizeof eff);
			/* '|' would end a table cell: escape it */
			char help[256];
			size_t k = 0;
			for (const char *p = e->help; *p && k + 3 < sizeof help; p++) {
				if (*p == '|')
					help[k++] = '\\';
				help[k++] = *p;
			}
			help[k] = '\0';
			fprintf(fp, "| `--%s` | `%s`%s%s%s | %s | %s | %s |\n", e->name,
				e->def[0] ? e->def : "\"\"", derived ? " (= " : "",
				derived ? eff : "", derived ? ")" : "", range, e->unit, help);
		}
	}
}

double cfg_d_fuse_m(const struct nbv_config *c)
{
	return c->d_fuse_m > 0 ? c->d_fuse_m : c->r_max_m / 100.0;
}

int cfg_mapper_params(const struct nbv_config *c, struct mapper_params *p, char *err,
		      size_t err_len)
{
	if (!c || !p)
		return NBV_EINVAL;
	mapper_params_default(p);
	p->r_max_m = c->r_max_m;
	p->sigma_m = c->sigma_m;
	p->sigma_min_m = c->sigma_min_m;
	p->d_fuse_m = cfg_d_fuse_m(c);
	p->pmap_cell_m = c->pmap_cell_m;
	p->raster_cell_m = c->raster_cell_m;
	p->noecho_free_m = fmin(c->noecho_free_m, c->r_max_m);
	p->icp_enable = c->icp;
	p->strategy = (enum explore_strategy)c->strategy;
	p->generator = (enum explore_generator)c->generator;
	p->k_circle = (uint32_t)c->k_circle;
	p->k_rim = (uint32_t)c->k_rim;
	p->p_m = c->map_length_p_m;
	p->k_theta_radpm = c->k_theta_radpm;
	p->k_xy_mpm = c->k_xy_mpm;
	p->v0_theta_rad = c->v0_theta_rad;
	p->v0_xy_m = c->v0_xy_m;
	p->lambda_perm = c->gb_lambda_perm;
	p->j_a_max_m = c->j_a_max_m;
	p->gain_min_nats = c->gain_min_nats;
	p->gb_area_min_m2 = c->gb_area_min_m2;
	p->view_rays = (uint32_t)c->view_rays;
	p->n_model = (enum explore_nmodel)c->n_model;
	p->chain_gap_m = c->chain_gap_m;
	p->robot_radius_m = c->robot_radius_m;
	p->margin_m = c->margin_m;
	p->free_halfwidth_m = c->free_halfwidth_m;
	p->motion = (enum mapper_motion_model)c->motion;
	p->plan_cell_m = c->plan_cell_m;
	p->plan_clear_weight = c->plan_clear_w;
	p->plan_clear_decay_m = c->plan_clear_dm;
	p->step_limit = (uint32_t)c->step_limit;
	p->seed = c->seed;
	p->fuse_passes = (unsigned)c->fuse_passes;
	p->chi2_max = c->chi2_max;
	p->odo_xy_mpm = c->odo_xy_mpm;
	p->odo_theta_radpm = c->odo_theta_radpm;
	p->odo_xy_mprad = c->odo_xy_mprad;
	p->odo_theta_radprad = c->odo_theta_radprad;
	p->corr_init = c->corr_init;
	p->corr_check = c->corr_check;
	p->corr_spread = c->corr_spread;
	p->loop_enable = c->loop;
	p->loop_min_hops = (uint32_t)c->loop_min_hops;
	p->loop_inject = (uint32_t)c->loop_inject;
	/* ICP: the defaults for this r_max and sigma, then every value the file sets. */
	icp_params_default(&p->icp, c->r_max_m, c->sigma_m);
	p->icp.metric = (enum icp_metric)c->icp_metric;
	if (c->icp_d_max_m > 0)
		p->icp.d_max_m = c->icp_d_max_m;
	if (c->icp_d_min_m > 0)
		p->icp.d_min_m = c->icp_d_min_m;
	if (c->icp_shrink_k > 0)
		p->icp.shrink_k = c->icp_shrink_k;
	if (c->icp_max_iter > 0)
		p->icp.max_iter = (unsigned)c->icp_max_iter;
	if (c->icp_eps_xy_m > 0)
		p->icp.eps_xy_m = c->icp_eps_xy_m;
	if (c->icp_eps_theta_rad > 0)
		p->icp.eps_theta_rad = c->icp_eps_theta_rad;
	if (c->icp_min_pairs > 0)
		p->icp.min_pairs = (unsigned)c->icp_min_pairs;
	if (c->icp_max_corr_xy_m > 0)
		p->icp.max_corr_xy_m = c->icp_max_corr_xy_m;
	if (c->icp_max_corr_theta_rad > 0)
		p->icp.max_corr_theta_rad = c->icp_max_corr_theta_rad;
	if (c->icp_degen_min > 0)
		p->icp.degen_min = c->icp_degen_min;
	if (c->icp_normal_radius_m > 0)
		p->icp.normal_radius_m = c->icp_normal_radius_m;
	if (c->icp_jump_m > 0)
		p->icp.jump_m = c->icp_jump_m;
	p->icp.corner_lines = c->icp_corner_lines;
	const char *bad = NULL;
	if (mapper_params_check(p, &bad) != NBV_OK) {
		errf(err, err_len, "configuration: the mapper rejects its parameter '%s'",
		     bad ? bad : "?");
		return NBV_EINVAL;
	}
	return NBV_OK;
}

/* troff text: backslashes doubled, '-' as \-, a leading '.' or '\'' made literal. */
static void man_text(FILE *fp, const char *s)
{
	if (s[0] == '.' || s[0] == '\'')
		fputs("\\&", fp);
	for (const char *p = s; *p; p++) {
		if (*p == '\\')
			fputs("\\\\", fp);
		else if (*p == '-')
			fputs("\\-", fp);
		else
			fputc(*p, fp);
	}
}

void cfg_print_man_options(FILE *fp)
{
	for (size_t s = 0; s < N_SECTIONS; s++) {
		fprintf(fp, ".SS [%s]\n", section_names[s]);
		for (size_t i = 0; i < cfg_table_len; i++) {
			const struct cfg_entry *e = &cfg_table[i];
			if (strcmp(e->section, section_names[s]) != 0)
				continue;
			char range[160];
			range_text(e, range, sizeof range);
			fputs(".TP\n.B \\-\\-", fp);
			man_text(fp, e->name);
			fputs(e->type == CFG_BOOL     ? "\n"
			      : e->type == CFG_STRING ? " \\fITEXT\\fR\n"
			      : e->type == CFG_ENUM   ? " \\fINAME\\fR\n"
						      : " \\fIN\\fR\n",
			      fp);
			man_text(fp, e->help);
			fputs(". Default ", fp);
			man_text(fp, e->def[0] ? e->def : "\"\"");
			if ((e->type == CFG_DOUBLE || e->type == CFG_INT) && e->unit[0]) {
				fputc(' ', fp);
				man_text(fp, e->unit);
			}
			if (range[0] && e->type != CFG_STRING && e->type != CFG_BOOL &&
			    e->type != CFG_U64) {
				fputs("; ", fp);
				man_text(fp, range);
			}
			fputs(".\n", fp);
		}
	}
}
