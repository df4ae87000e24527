// Linked into every executable of the ThreadSanitizer build (scripts/sanitize.sh tsan).
//
// clang 14's TSan runtime intercepts pthread_mutex_timedlock but not pthread_mutex_clocklock
// (glibc 2.30+), which libstdc++'s timed mutexes call for steady-clock deadlines. Fast DDS takes
// its recursive_timed_mutexes that way (try_lock_until(steady_clock)), so TSan missed those locks
// and then reported their unlocks as "unlock of an unlocked mutex" and built lock-order cycles
// from the wrong lock sets, a few hundred reports per test run, none of them real.
// This definition interposes glibc's for the whole process and forwards to the intercepted
// pthread_mutex_timedlock with the deadline moved to CLOCK_REALTIME, so TSan sees every lock.
// (The deadline drifts if the wall clock jumps meanwhile: harmless in a test run.)
#define _GNU_SOURCE
#include <errno.h>
#include <pthread.h>
#include <time.h>

int pthread_mutex_clocklock(pthread_mutex_t* mutex, clockid_t clock, const struct timespec* abstime) {
  if (clock != CLOCK_REALTIME && clock != CLOCK_MONOTONIC) return EINVAL;
  if (clock == CLOCK_REALTIME) return pthread_mutex_timedlock(mutex, abstime);
  struct timespec now_mono, now_real, deadline;
  clock_gettime(CLOCK_MONOTONIC, &now_mono);
  clock_gettime(CLOCK_REALTIME, &now_real);
  long long left_ns = (long long)(abstime->tv_sec - now_mono.tv_sec) * 1000000000LL + (abstime->tv_nsec - now_mono.tv_nsec);
  if (left_ns < 0) left_ns = 0;
  long long at_ns = (long long)now_real.tv_sec * 1000000000LL + now_real.tv_nsec + left_ns;
  deadline.tv_sec = (time_t)(at_ns / 1000000000LL);
  deadline.tv_nsec = (long)(at_ns % 1000000000LL);
  return pthread_mutex_timedlock(mutex, &deadline);
}
