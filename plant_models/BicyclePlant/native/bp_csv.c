/* Strict CSV reader (see bp_csv.h). */
#if !defined(_WIN32) && !defined(_POSIX_C_SOURCE)
#define _POSIX_C_SOURCE 200809L     /* open, fstat, fcntl, fdopen under -std=c99 */
#endif
#include "bp_csv.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#if !defined(_WIN32)
#include <fcntl.h>
#include <unistd.h>
#endif
#ifndef S_ISREG
#define S_ISREG(m) (((m) & S_IFMT) == S_IFREG)
#endif

typedef struct {
    int ncols, max_rows, lineno, seen_first;
    double *out;
    bp_csv_info *info;
    char *why;
    size_t nwhy;
} reader;

static int fail(reader *r, int code, const char *what)
{
    if (r->why != NULL && r->nwhy > 0) {
        snprintf(r->why, r->nwhy, "line %d: %s", r->lineno, what);
    }
    return code;
}

static int is_space(char c)
{
    return c == ' ' || c == '\t';
}

/* A decimal number filling field[0 .. n-1] (already trimmed), or -1. */
static int parse_number(const char *field, size_t n, double *v)
{
    char buf[64];
    char *end;
    size_t i;
    if (n == 0 || n >= sizeof buf) {
        return -1;
    }
    for (i = 0; i < n; i++) {
        char c = field[i];
        if (!((c >= '0' && c <= '9') || c == '+' || c == '-' || c == '.' || c == 'e'
              || c == 'E')) {
            return -1;
        }
    }
    memcpy(buf, field, n);
    buf[n] = '\0';
    errno = 0;
    *v = strtod(buf, &end);
    if (end != buf + n) {
        return -1;
    }
    return 0;
}

/* The length of line[0 .. n-1] before its comment ('#' to the end of the line). */
static size_t before_comment(const char *line, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++) {
        if (line[i] == '#') {
            return i;
        }
    }
    return n;
}

/* Whether line[0 .. n-1] holds only spaces and tabs. */
static int is_blank(const char *line, size_t n)
{
    size_t i;
    for (i = 0; i < n && is_space(line[i]); i++) {
    }
    return i == n;
}

/* Split line[0 .. n-1] at the commas into trimmed fields fs[k], fl[k] (the first ncols
 * kept) and return the count of fields. */
static int split_fields(const reader *r, const char *line, size_t n, const char **fs,
                        size_t *fl)
{
    size_t i, start = 0;
    int nf = 0;
    for (i = 0; i <= n; i++) {
        if (i == n || line[i] == ',') {
            size_t a = start, b = i;
            while (a < b && is_space(line[a])) {
                a++;
            }
            while (b > a && is_space(line[b - 1])) {
                b--;
            }
            if (nf == BP_CSV_MAX_COLS + 1 || nf > r->ncols) {
                nf++;
                start = i + 1;
                continue;
            }
            fs[nf] = line + a;
            fl[nf] = b - a;
            nf++;
            start = i + 1;
        }
    }
    return nf;
}

/* Whether every field is a decimal number (parsed into vals). */
static int all_numbers(const char *const *fs, const size_t *fl, int nf, double *vals)
{
    int k, all = 1;
    for (k = 0; k < nf; k++) {
        if (parse_number(fs[k], fl[k], &vals[k]) != 0) {
            all = 0;
        }
    }
    return all;
}

/* The header's names into info->header. */
static int take_header(reader *r, const char *const *fs, const size_t *fl, int nf)
{
    int k;
    char msg[160];
    for (k = 0; k < nf; k++) {
        if (fl[k] == 0 || fl[k] >= BP_CSV_NAME_MAX) {
            snprintf(msg, sizeof msg, "header field %d is empty or longer than %d "
                     "characters", k + 1, BP_CSV_NAME_MAX - 1);
            return fail(r, BP_CSV_EFORMAT, msg);
        }
        memcpy(r->info->header[k], fs[k], fl[k]);
        r->info->header[k][fl[k]] = '\0';
    }
    r->info->has_header = 1;
    return BP_CSV_OK;
}

