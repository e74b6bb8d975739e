/*
 * `nbvmap base`: the CAN base on its own.
 *   nbvmap base status [--can SPEC] [--record FILE]
 *   nbvmap base drive  [--can SPEC] [--v MPS] [--omega RADPS] [--duration S] [--record FILE]
 *   nbvmap base replay (--candump FILE | --can SPEC) [--out FILE] [--strict]
 * SPEC: socketcan:IFACE | slcan:DEV[@BITRATE] | candump:FILE | candump-strict:FILE.
 */
#ifndef NBV_CMD_BASE_H
#define NBV_CMD_BASE_H

/* argv[0] is "base". Returns an enum nbv_exit code. */
int cmd_base(int argc, char **argv);

#endif
