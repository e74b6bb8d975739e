/*
 * Mutexes shared between real-time and normal threads (issue 12). The robot's safety
 * threads (the base's cycle thread, the scanner reader) run SCHED_FIFO and share locks
 * with the mission thread, which runs at normal priority beside everything else on the
 * machine; the emulators' SCHED_FIFO threads share theirs with the tests' threads. A
 * plain mutex held by a normal thread that the scheduler then preempts (a CPU hog,
 * other jobs) keeps the real-time thread waiting as long as that thread waits for the
 * CPU: a priority inversion, measured as a 198 ms scanner silence on a loaded machine.
 * With priority inheritance the holder runs at the waiter's priority until it unlocks.
 */
#ifndef NBV_RT_MUTEX_H
#define NBV_RT_MUTEX_H

#include <pthread.h>

/*
 * Initialise m with PTHREAD_PRIO_INHERIT (a plain mutex where the system has no
 * priority-inheritance mutexes). 0 or the pthread error, as pthread_mutex_init.
 */
int rt_mutex_init(pthread_mutex_t *m);

#endif
