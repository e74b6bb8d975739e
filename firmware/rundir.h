/*
 * Run directories: a mission's outputs are never overwritten by another mission.
 *
 * A directory "holds a mission" when it has run.jsonl, summary.json or a checkpoint.
 * `nbvmap explore` refuses such an --out (exit 2, with how to resume or choose another)
 * unless --resume or --overwrite is given. With the configuration key state_dir set (the
 * robot's configuration), every mission gets a new directory
 *
 *     STATE_DIR/YYYYmmddTHHMMSSZ      (UTC; "-2", "-3", ... if taken)
 *     STATE_DIR/latest -> YYYYmmddTHHMMSSZ   (symlink, replaced atomically)
 *
 * and `--resume last` finds the newest one that did not finish (no summary.json, or one
 * whose exit_code is not 0) and still has its checkpoint.
 */
#ifndef NBV_RUNDIR_H
#define NBV_RUNDIR_H

#include <stdbool.h>
#include <stddef.h>

#define RUNDIR_NAME_MAX 40u   /* "YYYYmmddTHHMMSSZ-NNN" + NUL, with room */
#define RUNDIR_SCAN_MAX 4096u /* entries of STATE_DIR looked at by rundir_last_unfinished */

/* True if dir holds a mission's outputs (see above); false if missing or empty of them. */
bool rundir_holds_mission(const char *dir);

/*
 * Create a new run directory under state_dir (created if missing) and point
 * state_dir/latest at it. out gets "state_dir/NAME". NBV_OK, or NBV_EIO / NBV_EINVAL
 * (path too long) with the reason in err.
 */
int rundir_new(const char *state_dir, char *out, size_t out_len, char *err, size_t err_len);

/*
 * The newest unfinished run directory under state_dir (with a checkpoint) into out.
 * NBV_OK, or NBV_ENOENT with the reason in err.
 */
int rundir_last_unfinished(const char *state_dir, char *out, size_t out_len, char *err,
			   size_t err_len);

#endif
