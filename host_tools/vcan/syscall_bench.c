/* syscall_bench [N]: average cost of clock_gettime(CLOCK_MONOTONIC) (vDSO on a
 * normal x86-64 kernel, a real trap under user-mode-linux) and of getppid (always
 * a real system call), over N calls each (default 10000). */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

static double now_s(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + t.tv_nsec * 1e-9;
}

int main(int argc, char** argv) {
  long n = argc > 1 ? atol(argv[1]) : 10000;
  struct timespec t;
  double t0 = now_s();
  for (long i = 0; i < n; ++i) clock_gettime(CLOCK_MONOTONIC, &t);
  double t1 = now_s();
  for (long i = 0; i < n; ++i) syscall(SYS_getppid);
  double t2 = now_s();
  printf("syscall_bench: %ld calls: clock_gettime %.2f us/call, getppid %.2f us/call\n", n, (t1 - t0) / n * 1e6,
         (t2 - t1) / n * 1e6);
  return 0;
}
