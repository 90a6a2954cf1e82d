/*
 * fmi2_step.c - co-simulation (fmi2_internal.h): fmi2DoStep takes any step h (finite, > 0,
 * at most FW_MAX_SUBSTEPS sample intervals) and cuts it at the sample instants t0 + k dt it
 * crosses (model.h says what each piece does); time is t0 + k dt + phase, k counted, phase
 * < dt the offset in the current interval, an instant within 1e-9 dt of a sample instant is
 * that instant (issue 20). Inputs outside their declared range, the refused derivative and
 * cancel functions.
 */
#include "fmi2_internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* compile-time check of the configuration */
typedef char fw_substeps_sane[(FW_MAX_SUBSTEPS > 0 && FW_MAX_SUBSTEPS < 2000000000L) ? 1 : -1];

/* ------------------------------------------------------------------ co-simulation */

FMI2_Export
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    FwInstance *inst = fw_enter(c, "fmi2SetRealInputDerivatives", SET_MODES);
    (void)vr; (void)nvr; (void)order; (void)value;
    if (inst != NULL)
        fw_logmsg(inst, fmi2Error, "fmi2SetRealInputDerivatives refused: this FMU does not "
                  "interpolate inputs (canInterpolateInputs=false)");
    return fmi2Error;
}

FMI2_Export
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    FwInstance *inst = fw_enter(c, "fmi2GetRealOutputDerivatives", GET_MODES);
    (void)vr; (void)nvr; (void)order; (void)value;
    if (inst != NULL)
        fw_logmsg(inst, fmi2Error, "fmi2GetRealOutputDerivatives refused: this FMU provides no "
                  "output derivatives (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

/* A finite input outside its declared [min, max] (the variable table) becomes what the
 * model's configuration says, as the pythonfmu flavor's SpecSlave.check_inputs does:
 * FW_INPUT_INVALID (NaN, the model's missing measurement; the default) or FW_INPUT_CLAMP
 * (saturated to the range). NaN and infinities are left to the model. Returns 1 when an
 * input was changed; a warning naming the first five is logged when the set of such inputs
 * changes (not at each step of an episode), and an info line when the episode ends. */
#ifndef FW_INPUT_POLICY
#define FW_INPUT_POLICY FW_INPUT_INVALID
#endif
static int check_inputs(FwInstance *inst)
{
    const FwVar *table = fw_var_table();
    char text[FW_MSG_MAX];
    size_t used = 0;
    unsigned bad = 0, vr, first[5] = {0, 0, 0, 0, 0};
    double value[5] = {0.0, 0.0, 0.0, 0.0, 0.0};
    int changed;
    for (vr = 0; vr < FW_NVARS; vr++) {
        const FwVar *var = &table[vr];
        fmi2Real *x;
        if (var->kind != FW_INPUT || var->type != FW_REAL)
            continue;
        x = &inst->v.r[var->slot];
        if (!isfinite(*x) || ((!var->has_min || *x >= var->min) &&
                              (!var->has_max || *x <= var->max)))
            continue;
        if (bad < 5) {
            first[bad] = vr;
            value[bad] = *x;
        }
        bad++;
        if (FW_INPUT_POLICY == FW_INPUT_CLAMP)
            *x = (var->has_min && *x < var->min) ? var->min : var->max;
        else
            *x = NAN;
    }
    /* said when the set of such inputs changes (an episode starts, grows, shrinks or ends),
     * not at every step of it: the step's fmi2Warning tells the host each time */
    changed = bad != inst->range_bad_n
              || memcmp(first, inst->range_bad_vr, (bad < 5 ? bad : 5) * sizeof first[0]) != 0;
    if (changed && bad) {
        unsigned k;
        text[0] = '\0';
        for (k = 0; k < bad && k < 5 && used < sizeof text; k++) {
            int n = snprintf(text + used, sizeof text - used, "%s%s = %s", k ? ", " : "",
                             table[first[k]].name, LK_REPR(value[k]));
            if (n > 0)
                used += (size_t)n;
        }
        fw_logmsg(inst, fmi2Warning, "inputs %s: %s%s", FW_INPUT_POLICY == FW_INPUT_CLAMP
                  ? "clamped to their declared range"
                  : "outside their declared range, taken as invalid (not measured)", text,
                  bad > 5 ? ", ..." : "");
    } else if (changed) {
        fw_logmsg(inst, fmi2OK, "inputs back inside their declared range");
    }
    inst->range_bad_n = bad;
    memcpy(inst->range_bad_vr, first, (bad < 5 ? bad : 5) * sizeof first[0]);
    return bad != 0;
}

/* One piece of a communication step inside the sample interval k: from the offset
 * clock.phase to `to` (to == dt: up to the next sample instant), `len` long (model.h). */
static fmi2Status run_piece(FwInstance *inst, double to, double len, char *why, size_t n)
{
    double dt = inst->clock.dt, from = inst->clock.phase;
    fmi2Status st = fmi2OK;
    why[0] = '\0';
    if (from == 0.0 && to == dt)
        st = model_step(inst, why, n);          /* a whole sample interval */
#ifdef MODEL_HAS_ADVANCE
    else
        st = model_advance(inst, to, len, why, n);
#else
    else if (from == 0.0)
        st = model_step(inst, why, n);          /* the sample at t0 + k dt; outputs hold */
    (void)len;
#endif
    if (st <= fmi2Warning) {
        if (to == dt) {
            inst->clock.k++;
            inst->clock.phase = 0.0;
        } else {
            inst->clock.phase = to;
        }
    }
    return st;
}

/* A failed step: stepFailed after fmi2Discard, else the error state; the refusal flag. */
static fmi2Status step_failed(FwInstance *inst, fmi2Status st)
{
    inst->clock.mode = st == fmi2Discard ? FW_MODE_STEP_FAILED : FW_MODE_ERROR;
    fw_set_refused(inst, 1);
    return st == fmi2Discard ? fmi2Discard : fmi2Error;
}

/* The step's arguments, and the sample instants it reaches from t0 + k dt + phase:
 * *crossed of them (one within the tolerance of the step's end is reached: the end is that
 * instant) and where it ends in the last interval (*rest, 0 at an instant). 0, or 1 when
 * refused (logged). */
static int step_extent(FwInstance *inst, double t, double h, long *crossed, double *rest)
{
    double dt = inst->clock.dt, tol = FW_TIME_TOL * dt, end, ratio;
    if (!isfinite(t)) {
        fw_logmsg(inst, fmi2Error, "fmi2DoStep refused: currentCommunicationPoint = %s is not "
                  "finite", LK_REPR(t));
        return 1;
    }
    if (!(isfinite(h) && h > 0.0)) {
        fw_logmsg(inst, fmi2Error, "fmi2DoStep refused: communication step %s s must be finite "
                  "and > 0", LK_REPR(h));
        return 1;
    }
    end = inst->clock.phase + h;                /* the step's end, from t0 + k dt */
    ratio = end / dt;
    if (!(ratio <= (double)FW_MAX_SUBSTEPS + 0.5)) {
        fw_logmsg(inst, fmi2Error, "fmi2DoStep refused: communication step %s s crosses %s "
                  "sample intervals of dt = %s s, at most %ld are taken in one call",
                  LK_REPR(h), LK_REPR(ratio), LK_REPR(dt), (long)FW_MAX_SUBSTEPS);
        return 1;
    }
    *crossed = (long)floor((end + tol) / dt);
    *rest = *crossed > 0 ? end - (double)*crossed * dt : end;
    if (*crossed > 0 && *rest <= tol)
        *rest = 0.0;
    if (*rest >= dt - tol) {                    /* rounding at the boundary */
        ++*crossed;
        *rest = 0.0;
    }
    return 0;
}

/* A host whose communication point is not the counted time is told so (the counted time
 * is used): fmi2Warning, else fmi2OK. */
static fmi2Status check_start(FwInstance *inst, double t)
{
    double expected = fw_time(inst), miss = t - expected;
    double scale = expected < 0 ? -expected : expected;
    if (miss < 0.0)
        miss = -miss;
    if (!(miss > 1e-6 * (scale > 1.0 ? scale : 1.0)))
        return fmi2OK;
    fw_logmsg(inst, fmi2Warning, "fmi2DoStep: the step starts at t = %s s, %lld steps of dt "
              "counted from t0 (and %s s) give %s s; using the counted time", LK_REPR(t),
              inst->clock.k, LK_REPR(inst->clock.phase), LK_REPR(expected));
    return fmi2Warning;
}

/* Tunables written since the last step, handed to the model before it steps. */
static fmi2Status apply_tunables(FwInstance *inst, char *why, size_t n)
{
    fmi2Status st;
    if (!inst->clock.tuning_dirty)
        return fmi2OK;
    why[0] = '\0';
    inst->clock.tuning_dirty = 0;
    st = model_tunables_changed(inst, why, n);
    if (st > fmi2Warning) {
        fw_logmsg(inst, st, "fmi2DoStep: tunable parameters not applied: %s", why);
        return step_failed(inst, st);
    }
    if (st == fmi2Warning && why[0])
        fw_logmsg(inst, fmi2Warning, "%s", why);
    return st;
}

/* The pieces of a step h that reaches `crossed` sample instants and ends `rest` into the
 * last interval: to the first instant reached (the whole step if it reaches none), the whole
 * intervals after it, the part of the last interval. */
static fmi2Status run_pieces(FwInstance *inst, double h, long crossed, double rest,
                             char *why, size_t n)
{
    double dt = inst->clock.dt;
    fmi2Status worst = fmi2OK, st;
    long j;
    for (j = 0; j <= crossed; j++) {
        double to, len;
        if (j < crossed) {
            to = dt;
            len = j == 0 && crossed == 1 && rest == 0.0 ? h : dt - inst->clock.phase;
        } else if (rest > 0.0) {
            to = rest;
            len = crossed == 0 ? h : rest;
        } else {
            break;
        }
        st = run_piece(inst, to, len, why, n);
        if (st > fmi2Warning) {
            fw_logmsg(inst, st, "fmi2DoStep: the model step at t = %s s failed: %s",
                      LK_REPR(fw_time(inst)), why);
            return step_failed(inst, st);
        }
        if (st == fmi2Warning) {
            if (why[0])
                fw_logmsg(inst, fmi2Warning, "%s", why);
            worst = fmi2Warning;
        }
    }
    return worst;
}

FMI2_Export
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    char why[FW_MSG_MAX];
    FwInstance *inst = fw_enter(c, "fmi2DoStep", FW_MODE_STEP_COMPLETE);
    double rest;
    fmi2Status worst, st;
    long crossed;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL)
        return fmi2Error;
    fw_set_refused(inst, 0);
    if (step_extent(inst, currentCommunicationPoint, communicationStepSize, &crossed, &rest)) {
        fw_set_refused(inst, 1);
        return fmi2Error;
    }
    worst = check_start(inst, currentCommunicationPoint);
    if (check_inputs(inst))
        worst = fmi2Warning;
    st = apply_tunables(inst, why, sizeof why);
    if (st > fmi2Warning)
        return st;
    if (st == fmi2Warning)
        worst = fmi2Warning;
    st = run_pieces(inst, communicationStepSize, crossed, rest, why, sizeof why);
    return st > worst ? st : worst;
}

FMI2_Export
fmi2Status fmi2CancelStep(fmi2Component c)
{
    FwInstance *inst = fw_enter(c, "fmi2CancelStep", ALL_MODES);
    if (inst != NULL)
        fw_logmsg(inst, fmi2Error, "fmi2CancelStep refused: no step is in progress (fmi2DoStep "
                  "is synchronous)");
    return fmi2Error;
}

FMI2_Export
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    FwInstance *inst = fw_enter(c, "fmi2GetDirectionalDerivative", GET_MODES);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    if (inst != NULL)
        fw_logmsg(inst, fmi2Error, "fmi2GetDirectionalDerivative refused: this FMU does not "
                  "provide directional derivatives (providesDirectionalDerivative=false)");
    return fmi2Error;
}
