/*
 * lk_repr.h - Python's repr(float) in C, shared by the FMI framework and both model cores,
 * so that every message of a native FMU prints a number as the library (Python) does.
 */
#ifndef LK_REPR_H
#define LK_REPR_H

#include <stddef.h>

/* enough for any repr: "-2.2250738585072014e-308" is 24 characters */
#define LK_REPR_MAX 32

/**
 * Python's repr(float): the shortest digit string that reads back to v, fixed
 * notation when the decimal exponent e (v = d.ddd * 10^e) lies in [-4, 16), else
 * d.ddde+XX; "nan", "inf", "-inf", "-0.0". Written to buf (size bytes); returns buf.
 */
char *lk_shortest_repr(char *buf, size_t size, double v);

/* repr(v) in a buffer that lives until the end of the enclosing block (a C99 compound
   literal): for a printf argument, e.g. printf("dt = %s s", LK_REPR(dt)) */
#define LK_REPR(v) lk_shortest_repr((char[LK_REPR_MAX]){0}, LK_REPR_MAX, (v))

#endif
