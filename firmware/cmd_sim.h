/*
 * `nbvmap sim`: the wire-level simulator (sim/wire.h) as a program, so that `nbvmap
 * explore --lms PTY --can slcan:PTY` (or any other client) runs unchanged against a
 * simulated world.
 *
 *   nbvmap sim [--world NAME|FILE] [explore options] [--duration S] [--lms-speedup X]
 *              [--lms-baud B] [--no-power-on]
 *
 * The world, its start, the seed, the LMS noise ([sim] sim_sigma_m, sim_dropout), the
 * odometry error ([sim] sim_odom_*), the range cap used for coverage (r_max_m) and the
 * drive layout ([can] node ids, wheel radius, track) are the explore configuration's
 * keys and flags (--config FILE too), so one file describes both sides.
 *
 * Output: one line per device on stdout, machine-readable, then nothing until the end:
 *     lms /dev/pts/5
 *     can slcan:/dev/pts/6
 * It runs until SIGINT/SIGTERM, end of file on stdin (a parent closing the pipe), or
 * --duration S seconds (then stdin is not watched). At the end one line of ground truth
 * goes to stderr (true pose, coverage of the scans at rest, collisions).
 */
#ifndef NBV_CMD_SIM_H
#define NBV_CMD_SIM_H

/* argv[0] is "sim". Returns an enum nbv_exit code. */
int cmd_sim(int argc, char **argv);

#endif
