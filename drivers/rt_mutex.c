/* Priority-inheritance mutexes (see drivers/rt_mutex.h). */
#include "drivers/rt_mutex.h"

#include <unistd.h>

int rt_mutex_init(pthread_mutex_t *m)
{
	pthread_mutexattr_t a;
	int rc = pthread_mutexattr_init(&a);
	if (rc)
		return rc;
#if defined(_POSIX_THREAD_PRIO_INHERIT) && _POSIX_THREAD_PRIO_INHERIT > 0
	(void)pthread_mutexattr_setprotocol(&a, PTHREAD_PRIO_INHERIT);
#endif
	rc = pthread_mutex_init(m, &a);
	pthread_mutexattr_destroy(&a);
	return rc;
}
