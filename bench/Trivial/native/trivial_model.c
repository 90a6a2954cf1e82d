/*
 * Trivial native FMU: y = u every dt (one Real input, one Real output), the floor of what a
 * native fmi2DoStep costs, built by the same pipeline as the product FMUs
 * (lanekeep.fmi.native_build). Variables: lanekeep.fmi.native_build.TRIVIAL_VARIABLES.
 */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

double model_dt(const FwInstance *inst)
{
    return inst->v.r[FW_R_dt];
}

void model_reset(FwInstance *inst)
{
    memset(&inst->state, 0, sizeof inst->state);
}

fmi2Status model_setup(FwInstance *inst, char *why, size_t n)
{
    (void)why;
    (void)n;
    inst->v.r[FW_R_y] = inst->v.r[FW_R_u];   /* the initial output */
    inst->state.last_u = inst->v.r[FW_R_u];
    inst->state.steps = 0;
    return fmi2OK;
}

fmi2Status model_tunables_changed(FwInstance *inst, char *why, size_t n)
{
    (void)inst;
    (void)why;
    (void)n;
    return fmi2OK;                           /* no tunables */
}

fmi2Status model_step(FwInstance *inst, char *why, size_t n)
{
    (void)why;
    (void)n;
    inst->state.last_u = inst->v.r[FW_R_u];
    inst->v.r[FW_R_y] = inst->state.last_u;
    inst->state.steps++;
    return fmi2OK;
}

int model_check_write(const FwInstance *inst, fmi2ValueReference vr, const void *value,
                      char *why, size_t n)
{
    (void)inst;
    (void)vr;
    (void)value;
    (void)why;
    (void)n;
    return 0;                                /* the table's checks are all it needs */
}

int model_check_state(FwInstance *inst, const FwClock *clock, const FwValues *values,
                      const ModelState *state, char *why, size_t n)
{
    (void)inst;
    (void)values;
    /* a sampled model: inside interval k (phase > 0) its sample k is taken */
    if (state->steps < 0 || state->steps != clock->k + (clock->phase > 0.0 ? 1 : 0)) {
        snprintf(why, n, "model state: %lld steps taken, the clock counts %lld", state->steps,
                 clock->k + (clock->phase > 0.0 ? 1 : 0));
        return 1;
    }
    return 0;
}
