/* Emulator thread scheduling (see sim/emu_thread.h). */
#define _GNU_SOURCE
#include "sim/emu_thread.h"

#include <pthread.h>
#include <sched.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

void emu_thread_boost(void)
{
	struct sched_param sp;
	memset(&sp, 0, sizeof sp);
	sp.sched_priority = EMU_THREAD_RT_PRIO;
	if (pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) == 0)
		return;
	/* On Linux the nice value is per thread: PRIO_PROCESS with a thread id. */
	(void)setpriority(PRIO_PROCESS, (id_t)syscall(SYS_gettid), EMU_THREAD_NICE);
}
