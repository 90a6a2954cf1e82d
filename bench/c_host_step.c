/*
 * bench/c_host_step.c - the cost of one communication step of an FMU in a minimal C host:
 * fmi2SetReal of all its Real inputs in one call, fmi2DoStep, fmi2GetReal of its Real
 * outputs in one call, as a fixed-step master drives it. Driven by bench/c_host_step.py,
 * which extracts the FMU and passes the value references.
 *
 *   c_host_step LIB IDENT GUID RESOURCE_URI STEPS ROUNDS DT NIN VR_IN... NOUT VR_OUT...
 *
 * Prints "median_us min_us" over ROUNDS rounds of STEPS steps (the inputs held at their
 * start values, read once with fmi2GetReal after initialisation). With the environment
 * variable C_HOST_SET_ONLY=1 a step is the fmi2SetReal of the inputs alone (the input path).
 */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_clock.h"

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st,
                   fmi2String cat, fmi2String msg, ...)
{
    (void)env; (void)name; (void)cat;
    if (st > fmi2Warning)
        fprintf(stderr, "FMU: %s\n", msg);
}

#define SYM(T, name) T name = (T)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); return 2; }

int main(int argc, char **argv)
{
    void *lib;
    long steps, rounds, r, k;
    double dt, *rt, *in, *out, t = 0.0;
    size_t nin, nout, i;
    fmi2ValueReference *vin, *vout;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    int a = 9, set_only;
    if (argc < 10) { fprintf(stderr, "usage: see the file\n"); return 2; }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    steps = atol(argv[5]); rounds = atol(argv[6]); dt = atof(argv[7]);
    nin = (size_t)atol(argv[8]);
    vin = malloc((nin + 1) * sizeof *vin); in = malloc((nin + 1) * sizeof *in);
    for (i = 0; i < nin; i++) vin[i] = (fmi2ValueReference)atol(argv[a++]);
    nout = (size_t)atol(argv[a++]);
    vout = malloc((nout + 1) * sizeof *vout); out = malloc((nout + 1) * sizeof *out);
    for (i = 0; i < nout; i++) vout[i] = (fmi2ValueReference)atol(argv[a++]);
    rt = malloc((size_t)rounds * sizeof *rt);
    set_only = getenv("C_HOST_SET_ONLY") && strcmp(getenv("C_HOST_SET_ONLY"), "1") == 0;
    {
        SYM(fmi2InstantiateTYPE *, fmi2Instantiate)
        SYM(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
        SYM(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
        SYM(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
        SYM(fmi2SetRealTYPE *, fmi2SetReal)
        SYM(fmi2GetRealTYPE *, fmi2GetReal)
        SYM(fmi2DoStepTYPE *, fmi2DoStep)
        SYM(fmi2FreeInstanceTYPE *, fmi2FreeInstance)
        c = fmi2Instantiate("bench", fmi2CoSimulation, argv[3], argv[4], &cb, fmi2False,
                            fmi2False);
        if (!c) return 3;
        if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning
            || fmi2EnterInitializationMode(c) > fmi2Warning
            || fmi2ExitInitializationMode(c) > fmi2Warning
            || (nin && fmi2GetReal(c, vin, nin, in) > fmi2Warning)) return 4;
        for (r = 0; r < rounds; r++) {
            double t0 = now();
            for (k = 0; set_only && k < steps; k++)
                if (fmi2SetReal(c, vin, nin, in) > fmi2Warning) return 5;
            for (k = 0; !set_only && k < steps; k++) {
                if ((nin && fmi2SetReal(c, vin, nin, in) > fmi2Warning)
                    || fmi2DoStep(c, t, dt, fmi2True) > fmi2Warning
                    || fmi2GetReal(c, vout, nout, out) > fmi2Warning) return 5;
                t += dt;
            }
            rt[r] = (now() - t0) * 1e6 / (double)steps;     /* us a step */
        }
        fmi2FreeInstance(c);
    }
    print_median_and_best(rt, rounds);
    return 0;
}
