/*
 * lk_util.c - see lk_util.h.
 */
#include "lk_util.h"
#include "lk_linalg.h"
#include "lk_repr.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void lk_copy_text(char *dst, size_t size, const char *src)
{
    size_t n;
    if (!dst || size == 0) return;
    if (!src) src = "";
    n = strlen(src);
    if (n >= size) n = size - 1;
    memcpy(dst, src, n);
    dst[n] = '\0';
}

char *lk_repr(char *buf, size_t size, double v)
{
    if (!buf || size == 0) return buf;
    return lk_shortest_repr(buf, size, v);
}

char *lk_fmt_g(char *buf, size_t size, double v)
{
    if (!buf || size == 0) return buf;
    if (!special(buf, size, v)) snprintf(buf, size, "%g", v);
    return buf;
}

char *lk_fmt_f(char *buf, size_t size, int prec, double v)
{
    if (!buf || size == 0) return buf;
    if (!special(buf, size, v)) snprintf(buf, size, "%.*f", prec, v);
    return buf;
}

int lk_check_range(const char *name, double v, int has_low, double low, int has_high,
                   double high, int low_open, int high_open, char *err, size_t errlen)
{
    char msg[256];
    int lo_ok = !has_low || (low_open ? v > low : v >= low);
    int hi_ok = !has_high || (high_open ? v < high : v <= high);
    if (!name) return LK_EARG;
    if (isfinite(v) && lo_ok && hi_ok) return LK_OK;
    lk_range_message(msg, sizeof msg, name, v, has_low, low, has_high, high, low_open,
                     high_open);                  /* lk_repr.h: the plant's message too */
    lk_copy_text(err, errlen, msg);
    return LK_ERANGE;
}

int lk_check_int(const char *name, long v, long low, int has_high, long high, char *err,
                 size_t errlen)
{
    char msg[160];
    if (!name) return LK_EARG;
    if (v >= low && (!has_high || v <= high)) return LK_OK;
    if (has_high)
        snprintf(msg, sizeof msg, "%s must be an integer in [%ld, %ld], got %ld", name, low,
                 high, v);
    else
        snprintf(msg, sizeof msg, "%s must be an integer in [%ld, inf], got %ld", name, low, v);
    lk_copy_text(err, errlen, msg);
    return LK_ERANGE;
}
