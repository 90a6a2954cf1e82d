/*
 * lk_util.h - text formatting shared by the controller core: Python's float repr
 * and format specs, and the library's range-check messages (lanekeep.errors).
 */
#ifndef LK_UTIL_H
#define LK_UTIL_H

#include <stddef.h>

/** Message callback: level 0 info, 1 warning, 2 error. */
typedef void (*lk_log_fn)(void *env, int level, const char *msg);

/**
 * Python's repr(float): the shortest digit string that reads back to v, fixed
 * notation when the decimal exponent e (v = d.ddd * 10^e) lies in [-4, 16), else
 * d.ddde+XX; "nan", "inf", "-inf", "-0.0". Returns buf.
 */
char *lk_repr(char *buf, size_t size, double v);
/** Python's format(v, "g") (the C %g, with "nan"/"inf" spelt as Python does). */
char *lk_fmt_g(char *buf, size_t size, double v);
/** Python's format(v, ".Nf") for N = prec. */
char *lk_fmt_f(char *buf, size_t size, int prec, double v);

/**
 * lanekeep.errors.check_range: returns 0 if v is finite and inside the interval,
 * else LK_ERANGE and "<name> must lie in <interval>, got <repr(v)>" in err.
 * has_low/has_high = 0 mean an unbounded side.
 */
int lk_check_range(const char *name, double v, int has_low, double low, int has_high,
                   double high, int low_open, int high_open, char *err, size_t errlen);
/** lanekeep.errors.check_int: "<name> must be an integer in [low, high], got v". */
int lk_check_int(const char *name, long v, long low, int has_high, long high, char *err,
                 size_t errlen);
/** Bounded string copy (always terminated when size > 0). */
void lk_copy_text(char *dst, size_t size, const char *src);

#endif
