/* sanitizer_probe: built once with -fsanitize=undefined and once with
 * -fsanitize=address by measure.sh to see which sanitizers run under
 * user-mode-linux. With UBSan it must print "runtime error: signed integer
 * overflow" and exit 0; with ASan it must report a heap-buffer-overflow (exit 1
 * from ASan), or ASan fails to start. */
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>

int main(int argc, char** argv) {
  (void)argv;
  volatile int big = INT_MAX;
  int sum = big + argc; /* signed overflow: UBSan reports it */
  char* volatile p = calloc(8, 1);
  volatile int i = 8 + argc - 1;
  int x = 0;
#ifdef __SANITIZE_ADDRESS__
  x = p[i]; /* heap-buffer-overflow read: ASan reports it */
#endif
  printf("sanitizer_probe: ran to the end (%d %d)\n", sum, x);
  free(p);
  return 0;
}
