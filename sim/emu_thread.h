/*
 * Scheduling of the emulators' threads (LMS, CiA 402 drives with their slcan adapter).
 * They stand for hardware, which the host does not schedule: on a loaded machine a
 * starved emulator thread would be a device that pauses mid-telegram or skips its
 * heartbeat, which no real device does. So each emulator thread asks for a larger CFS
 * share (nice EMU_THREAD_NICE) where that is permitted (root or CAP_SYS_NICE), and
 * quietly runs as it is otherwise. Real-time policies are left to the robot's own
 * threads (firmware/hwdev.h).
 */
#ifndef NBV_EMU_THREAD_H
#define NBV_EMU_THREAD_H

#define EMU_THREAD_NICE (-10)

/* Call at the start of an emulator thread. */
void emu_thread_boost(void);

#endif
