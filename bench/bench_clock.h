/*
 * bench/bench_clock.h - what the C benchmarks share: a monotonic clock in seconds, a
 * comparison of doubles for qsort (medians over repetitions) and the hosts' report.
 */
#ifndef BENCH_CLOCK_H
#define BENCH_CLOCK_H

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The C hosts' one output line: the median and the best of ``rounds`` times (sorts them). */
static void print_median_and_best(double *rt, long rounds)
{
    qsort(rt, (size_t)rounds, sizeof *rt, cmp);
    printf("%.4f %.4f\n", rt[rounds / 2], rt[0]);
}

#endif
