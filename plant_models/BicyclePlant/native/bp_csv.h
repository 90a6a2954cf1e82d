/*
 * A small strict CSV reader for the plant's tables (road: s, curvature; speed: t or s, vx;
 * outages: s_start, s_end, quality), the C twin of lanekeep.fmi.plant_slave.read_table.
 *
 * Accepted: lines ending in "\n" or "\r\n" (the last may lack it), at most BP_CSV_LINE_MAX - 1
 * characters each; "#" starts a comment to the end of the line; blank lines are skipped;
 * an optional header on line 1 (if any of its fields is not a number: lanekeep's
 * read_table looks for it there only) of exactly `ncols` names; then at least one data row
 * of exactly `ncols` decimal numbers
 * (digits, sign, ".", exponent; spaces and tabs around a field), all finite.
 * Refused with the line number and the reason: a NUL byte, an over-long line, a wrong field
 * count, an empty or non-numeric field, a non-finite number, more rows than the caller's
 * capacity, no data. The text is never read past `len`; nothing allocates.
 */
#ifndef BP_CSV_H
#define BP_CSV_H

#include <stddef.h>

#define BP_CSV_LINE_MAX 1024
#define BP_CSV_MAX_COLS 8
#define BP_CSV_NAME_MAX 32

#define BP_CSV_OK 0
#define BP_CSV_EARG 1       /* a NULL pointer or a bad ncols / capacity */
#define BP_CSV_EFORMAT 2    /* the text is not such a table (why says where and why) */
#define BP_CSV_ECAP 3       /* more rows than max_rows */
#define BP_CSV_EIO 4        /* the file cannot be opened or read */
#define BP_CSV_ENOTREG 5    /* not a regular file (a FIFO, a directory, a device) */

typedef struct {
    int nrows;                                      /* data rows read */
    int has_header;
    char header[BP_CSV_MAX_COLS][BP_CSV_NAME_MAX];  /* the header's names, trimmed */
} bp_csv_info;

/* Parse text[0 .. len-1] into out[row * ncols + col] (capacity max_rows rows). */
int bp_csv_parse(const char *text, size_t len, int ncols, double *out, int max_rows,
                 bp_csv_info *info, char *why, size_t nwhy);
/* The same for a file; only a regular file is opened (never blocks on a FIFO). */
int bp_csv_read(const char *path, int ncols, double *out, int max_rows, bp_csv_info *info,
                char *why, size_t nwhy);

/* BP_CSV_OK if `path` is a regular file that opens for reading, else why (not opened
   for longer than the check; a FIFO, a directory or a device is BP_CSV_ENOTREG). */
int bp_csv_check_file(const char *path, char *why, size_t nwhy);

#endif
