/* Shared helpers of the host benchmark tools (tools/bench): monotonic clock, CPU pinning,
 * sample statistics written as JSON. Host only (OS headers, malloc, stdio). */
#ifndef BENCH_UTIL_H
#define BENCH_UTIL_H
#define _GNU_SOURCE 1
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static inline uint64_t bench_now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000000u + (uint64_t)t.tv_nsec;
}

/* Pin the process to one CPU (cpu < 0: the last one allowed). Returns the CPU or -1. */
static inline int bench_pin(int cpu) {
    cpu_set_t set;
    int i, last = -1;
    if (sched_getaffinity(0, sizeof set, &set) != 0) return -1;
    for (i = 0; i < CPU_SETSIZE; i++) if (CPU_ISSET(i, &set)) last = i;
    if (cpu < 0) cpu = last;
    if (cpu < 0) return -1;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    return sched_setaffinity(0, sizeof set, &set) == 0 ? cpu : -1;
}

/* Growable sample vector of durations (ns). */
typedef struct { double *x; size_t n, cap; } bench_vec_t;

static inline void bench_push(bench_vec_t *v, double x) {
    if (v->n == v->cap) {
        v->cap = v->cap ? 2 * v->cap : 1024;
        v->x = (double *)realloc(v->x, v->cap * sizeof *v->x);
        if (!v->x) { fprintf(stderr, "out of memory\n"); exit(2); }
    }
    v->x[v->n++] = x;
}

static int bench_cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : (x > y ? 1 : 0);
}

/* Nearest-rank quantile of sorted data. */
static inline double bench_q(const double *s, size_t n, double q) {
    size_t k;
    if (n == 0) return 0.0;
    k = (size_t)(q * (double)n + 0.999999999);
    if (k < 1) k = 1;
    if (k > n) k = n;
    return s[k - 1];
}

/* {"n":..,"median_us":..,...} of durations in ns (sorts v). */
static inline void bench_stats_json(FILE *f, bench_vec_t *v) {
    double sum = 0.0;
    size_t i;
    qsort(v->x, v->n, sizeof *v->x, bench_cmp);
    for (i = 0; i < v->n; i++) sum += v->x[i];
    fprintf(f, "{\"n\": %zu", v->n);
    if (v->n) {
        fprintf(f, ", \"median_us\": %.4f, \"mean_us\": %.4f, \"min_us\": %.4f, \"p90_us\": %.4f,"
                " \"p99_us\": %.4f, \"p999_us\": %.4f, \"max_us\": %.4f",
                bench_q(v->x, v->n, 0.5) * 1e-3, sum / (double)v->n * 1e-3, v->x[0] * 1e-3,
                bench_q(v->x, v->n, 0.9) * 1e-3, bench_q(v->x, v->n, 0.99) * 1e-3,
                bench_q(v->x, v->n, 0.999) * 1e-3, v->x[v->n - 1] * 1e-3);
    }
    fprintf(f, "}");
}

/* Median overhead of one clock read (ns). */
static inline double bench_clock_overhead_ns(void) {
    double d[1001];
    int i;
    for (i = 0; i < 1001; i++) {
        uint64_t a = bench_now_ns(), b = bench_now_ns();
        d[i] = (double)(b - a);
    }
    qsort(d, 1001, sizeof d[0], bench_cmp);
    return d[500];
}

/* splitmix64, for reproducible random states without libc rand(). */
static inline uint64_t bench_rng_next(uint64_t *s) {
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}
static inline double bench_rng_uniform(uint64_t *s, double lo, double hi) {
    return lo + (hi - lo) * ((double)(bench_rng_next(s) >> 11) * (1.0 / 9007199254740992.0));
}
#endif
