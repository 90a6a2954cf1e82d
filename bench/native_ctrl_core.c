/*
 * bench/native_ctrl_core.c - wall time of the native controller core: one full
 * initialisation (checks + the 87-speed gain table of the default Setup) and one step.
 *
 *   D=fmu_src/LaneKeepingController/native
 *   cc -O2 -std=c99 -D_POSIX_C_SOURCE=199309L -I$D -Ifmu_src/common bench/native_ctrl_core.c \
 *      $D/lk_*.c -lm \
 *      -o /tmp/lk_bench && nice -n 10 /tmp/lk_bench
 *
 * Prints the median and the minimum over repetitions (the machine is shared).
 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "bench_clock.h"
#include "lk_controller.h"

static lk_controller ctrl;   /* ~230 kB: static, not on the stack */

static double steps(int n, int vary_speed)
{
    lk_inputs in;
    lk_outputs out;
    double cp[LK_N_MAX + 1], t0;
    int k, j;
    for (j = 0; j <= LK_N_MAX; ++j) cp[j] = 0.005;
    in.has_left = in.has_right = 1;
    in.left.ey = 1.7; in.left.ephi = 0.01; in.left.c = 0.005; in.left.dc = 0.0;
    in.left.quality = 1.0; in.left.range = 40.0;
    in.right = in.left;
    in.right.ey = -1.9;
    in.c_preview = cp;
    in.n_preview = LK_N_MAX + 1;
    in.yaw_rate = 0.1;
    in.vy = 0.0;
    t0 = now();
    for (k = 0; k < n; ++k) {
        in.vx = vary_speed ? 20.0 + 1e-3 * (k % 1000) : 20.0;
        lk_controller_step(&ctrl, &in, &out, NULL, NULL);
    }
    return (now() - t0) / n;
}

int main(void)
{
    lk_setup s;
    lk_tuning t;
    char err[512];
    double ti[15], ts[9], tv[9];
    int i;
    lk_setup_defaults(&s);
    lk_tuning_defaults(&t);
    for (i = 0; i < 15; ++i) {
        double t0 = now();
        if (lk_controller_init(&ctrl, &s, &t, err, sizeof err)) {
            fprintf(stderr, "%s\n", err);
            return 1;
        }
        ti[i] = now() - t0;
    }
    for (i = 0; i < 9; ++i) {
        ts[i] = steps(20000, 0);
        tv[i] = steps(20000, 1);
    }
    qsort(ti, 15, sizeof(double), cmp);
    qsort(ts, 9, sizeof(double), cmp);
    qsort(tv, 9, sizeof(double), cmp);
    printf("init (checks + %d-speed gain table, N = %d): median %.2f ms, min %.2f ms\n",
           ctrl.table.n_speeds, t.N, ti[7] * 1e3, ti[0] * 1e3);
    printf("step, constant speed: median %.3f us, min %.3f us\n", ts[4] * 1e6, ts[0] * 1e6);
    printf("step, speed changing every step (gains re-interpolated): median %.3f us, "
           "min %.3f us\n", tv[4] * 1e6, tv[0] * 1e6);
    return 0;
}
