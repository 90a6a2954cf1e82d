/*
 * Minimal native FMI 2.0 co-simulation host (test of "loads outside Python").
 *
 * usage: fmi_host CONFIG STEPS DT
 * CONFIG lines:
 *   fmu <slot 0|1> <unzipped-dir> <modelIdentifier> <guid>
 *   link <from-slot> <from-vr> <to-slot> <to-vr>    (Real output -> Real input)
 *   record <slot> <vr> <name>                       (Real, printed per step)
 *   param <slot> <vr> <R|I> <value>                 (set in initialisation mode)
 * STEPS steps of DT (any step size; t_k = k * DT, not summed).
 * Per step k: links into slot 0 (the controller), step slot 0, links into slot 1
 * (the plant), print the records, step slot 1 (Gauss-Seidel, as lanekeep.cosim). Each FMU is
 * dlopen()ed with RTLD_NOW | RTLD_LOCAL; nothing is preloaded. A slot with no FMU is skipped
 * (one FMU alone: its records are printed after its step, or before it for slot 1).
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    void *lib;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_;
    fmi2GetRealTYPE *get;
    fmi2SetRealTYPE *set;
    fmi2SetIntegerTYPE *seti;
    fmi2DoStepTYPE *step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_;
} Fmu;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st,
                   fmi2String cat, fmi2String msg, ...)
{
    (void)env;
    va_list ap;
    va_start(ap, msg);
    fprintf(stderr, "[%s %d %s] ", name, (int)st, cat);
    vfprintf(stderr, msg, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

static void *sym(void *lib, const char *n)
{
    void *p = dlsym(lib, n);
    if (!p) { fprintf(stderr, "missing %s\n", n); exit(3); }
    return p;
}

int main(int argc, char **argv)
{
    if (argc != 4) { fprintf(stderr, "usage: fmi_host CONFIG STEPS DT\n"); return 2; }
    int steps = atoi(argv[2]);
    double dt = atof(argv[3]);
    FILE *cfg = fopen(argv[1], "r");
    if (!cfg) { perror("config"); return 2; }
    Fmu f[2];
    memset(f, 0, sizeof f);
    int link[256][4], nlink = 0, rec[64][2], nrec = 0;
    char recname[64][64];
    char kind[16];
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    while (fscanf(cfg, "%15s", kind) == 1) {
        if (!strcmp(kind, "fmu")) {
            int slot;
            char dir[4096], id[256], guid[256], path[8192], uri[8192];
            if (fscanf(cfg, "%d %4095s %255s %255s", &slot, dir, id, guid) != 4) return 2;
            snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
            Fmu *m = &f[slot];
            m->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
            if (!m->lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 3; }
            m->instantiate = sym(m->lib, "fmi2Instantiate");
            m->setup = sym(m->lib, "fmi2SetupExperiment");
            m->enter = sym(m->lib, "fmi2EnterInitializationMode");
            m->exit_ = sym(m->lib, "fmi2ExitInitializationMode");
            m->get = sym(m->lib, "fmi2GetReal");
            m->set = sym(m->lib, "fmi2SetReal");
            m->seti = sym(m->lib, "fmi2SetInteger");
            m->step = sym(m->lib, "fmi2DoStep");
            m->terminate = sym(m->lib, "fmi2Terminate");
            m->free_ = sym(m->lib, "fmi2FreeInstance");
            snprintf(uri, sizeof uri, "file://%s/resources", dir);
            m->c = m->instantiate(id, fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
            if (!m->c) { fprintf(stderr, "instantiate %s failed\n", id); return 4; }
            if (m->setup(m->c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning ||
                m->enter(m->c) > fmi2Warning) {
                fprintf(stderr, "initialisation of %s failed\n", id);
                return 4;
            }
        } else if (!strcmp(kind, "param")) {
            int slot;
            unsigned vr;
            char t[4];
            double v;
            if (fscanf(cfg, "%d %u %3s %lf", &slot, &vr, t, &v) != 4 || !f[slot].c) return 2;
            fmi2ValueReference r = (fmi2ValueReference)vr;
            fmi2Integer iv = (fmi2Integer)v;
            if ((t[0] == 'I' ? f[slot].seti(f[slot].c, &r, 1, &iv)
                             : f[slot].set(f[slot].c, &r, 1, &v)) > fmi2Warning) {
                fprintf(stderr, "param %u refused\n", vr);
                return 4;
            }
        } else if (!strcmp(kind, "link")) {
            if (fscanf(cfg, "%d %d %d %d", &link[nlink][0], &link[nlink][1], &link[nlink][2],
                       &link[nlink][3]) != 4) return 2;
            nlink++;
        } else if (!strcmp(kind, "record")) {
            if (fscanf(cfg, "%d %d %63s", &rec[nrec][0], &rec[nrec][1], recname[nrec]) != 3)
                return 2;
            nrec++;
        }
    }
    fclose(cfg);
    for (int s = 0; s < 2; s++) {
        if (f[s].c && f[s].exit_(f[s].c) > fmi2Warning) {
            fprintf(stderr, "initialisation of slot %d failed\n", s);
            return 4;
        }
    }
    printf("time");
    for (int r = 0; r < nrec; r++) printf(",%s", recname[r]);
    printf("\n");
    for (int k = 0; k <= steps; k++) {
        double t = k * dt;
        for (int to = 0; to < 2; to++) {            /* inputs of slot `to`, then its step */
            for (int i = 0; i < nlink && f[to].c; i++) {
                if (link[i][2] != to) continue;
                fmi2ValueReference a = (fmi2ValueReference)link[i][1];
                fmi2ValueReference b = (fmi2ValueReference)link[i][3];
                fmi2Real v;
                if (f[link[i][0]].get(f[link[i][0]].c, &a, 1, &v) > fmi2Warning) return 5;
                if (f[to].set(f[to].c, &b, 1, &v) > fmi2Warning) return 5;
            }
            if (to == 1) {                          /* plant outputs at t_k, command of t_k */
                printf("%.17g", t);
                for (int r = 0; r < nrec; r++) {
                    fmi2ValueReference a = (fmi2ValueReference)rec[r][1];
                    fmi2Real v;
                    if (f[rec[r][0]].get(f[rec[r][0]].c, &a, 1, &v) > fmi2Warning) return 5;
                    printf(",%.17g", v);
                }
                printf("\n");
                if (k == steps) break;
            }
            if (f[to].c && f[to].step(f[to].c, t, dt, fmi2True) > fmi2Warning) {
                fprintf(stderr, "doStep failed at t=%g\n", t);
                return 6;
            }
        }
    }
    for (int s = 0; s < 2; s++) {
        if (!f[s].c) continue;
        f[s].terminate(f[s].c);
        f[s].free_(f[s].c);
    }
    return 0;
}
