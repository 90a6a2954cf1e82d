/*
 * bench/Feedthrough/feedthrough.c - the floor of a C host step with many inputs: an FMI 2.0
 * co-simulation FMU in the Modelica Reference-FMUs' style (written here), with FT_NIN Real
 * inputs u[i] (value reference i) and one Real output y = u[0] (value reference FT_NIN).
 * Each call checks its instance, its mode and every value reference, and logs a refusal;
 * fmi2SetReal stores each value through a per-reference check, as a hand-written model's
 * setter does. With FT_CHECK=1 it also refuses a value that is not finite or lies outside
 * its input's [min, max] (a table, as the product's framework checks its inputs): the floor
 * of copying and checking FT_NIN doubles. No allocation after fmi2Instantiate. bench/c_host_step.py builds it with the
 * modelDescription.xml it writes, and times it beside the product's FMUs.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef FT_NIN
#define FT_NIN 116
#endif

#ifndef FT_CHECK
#define FT_CHECK 0
#endif

enum { MODE_INSTANTIATED, MODE_INIT, MODE_STEP, MODE_TERMINATED };

typedef struct {
    fmi2CallbackFunctions cb;
    char name[64];
    int mode;
    double u[FT_NIN];
    double y;
    double t;
} Instance;

static void refuse(Instance *inst, const char *why)
{
    if (inst->cb.logger)
        inst->cb.logger(inst->cb.componentEnvironment, inst->name, fmi2Error, "logStatusError",
                        "%s", why);
}

static Instance *checked(fmi2Component c, int step_allowed)
{
    Instance *inst = (Instance *)c;
    if (!inst)
        return NULL;
    if (inst->mode == MODE_TERMINATED || (!step_allowed && inst->mode == MODE_STEP)) {
        refuse(inst, "call not allowed in this mode");
        return NULL;
    }
    return inst;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    (void)on; (void)n; (void)cat;
    return checked(c, 1) ? fmi2OK : fmi2Error;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging)
{
    Instance *inst;
    (void)guid; (void)resources; (void)visible; (void)logging;
    if (!cb || !cb->allocateMemory || type != fmi2CoSimulation)
        return NULL;
    inst = (Instance *)cb->allocateMemory(1, sizeof *inst);
    if (!inst)
        return NULL;
    inst->cb = *cb;
    strncpy(inst->name, name ? name : "", sizeof inst->name - 1);
    inst->mode = MODE_INSTANTIATED;
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst)
        inst->cb.freeMemory(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_on, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_on, fmi2Real stop)
{
    Instance *inst = checked(c, 0);
    (void)tol_on; (void)tol; (void)stop_on; (void)stop;
    if (!inst)
        return fmi2Error;
    inst->t = start;
    return fmi2OK;
}

/* A change of mode, from a mode that allows it (step mode only where step_allowed). */
static fmi2Status to_mode(fmi2Component c, int step_allowed, int mode)
{
    Instance *inst = checked(c, step_allowed);
    if (!inst)
        return fmi2Error;
    if (mode == MODE_STEP)
        inst->y = inst->u[0];
    inst->mode = mode;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return to_mode(c, 0, MODE_INIT); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return to_mode(c, 0, MODE_STEP); }
fmi2Status fmi2Terminate(fmi2Component c) { return to_mode(c, 1, MODE_TERMINATED); }

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (!inst)
        return fmi2Error;
    memset(inst->u, 0, sizeof inst->u);
    inst->y = 0.0;
    inst->mode = MODE_INSTANTIATED;
    return fmi2OK;
}

static int set_one(Instance *inst, fmi2ValueReference vr, fmi2Real value)
{
    if (vr >= FT_NIN) {
        refuse(inst, "value reference is not an input");
        return 1;
    }
#if FT_CHECK
    {
        static const double lo = -1e6, hi = 1e6;      /* every input's declared range */
        if (!isfinite(value) || value < lo || value > hi) {
            refuse(inst, "input value not finite or out of its range");
            return 1;
        }
    }
#endif
    inst->u[vr] = value;
    return 0;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    Instance *inst = checked(c, 1);
    size_t i;
    if (!inst || (nvr && (!vr || !value)))
        return fmi2Error;
    for (i = 0; i < nvr; i++)
        if (set_one(inst, vr[i], value[i]))
            return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    Instance *inst = checked(c, 1);
    size_t i;
    if (!inst || (nvr && (!vr || !value)))
        return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] < FT_NIN)
            value[i] = inst->u[vr[i]];
        else if (vr[i] == FT_NIN)
            value[i] = inst->y;
        else {
            refuse(inst, "unknown value reference");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    Instance *inst = checked(c, 1);
    (void)no_prior;
    if (!inst)
        return fmi2Error;
    if (inst->mode != MODE_STEP || !(h > 0.0)) {
        refuse(inst, "fmi2DoStep outside step mode or with a step size <= 0");
        return fmi2Error;
    }
    inst->y = inst->u[0];
    inst->t = t + h;
    return fmi2OK;
}
