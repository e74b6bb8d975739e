/*
 * Scheduling of the emulators' threads (LMS, CiA 402 drives with their slcan adapter).
 * They stand for hardware, which has its own CPU and is not scheduled by the host: on a
 * loaded machine a starved emulator thread would be a device that pauses mid-telegram
 * or skips its heartbeat, which no real device does. So each emulator thread asks for
 * SCHED_FIFO at EMU_THREAD_RT_PRIO, above the robot's own real-time threads
 * (firmware/deploy/robot.conf: cycle 80, scanner reader 70), where that is permitted
 * (root, CAP_SYS_NICE or RLIMIT_RTPRIO); otherwise for a larger CFS share (nice
 * EMU_THREAD_NICE); otherwise it runs as it is (the old behaviour of a plain thread).
 *
 * Every emulator loop blocks in poll or sleeps each turn (also on a hung-up pty, which
 * polls readable at once), so a SCHED_FIFO emulator cannot spin; the kernel's
 * real-time throttling (sched_rt_runtime_us, 95 % by default) bounds it besides.
 */
#ifndef NBV_EMU_THREAD_H
#define NBV_EMU_THREAD_H

#define EMU_THREAD_RT_PRIO 85
#define EMU_THREAD_NICE    (-10)

/* Call at the start of an emulator thread. */
void emu_thread_boost(void);

#endif
