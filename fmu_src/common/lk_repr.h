/*
 * lk_repr.h - Python's repr(float) in C, shared by the FMI framework and both model cores,
 * so that every message of a native FMU prints a number as the library (Python) does; and
 * the message of lanekeep.errors.check_range, which both cores' range checks give.
 *
 * Header only: every function is static inline, so each compilation unit has its own copy
 * and the file adds no external name (two FMUs' sources link into one library).
 */
#ifndef LK_REPR_H
#define LK_REPR_H

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* enough for any repr: "-2.2250738585072014e-308" is 24 characters */
#define LK_REPR_MAX 32

/*
 * lk_shortest_repr (below): Python's repr(float), the shortest digit string that reads back
 * to v, fixed notation when the decimal exponent e (v = d.ddd * 10^e) lies in [-4, 16),
 * else d.ddde+XX; "nan", "inf", "-inf", "-0.0". Written to buf (size bytes); returns buf.
 */

/* repr(v) in a buffer that lives until the end of the enclosing block (a C99 compound
   literal): for a printf argument, e.g. printf("dt = %s s", LK_REPR(dt)) */
#define LK_REPR(v) lk_shortest_repr((char[LK_REPR_MAX]){0}, LK_REPR_MAX, (v))

static inline void copy_text(char *dst, size_t size, const char *src)
{
    snprintf(dst, size, "%s", src);
}

static inline int special(char *buf, size_t size, double v)
{
    if (isnan(v)) { copy_text(buf, size, "nan"); return 1; }
    if (isinf(v)) { copy_text(buf, size, v > 0 ? "inf" : "-inf"); return 1; }
    return 0;
}

/* "%.{p-1}e" text in tmp made one unit larger in its last digit, away from zero (a carry
 * past the first digit raises the exponent): the next candidate up. Returns 0 when tmp is not
 * such text. */
static inline int bump_last_digit(char *tmp, size_t size)
{
    char digits[24], *e = strchr(tmp, 'e');
    int nd = 0, k, exp10, neg = tmp[0] == '-';
    const char *p;
    if (e == NULL)
        return 0;
    for (p = tmp + neg; p < e; p++)
        if (*p >= '0' && *p <= '9' && nd < 20)
            digits[nd++] = *p;
    exp10 = atoi(e + 1);
    for (k = nd - 1; k >= 0 && digits[k] == '9'; k--)
        digits[k] = '0';
    if (k >= 0) {
        digits[k]++;
    } else {                                  /* 99..9 + 1 = 100..0: one more decade */
        digits[0] = '1';
        exp10++;
    }
    digits[nd] = '\0';
    snprintf(tmp, size, "%s%c%s%se%+03d", neg ? "-" : "", digits[0], nd > 1 ? "." : "",
             digits + 1, exp10);
    return 1;
}

/* The fewest significant digits p (1 ... 17) whose correctly rounded "%.{p-1}e" reads back as
 * v, written to tmp. Where v is not a power of two its rounding interval is symmetric, so when
 * p digits read back so do p + 1 and a binary search finds p (5 conversions, not up to 17);
 * at a power of two the interval below is half as wide: the digits are tried one by one, and
 * at each count the next decimal up as well (Python's repr takes it when the correctly rounded
 * one, below v, falls outside the narrow side: 2**-808 is 5.858190679279809e-244). */
static inline void shortest_e(double v, char *tmp, size_t size)
{
    int lo = 1, hi = 17, e2;
    if (fabs(frexp(v, &e2)) == 0.5) {
        for (; lo < 17; lo++) {
            snprintf(tmp, size, "%.*e", lo - 1, v);
            if (strtod(tmp, NULL) == v || (bump_last_digit(tmp, size) && strtod(tmp, NULL) == v))
                return;
        }
    } else {
        while (lo < hi) {
            int mid = (lo + hi) / 2;
            snprintf(tmp, size, "%.*e", mid - 1, v);
            if (strtod(tmp, NULL) == v)
                hi = mid;
            else
                lo = mid + 1;
        }
    }
    snprintf(tmp, size, "%.*e", lo - 1, v);
}

static inline char *lk_shortest_repr(char *buf, size_t size, double v)
{
    char tmp[40], digits[24], out[64];
    int exp10 = 0, nd = 0, decpt, pos = 0, i;
    const char *p;
    if (!buf || size == 0) return buf;
    if (special(buf, size, v)) return buf;
    if (v == 0.0) { copy_text(buf, size, signbit(v) ? "-0.0" : "0.0"); return buf; }
    shortest_e(v, tmp, sizeof tmp);          /* shortest correctly rounded digits */
    p = tmp;
    if (*p == '-') { out[pos++] = '-'; ++p; }
    for (; *p && *p != 'e'; ++p)
        if (*p >= '0' && *p <= '9') digits[nd++] = *p;
    if (*p == 'e') exp10 = atoi(p + 1);
    while (nd > 1 && digits[nd - 1] == '0') --nd;
    digits[nd] = '\0';
    decpt = exp10 + 1;                         /* v = 0.d1d2... * 10^decpt */
    if (decpt <= -4 || decpt > 16) {
        out[pos++] = digits[0];
        if (nd > 1) {
            out[pos++] = '.';
            for (i = 1; i < nd; ++i) out[pos++] = digits[i];
        }
        pos += snprintf(out + pos, sizeof out - (size_t)pos, "e%c%02d", exp10 < 0 ? '-' : '+',
                        exp10 < 0 ? -exp10 : exp10);
    } else if (decpt <= 0) {
        out[pos++] = '0';
        out[pos++] = '.';
        for (i = 0; i < -decpt; ++i) out[pos++] = '0';
        for (i = 0; i < nd; ++i) out[pos++] = digits[i];
    } else {
        for (i = 0; i < decpt; ++i) out[pos++] = i < nd ? digits[i] : '0';
        out[pos++] = '.';
        if (nd > decpt)
            for (i = decpt; i < nd; ++i) out[pos++] = digits[i];
        else
            out[pos++] = '0';
    }
    out[pos] = '\0';
    copy_text(buf, size, out);
    return buf;
}

/* A bound of check_range's interval: `none` for an unbounded side, else format(x, "g") as
 * Python spells it ("inf", "nan"). */
static inline void bound_text(char *buf, size_t size, int bounded, double x, const char *none)
{
    if (!bounded) copy_text(buf, size, none);
    else if (!special(buf, size, x)) snprintf(buf, size, "%g", x);
}

/* lanekeep.errors.check_range's message, "<name> must lie in [low, high], got <repr(v)>",
 * into out: an open or unbounded side in parentheses, an unbounded one spelt -inf / inf. */
static inline void lk_range_message(char *out, size_t size, const char *name, double v,
                                    int has_low, double low, int has_high, double high,
                                    int low_open, int high_open)
{
    char lo[32], hi[32], val[LK_REPR_MAX];
    bound_text(lo, sizeof lo, has_low, low, "-inf");
    bound_text(hi, sizeof hi, has_high, high, "inf");
    snprintf(out, size, "%s must lie in %c%s, %s%c, got %s", name,
             (low_open || !has_low) ? '(' : '[', lo, hi, (high_open || !has_high) ? ')' : ']',
             lk_shortest_repr(val, sizeof val, v));
}

#endif