/* The data row's values into vals: each field a finite decimal number. */
static int parse_row(reader *r, const char *const *fs, const size_t *fl, int nf, double *vals)
{
    int k;
    char msg[160];
    for (k = 0; k < nf; k++) {
        if (parse_number(fs[k], fl[k], &vals[k]) != 0) {
            char f[40];
            size_t m = fl[k] < sizeof f - 1 ? fl[k] : sizeof f - 1;
            memcpy(f, fs[k], m);
            f[m] = '\0';
            snprintf(msg, sizeof msg, "field %d '%s' is not a decimal number", k + 1, f);
            return fail(r, BP_CSV_EFORMAT, msg);
        }
        if (!isfinite(vals[k])) {
            snprintf(msg, sizeof msg, "field %d is not finite", k + 1);
            return fail(r, BP_CSV_EFORMAT, msg);
        }
    }
    return BP_CSV_OK;
}

/* Append the row vals to out, within max_rows. */
static int store_row(reader *r, const double *vals, int nf)
{
    int k;
    char msg[160];
    if (r->info->nrows >= r->max_rows) {
        snprintf(msg, sizeof msg, "more than %d data rows (the capacity of this build)",
                 r->max_rows);
        return fail(r, BP_CSV_ECAP, msg);
    }
    for (k = 0; k < nf; k++) {
        r->out[(size_t)r->info->nrows * (size_t)r->ncols + (size_t)k] = vals[k];
    }
    r->info->nrows++;
    return BP_CSV_OK;
}

/* One line (without its end of line), line[0 .. n-1]: blank or comment, the header (line 1
 * only, when not all numbers, as read_table) or a data row. */
static int take_line(reader *r, const char *line, size_t n)
{
    const char *fs[BP_CSV_MAX_COLS + 1];
    size_t fl[BP_CSV_MAX_COLS + 1];
    int nf, rc, numbers;
    double vals[BP_CSV_MAX_COLS];
    char msg[160];
    n = before_comment(line, n);
    if (is_blank(line, n)) {
        return BP_CSV_OK;
    }
    nf = split_fields(r, line, n, fs, fl);
    if (nf != r->ncols) {
        snprintf(msg, sizeof msg, "%d fields, expected %d", nf, r->ncols);
        return fail(r, BP_CSV_EFORMAT, msg);
    }
    numbers = all_numbers(fs, fl, nf, vals);
    if (!r->seen_first) {
        r->seen_first = 1;
        if (!numbers && r->lineno == 1) {
            return take_header(r, fs, fl, nf);
        }
    }
    rc = parse_row(r, fs, fl, nf, vals);
    if (rc != BP_CSV_OK) {
        return rc;
    }
    return store_row(r, vals, nf);
}

static int start(reader *r, int ncols, double *out, int max_rows, bp_csv_info *info, char *why,
                 size_t nwhy)
{
    r->why = why;
    r->nwhy = nwhy;
    r->lineno = 0;
    if (why != NULL && nwhy > 0) {
        why[0] = '\0';
    }
    if (out == NULL || info == NULL || ncols < 1 || ncols > BP_CSV_MAX_COLS || max_rows < 1) {
        if (why != NULL && nwhy > 0) {
            snprintf(why, nwhy, "bp_csv: NULL output or ncols/max_rows out of range");
        }
        return BP_CSV_EARG;
    }
    r->ncols = ncols;
    r->max_rows = max_rows;
    r->seen_first = 0;
    r->out = out;
    r->info = info;
    memset(info, 0, sizeof *info);
    return BP_CSV_OK;
}

static int finish(reader *r)
{
    if (r->info->nrows == 0) {
        if (r->why != NULL && r->nwhy > 0) {
            snprintf(r->why, r->nwhy, "no data rows (%d lines read)", r->lineno);
        }
        return BP_CSV_EFORMAT;
    }
    return BP_CSV_OK;
}

int bp_csv_parse(const char *text, size_t len, int ncols, double *out, int max_rows,
                 bp_csv_info *info, char *why, size_t nwhy)
{
    reader r;
    size_t pos = 0;
    int rc = start(&r, ncols, out, max_rows, info, why, nwhy);
    if (rc) {
        return rc;
    }
    if (text == NULL && len > 0) {
        return fail(&r, BP_CSV_EARG, "NULL text");
    }
    while (pos < len) {
        size_t end = pos, n;
        while (end < len && text[end] != '\n') {
            if (text[end] == '\0') {
                r.lineno++;
                return fail(&r, BP_CSV_EFORMAT, "NUL byte");
            }
            end++;
        }
        r.lineno++;
        n = end - pos;
        if (n > 0 && text[pos + n - 1] == '\r') {
            n--;
        }
        if (n >= BP_CSV_LINE_MAX) {
            return fail(&r, BP_CSV_EFORMAT, "line longer than BP_CSV_LINE_MAX - 1 characters");
        }
        rc = take_line(&r, text + pos, n);
        if (rc) {
            return rc;
        }
        pos = end < len ? end + 1 : end;
    }
    return finish(&r);
}

