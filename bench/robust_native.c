/*
 * bench/robust_native.c - step cost of the native controller core, robust safeguard
 * (safeguard_mode 1, lk_robust.c) against the paper's barrier (Eq. 33-35), on a recorded
 * input sequence. Driven by bench/robust_native.py, which records the inputs from the
 * library's closed loop and compiles this file with the core:
 *
 *   robust_native INPUTS.bin PREVIEW(0|1) REPS
 *
 * INPUTS.bin: int32 n, then n records of 118 doubles (has_left, left[6], has_right,
 * right[6], vx, yaw_rate, vy, c_preview[101]). Prints, per mode, the median and minimum
 * over REPS passes of the time per step (each pass: lk_controller_reset, then every step)
 * and the number of steps the safeguard changed the command.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_clock.h"
#include "lk_controller.h"

#define REC 118

static lk_controller ctrl;        /* large: static, not on the stack */
static lk_robust_rows rows;

static void inputs_of(const double *r, lk_inputs *in)
{
    in->has_left = r[0] != 0.0;
    in->left.ey = r[1]; in->left.ephi = r[2]; in->left.c = r[3]; in->left.dc = r[4];
    in->left.quality = r[5]; in->left.range = r[6];
    in->has_right = r[7] != 0.0;
    in->right.ey = r[8]; in->right.ephi = r[9]; in->right.c = r[10]; in->right.dc = r[11];
    in->right.quality = r[12]; in->right.range = r[13];
    in->vx = r[14]; in->yaw_rate = r[15]; in->vy = r[16];
    in->c_preview = r + 17;
    in->n_preview = LK_N_MAX + 1;
}

int main(int argc, char **argv)
{
    FILE *f;
    int n, mode, preview, reps, k, rep;
    double *data, *times;
    char err[512];
    if (argc != 4) {
        fprintf(stderr, "usage: %s INPUTS.bin PREVIEW REPS\n", argv[0]);
        return 2;
    }
    preview = atoi(argv[2]);
    reps = atoi(argv[3]);
    f = fopen(argv[1], "rb");
    if (!f || fread(&n, sizeof n, 1, f) != 1 || n <= 0 || reps <= 0) return 2;
    data = malloc(sizeof(double) * (size_t)n * REC);
    times = malloc(sizeof(double) * (size_t)reps);
    if (!data || !times || fread(data, sizeof(double), (size_t)n * REC, f) != (size_t)n * REC)
        return 2;
    fclose(f);
    for (mode = 0; mode < 3; ++mode) {   /* paper, robust, measurement */
        lk_setup s;
        lk_tuning t;
        int active = 0;
        lk_setup_defaults(&s);
        lk_tuning_defaults(&t);
        s.safeguard_mode = mode;
        t.preview_enabled = preview;
        if (lk_controller_init(&ctrl, &s, &t, err, sizeof err)) {
            fprintf(stderr, "init: %s\n", err);
            return 1;
        }
        if (mode == LK_SAFEGUARD_ROBUST) {   /* the rows serve the measurement mode too */
            double t0 = now();
            if (lk_robust_prepare(&rows, &s.vehicle, s.dt, &s.robust, s.v_min, s.v_max, err,
                                  sizeof err)) {
                fprintf(stderr, "prepare: %s\n", err);
                return 1;
            }
            printf("prepare_ms=%.3f\n", 1e3 * (now() - t0));
        }
        for (rep = 0; rep < reps; ++rep) {
            lk_inputs in;
            lk_outputs out;
            double t0;
            lk_controller_reset(&ctrl);
            t0 = now();
            for (k = 0; k < n; ++k) {
                inputs_of(data + (size_t)k * REC, &in);
                if (lk_controller_step_rows(&ctrl, &rows, &in, &out, NULL, NULL)) return 1;
                if (rep == 0) active += out.barrier_active;
            }
            times[rep] = (now() - t0) / n;
        }
        qsort(times, (size_t)reps, sizeof *times, cmp);
        printf("%s median_us=%.3f min_us=%.3f active=%d steps=%d\n",
               mode == 2 ? "measurement" : (mode ? "robust" : "paper"), 1e6 * times[reps / 2], 1e6 * times[0], active, n);
    }
    free(data);
    free(times);
    return 0;
}
