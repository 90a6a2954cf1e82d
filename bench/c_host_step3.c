/*
 * bench/c_host_step3.c - bench/c_host_step.c for an FMI 3.0 co-simulation FMU: all its
 * Float64 inputs set in one fmi3SetFloat64 (arrays included: nValues counts their
 * elements), fmi3DoStep, its Float64 outputs got in one fmi3GetFloat64. Driven by
 * bench/c_host_step.py.
 *
 *   c_host_step3 LIB TOKEN RESOURCE_PATH STEPS ROUNDS DT NVR_IN NVAL_IN VR_IN...
 *                NVR_OUT NVAL_OUT VR_OUT...
 *
 * Prints "median_us min_us" over ROUNDS rounds of STEPS steps (the inputs held at their
 * start values, read once after initialisation). C_HOST_SET_ONLY=1: the set alone.
 */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_clock.h"

#include "fmi3Functions.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status st, fmi3String cat, fmi3String msg)
{
    (void)env; (void)cat;
    if (st > fmi3Warning)
        fprintf(stderr, "FMU: %s\n", msg);
}

static fmi3ValueReference *read_vrs(char **argv, int *a, size_t *nvr, size_t *nval)
{
    size_t i;
    fmi3ValueReference *vr;
    *nvr = (size_t)atol(argv[(*a)++]);
    *nval = (size_t)atol(argv[(*a)++]);
    vr = malloc((*nvr + 1) * sizeof *vr);
    for (i = 0; i < *nvr; i++)
        vr[i] = (fmi3ValueReference)atol(argv[(*a)++]);
    return vr;
}

#define SYM(T, name) T name = (T)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); return 2; }

int main(int argc, char **argv)
{
    void *lib;
    long steps, rounds, r, k;
    double dt, *rt, *in, *out, t = 0.0;
    size_t nvr_in, nin, nvr_out, nout;
    fmi3ValueReference *vin, *vout;
    fmi3Instance c;
    fmi3Boolean event, stop, early;
    fmi3Float64 last;
    int a = 7, set_only;
    if (argc < 10) { fprintf(stderr, "usage: see the file\n"); return 2; }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    steps = atol(argv[4]); rounds = atol(argv[5]); dt = atof(argv[6]);
    vin = read_vrs(argv, &a, &nvr_in, &nin);
    vout = read_vrs(argv, &a, &nvr_out, &nout);
    in = malloc((nin + 1) * sizeof *in); out = malloc((nout + 1) * sizeof *out);
    rt = malloc((size_t)rounds * sizeof *rt);
    set_only = getenv("C_HOST_SET_ONLY") && strcmp(getenv("C_HOST_SET_ONLY"), "1") == 0;
    {
        SYM(fmi3InstantiateCoSimulationTYPE *, fmi3InstantiateCoSimulation)
        SYM(fmi3EnterInitializationModeTYPE *, fmi3EnterInitializationMode)
        SYM(fmi3ExitInitializationModeTYPE *, fmi3ExitInitializationMode)
        SYM(fmi3SetFloat64TYPE *, fmi3SetFloat64)
        SYM(fmi3GetFloat64TYPE *, fmi3GetFloat64)
        SYM(fmi3DoStepTYPE *, fmi3DoStep)
        SYM(fmi3FreeInstanceTYPE *, fmi3FreeInstance)
        c = fmi3InstantiateCoSimulation("bench", argv[2], argv[3], fmi3False, fmi3False,
                                        fmi3False, fmi3False, NULL, 0, NULL, logger, NULL);
        if (!c) return 3;
        if (fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) > fmi3Warning
            || fmi3ExitInitializationMode(c) > fmi3Warning
            || (nvr_in && fmi3GetFloat64(c, vin, nvr_in, in, nin) > fmi3Warning)) return 4;
        for (r = 0; r < rounds; r++) {
            double t0 = now();
            for (k = 0; set_only && k < steps; k++)
                if (fmi3SetFloat64(c, vin, nvr_in, in, nin) > fmi3Warning) return 5;
            for (k = 0; !set_only && k < steps; k++) {
                if ((nvr_in && fmi3SetFloat64(c, vin, nvr_in, in, nin) > fmi3Warning)
                    || fmi3DoStep(c, t, dt, fmi3True, &event, &stop, &early, &last)
                       > fmi3Warning
                    || fmi3GetFloat64(c, vout, nvr_out, out, nout) > fmi3Warning) return 5;
                t += dt;
            }
            rt[r] = (now() - t0) * 1e6 / (double)steps;     /* us a step */
        }
        fmi3FreeInstance(c);
    }
    print_median_and_best(rt, rounds);
    return 0;
}
