/* C step time of the plant core on the test track (models 0 and 1): the figure of the report.
 * cc -std=c99 -O2 -ffp-contract=off -I plant_models/BicyclePlant/native -I fmu_src/common tests/native/bp_bench.c
 *    plant_models/BicyclePlant/native/bp_*.c -lm -o bp_bench
 * ./bp_bench plant_models/BicyclePlant/scenarios      (process CPU time: robust to a loaded machine) */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "bp_plant.h"
#include "bp_csv.h"
static double now(void){struct timespec t; clock_gettime(CLOCK_PROCESS_CPUTIME_ID,&t); return t.tv_sec+1e-9*t.tv_nsec;}
int main(int argc, char **argv){
    static double buf[3*BP_TABLE_MAX], c0[BP_TABLE_MAX], c1[BP_TABLE_MAX], c2[BP_TABLE_MAX];
    const char *dir = argv[1]; char path[512], why[256]; bp_csv_info info; int i, model;
    (void)argc;
    for (model = 0; model < 2; model++) {
        bp_params *p = malloc(sizeof *p); bp_model *m = malloc(sizeof *m); bp_state *st = malloc(sizeof *st); bp_outputs out;
        double t0, t1;
        bp_params_default(p);
        bp_params_set(p, "model", model, why, sizeof why); bp_params_set(p, "road_type", 2, why, sizeof why);
        bp_params_set(p, "road_length", 1006, why, sizeof why);
        bp_params_set(p, "noise_ey", 0.02, why, sizeof why); bp_params_set(p, "dropout", 0.15, why, sizeof why);
        bp_params_set(p, "latency", 0.08, why, sizeof why); bp_params_set(p, "seed", 7, why, sizeof why);
        snprintf(path, sizeof path, "%s/test_track_road.csv", dir);
        if (bp_csv_read(path, 2, buf, BP_TABLE_MAX, &info, why, sizeof why)) { puts(why); return 1; }
        for (i = 0; i < info.nrows; i++) { c0[i] = buf[2*i]; c1[i] = buf[2*i+1]; }
        bp_params_set_table(p, BP_TABLE_ROAD, c0, c1, NULL, info.nrows, 0, why, sizeof why);
        snprintf(path, sizeof path, "%s/test_track_speed.csv", dir);
        bp_csv_read(path, 2, buf, BP_TABLE_MAX, &info, why, sizeof why);
        for (i = 0; i < info.nrows; i++) { c0[i] = buf[2*i]; c1[i] = buf[2*i+1]; }
        bp_params_set_table(p, BP_TABLE_SPEED, c0, c1, NULL, info.nrows, 1, why, sizeof why);
        snprintf(path, sizeof path, "%s/test_track_outages.csv", dir);
        bp_csv_read(path, 3, buf, BP_TABLE_MAX, &info, why, sizeof why);
        for (i = 0; i < info.nrows; i++) { c0[i] = buf[3*i]; c1[i] = buf[3*i+1]; c2[i] = buf[3*i+2]; }
        bp_params_set_table(p, BP_TABLE_OUTAGES, c0, c1, c2, info.nrows, 0, why, sizeof why);
        t0 = now();
        if (bp_setup(m, st, &out, p, why, sizeof why)) { puts(why); return 1; }
        t1 = now();
        printf("model %d: setup (road grid of %d points) %.2f ms; ", model, m->road.grid_n + 1, (t1 - t0) * 1e3);
        t0 = now();
        for (i = 0; i < 1750; i++) bp_do_step(m, st, 0.001, 1, &out, NULL, NULL);
        t1 = now();
        printf("bp_do_step %.2f us per step over 1750 steps (test track, noise, latency, dropout, outages)\n", (t1 - t0) / 1750 * 1e6);
        free(p); free(m); free(st);
    }
    printf("sizeof bp_params %zu, bp_model %zu, bp_state %zu, bp_outputs %zu bytes\n", bp_sizeof_params(), bp_sizeof_model(), bp_sizeof_state(), bp_sizeof_outputs());
    return 0;
}
