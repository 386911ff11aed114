/* period_loop [PERIOD_US] [SECONDS]: a periodic loop as the box runs it
 * (clock_nanosleep CLOCK_MONOTONIC TIMER_ABSTIME), measuring wake-up latency
 * (actual wake-up minus the deadline) and missed periods. Defaults: 4000 us, 5 s.
 * Prints min/avg/max latency in us and the number of overruns (wake-ups later
 * than one full period). Tries SCHED_FIFO 80 and mlockall, reports if it cannot. */
#define _GNU_SOURCE
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <time.h>

static long long ns(const struct timespec* t) { return t->tv_sec * 1000000000LL + t->tv_nsec; }

int main(int argc, char** argv) {
  long period_us = argc > 1 ? atol(argv[1]) : 4000;
  double seconds = argc > 2 ? atof(argv[2]) : 5.0;
  struct sched_param sp = {.sched_priority = 80};
  int fifo = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
  int locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
  long cycles = (long)(seconds * 1e6 / period_us);
  long long period_ns = period_us * 1000LL, sum = 0, max = 0, min = -1;
  long overruns = 0;
  struct timespec next, woke;
  clock_gettime(CLOCK_MONOTONIC, &next);
  for (long i = 0; i < cycles; ++i) {
    long long d = ns(&next) + period_ns;
    next.tv_sec = d / 1000000000LL;
    next.tv_nsec = d % 1000000000LL;
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
    clock_gettime(CLOCK_MONOTONIC, &woke);
    long long lat = ns(&woke) - ns(&next);
    sum += lat;
    if (lat > max) max = lat;
    if (min < 0 || lat < min) min = lat;
    if (lat > period_ns) {
      ++overruns;
      next = woke; /* skip ahead rather than bursting to catch up */
    }
  }
  printf(
      "period_loop: period %ld us, %ld cycles, latency min %.0f avg %.0f max %.0f us, "
      "overruns %ld (SCHED_FIFO %s, mlockall %s)\n",
      period_us, cycles, min / 1e3, (double)sum / cycles / 1e3, max / 1e3, overruns, fifo ? "yes" : "no",
      locked ? "yes" : "no");
  return 0;
}
