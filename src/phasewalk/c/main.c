/* main.c — run phasewalk's control tick on recorded states and time it (pw_tick.h).
 *
 * Usage: ./pw_tick_demo STATES [ROUNDS]
 *   STATES  a file of phasewalk.tickgen.write_states: "n", the gains line (kp[9] kd[9] reg),
 *           then per tick "stance q[12] v[12] p[9] dp[9] ddp[9] support"
 *   ROUNDS  timing rounds over all states (default 20)
 * Prints one line per tick: "tick <i> stance <s> status <c> tau <6> tau_ankle <3> force <3>"
 * (%.17g), then "timing ticks <n> median_us <m> p99_us <p> q1_us <a> q3_us <b>". Exit code: 0, or the first
 * tick's nonzero status, or 64 for a bad file. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "pw_tick.h"

static int cmp(const void* a, const void* b) {
  const double x = *(const double*)a, y = *(const double*)b;
  return (x > y) - (x < y);
}

static double now_us(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return 1e6 * (double)t.tv_sec + 1e-3 * (double)t.tv_nsec;
}

static int read_doubles(FILE* f, double* x, int n) {
  for (int i = 0; i < n; ++i)
    if (fscanf(f, "%lf", &x[i]) != 1) return 0;
  return 1;
}

int main(int argc, char** argv) {
  if (argc < 2) {
    fprintf(stderr, "usage: %s STATES [ROUNDS]\n", argv[0]);
    return 64;
  }
  const int rounds = argc > 2 ? atoi(argv[2]) : 20;
  FILE* f = fopen(argv[1], "r");
  int n = 0;
  if (!f || fscanf(f, "%d", &n) != 1 || n <= 0) {
    fprintf(stderr, "%s: cannot read the state count\n", argv[1]);
    return 64;
  }
  pw_tick_input base;
  double gains[19];
  if (!read_doubles(f, gains, 19)) return 64;
  for (int i = 0; i < 9; ++i) {
    base.kp[i] = gains[i];
    base.kd[i] = gains[9 + i];
  }
  base.reg = gains[18];
  pw_tick_input* in = malloc((size_t)n * sizeof(*in));
  int* stance = malloc((size_t)n * sizeof(int));
  for (int k = 0; k < n; ++k) {
    double s, row[52];
    if (!read_doubles(f, &s, 1) || !read_doubles(f, row, 52)) {
      fprintf(stderr, "%s: tick %d is incomplete\n", argv[1], k);
      return 64;
    }
    in[k] = base;
    stance[k] = (int)s;
    for (int i = 0; i < 12; ++i) { in[k].q[i] = row[i]; in[k].v[i] = row[12 + i]; }
    for (int i = 0; i < 9; ++i) {
      in[k].p[i] = row[24 + i]; in[k].dp[i] = row[33 + i]; in[k].ddp[i] = row[42 + i];
    }
    in[k].support = row[51];
  }
  fclose(f);
  static pw_tick_work work;
  pw_tick_output out;
  int first_bad = 0;
  for (int k = 0; k < n; ++k) {
    const int rc = pw_tick(stance[k], &in[k], &out, &work);
    if (rc && !first_bad) first_bad = rc;
    printf("tick %d stance %d status %d tau", k, stance[k], rc);
    for (int i = 0; i < 6; ++i) printf(" %.17g", out.tau[i]);
    printf(" tau_ankle");
    for (int i = 0; i < 3; ++i) printf(" %.17g", out.tau_ankle[i]);
    printf(" force");
    for (int i = 0; i < 3; ++i) printf(" %.17g", out.force[i]);
    printf("\n");
  }
  const int total = n * rounds;
  double* t = malloc((size_t)total * sizeof(double));
  for (int r = 0; r < rounds; ++r)
    for (int k = 0; k < n; ++k) {
      const double t0 = now_us();
      pw_tick(stance[k], &in[k], &out, &work);
      t[r * n + k] = now_us() - t0;
    }
  qsort(t, (size_t)total, sizeof(double), cmp);
  printf("timing ticks %d median_us %.3f p99_us %.3f q1_us %.3f q3_us %.3f\n", total,
         t[total / 2], t[(int)(0.99 * (total - 1))], t[total / 4], t[(3 * total) / 4]);
  free(t); free(in); free(stance);
  return first_bad;
}
