/*
 * nbvmap lms: the LMS 2xx tools (SPEC 5).
 *   nbvmap lms decode [--mode HEX] [FILE|-]       hex capture -> telegrams, CRC verdicts
 *   nbvmap lms probe  --dev PATH                  find the device's rate, read its type
 *   nbvmap lms info   --dev PATH [--baud N] ...   bring up, print the configuration
 *   nbvmap lms stream --dev PATH [--baud N] ...   bring up, print one line per scan
 *   nbvmap lms emulate [--world FILE] ...         serve an emulated LMS on a new pty
 */
#ifndef NBV_CMD_LMS_H
#define NBV_CMD_LMS_H

#include <stdint.h>
#include <stdio.h>

/* The subcommand (argv[0] = "lms"). Returns an enum nbv_exit code. */
int cmd_lms(int argc, char **argv);

/*
 * Decode a hex capture from in, writing one line per telegram to out. meas_mode is the
 * config D used for B0 values. Returns NBV_OK, or NBV_EPARSE after printing the line
 * and column of a bad token to err.
 */
int cmd_lms_decode_stream(FILE *in, FILE *out, FILE *err, uint8_t meas_mode);

#endif
