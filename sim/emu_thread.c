/* Emulator thread scheduling (see sim/emu_thread.h). */
#define _GNU_SOURCE
#include "sim/emu_thread.h"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

void emu_thread_boost(void)
{
	/* On Linux the nice value is per thread: PRIO_PROCESS with a thread id. */
	(void)setpriority(PRIO_PROCESS, (id_t)syscall(SYS_gettid), EMU_THREAD_NICE);
}