static int say_io(const char *path, const char *what, char *why, size_t nwhy, int code)
{
    if (why != NULL && nwhy > 0) {
        snprintf(why, nwhy, "cannot open %s: %s", path, what);
    }
    return code;
}

/* Opens `path` for reading only if it is a regular file, never blocking: on POSIX the
 * descriptor is opened O_NONBLOCK (a FIFO opens at once instead of waiting for a writer)
 * and checked with fstat on that descriptor, so nothing can replace the file between the
 * check and the read; Windows has no FIFO a relative resource path can name. */
static int open_regular(const char *path, FILE **f, char *why, size_t nwhy)
{
#if defined(_WIN32)
    struct stat st;
    if (stat(path, &st) != 0) {
        return say_io(path, strerror(errno), why, nwhy, BP_CSV_EIO);
    }
    if (!S_ISREG(st.st_mode)) {
        return say_io(path, "not a regular file", why, nwhy, BP_CSV_ENOTREG);
    }
    *f = fopen(path, "rb");
#else
    struct stat st;
    int flags, fd = open(path, O_RDONLY | O_NONBLOCK);
    if (fd < 0) {
        return say_io(path, strerror(errno), why, nwhy, BP_CSV_EIO);
    }
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        close(fd);
        return say_io(path, "not a regular file", why, nwhy, BP_CSV_ENOTREG);
    }
    flags = fcntl(fd, F_GETFL);
    if (flags != -1) {
        (void)fcntl(fd, F_SETFL, flags & ~O_NONBLOCK);
    }
    *f = fdopen(fd, "rb");
    if (*f == NULL) {
        close(fd);
    }
#endif
    if (*f == NULL) {
        return say_io(path, strerror(errno), why, nwhy, BP_CSV_EIO);
    }
    return BP_CSV_OK;
}

int bp_csv_check_file(const char *path, char *why, size_t nwhy)
{
    FILE *f = NULL;
    int rc;
    if (path == NULL) {
        return BP_CSV_EARG;
    }
    rc = open_regular(path, &f, why, nwhy);
    if (rc == BP_CSV_OK) {
        fclose(f);
    }
    return rc;
}

int bp_csv_read(const char *path, int ncols, double *out, int max_rows, bp_csv_info *info,
                char *why, size_t nwhy)
{
    reader r;
    FILE *f = NULL;
    char line[BP_CSV_LINE_MAX];
    size_t n = 0;
    int rc = start(&r, ncols, out, max_rows, info, why, nwhy), c, any = 0;
    if (rc) {
        return rc;
    }
    if (path == NULL) {
        return fail(&r, BP_CSV_EARG, "NULL path");
    }
    rc = open_regular(path, &f, why, nwhy);
    if (rc) {
        return rc;
    }
    for (;;) {
        c = getc(f);
        if (c == EOF || c == '\n') {
            if (c == EOF && !any) {
                break;
            }
            r.lineno++;
            if (n > 0 && line[n - 1] == '\r') {
                n--;
            }
            rc = take_line(&r, line, n);
            if (rc) {
                fclose(f);
                return rc;
            }
            n = 0;
            any = 0;
            if (c == EOF) {
                break;
            }
            continue;
        }
        any = 1;
        if (c == '\0') {
            r.lineno++;
            fclose(f);
            return fail(&r, BP_CSV_EFORMAT, "NUL byte");
        }
        if (n >= BP_CSV_LINE_MAX - 1) {
            r.lineno++;
            fclose(f);
            return fail(&r, BP_CSV_EFORMAT, "line longer than BP_CSV_LINE_MAX - 1 characters");
        }
        line[n++] = (char)c;
    }
    if (ferror(f)) {
        fclose(f);
        if (why != NULL && nwhy > 0) {
            snprintf(why, nwhy, "cannot read %s", path);
        }
        return BP_CSV_EIO;
    }
    fclose(f);
    return finish(&r);
}
