/*
 * fw_step.c - the core's doStep (fw_internal.h), for both FMI versions: any step h (finite,
 * > 0, at most FW_MAX_SUBSTEPS sample intervals) is cut at the sample instants t0 + k dt it
 * crosses (model.h says what each piece does); time is t0 + k dt + phase, k counted, phase
 * < dt the offset in the current interval, an instant within 1e-9 dt of a sample instant is
 * that instant (issue 20). Inputs outside their declared range, the tunables written since
 * the last step. No allocation.
 */
#include "fw_internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* compile-time check of the configuration */
typedef char fw_substeps_sane[(FW_MAX_SUBSTEPS > 0 && FW_MAX_SUBSTEPS < 2000000000L) ? 1 : -1];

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
    if (inst->in.in_range && inst->range_bad_n == 0)
        return 0;       /* every input known in range since the last step: nothing to say */
    for (vr = 0; vr < FW_NVARS; vr++) {
        const FwVar *var = &table[vr];
        FwReal *x;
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
     * not at every step of it: the step's FW_WARNING tells the host each time */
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
        fw_logmsg(inst, FW_WARNING, "inputs %s: %s%s", FW_INPUT_POLICY == FW_INPUT_CLAMP
                  ? "clamped to their declared range"
                  : "outside their declared range, taken as invalid (not measured)", text,
                  bad > 5 ? ", ..." : "");
    } else if (changed) {
        fw_logmsg(inst, FW_OK, "inputs back inside their declared range");
    }
    inst->range_bad_n = bad;
    memcpy(inst->range_bad_vr, first, (bad < 5 ? bad : 5) * sizeof first[0]);
    inst->in.in_range = 1;  /* each finite input is in range now (changed if it was not) */
    return bad != 0;
}

/* One piece of a communication step inside the sample interval k: from the offset
 * clock.phase to `to` (to == dt: up to the next sample instant), `len` long (model.h). */
static FwStatus run_piece(FwInstance *inst, double to, double len, char *why, size_t n)
{
    double dt = inst->clock.dt, from = inst->clock.phase;
    FwStatus st = FW_OK;
    why[0] = '\0';
    if (from == 0.0 && to == dt)
        st = (FwStatus)model_step(inst, why, n);   /* a whole sample interval */
#ifdef MODEL_HAS_ADVANCE
    else
        st = (FwStatus)model_advance(inst, to, len, why, n);
#else
    else if (from == 0.0)
        st = (FwStatus)model_step(inst, why, n);   /* the sample at t0 + k dt; outputs hold */
    (void)len;
#endif
    if (st <= FW_WARNING) {
        if (to == dt) {
            inst->clock.k++;
            inst->clock.phase = 0.0;
        } else {
            inst->clock.phase = to;
        }
    }
    return st;
}

/* A hook's refusal as the step reports it: FW_DISCARD, else FW_ERROR (the hooks return no
 * other refusal). */
static FwStatus refusal(FwStatus st)
{
    return st == FW_DISCARD ? FW_DISCARD : FW_ERROR;
}

/* A failed step: stepFailed after a discard, else the error state; the refusal flag. */
static FwStatus step_failed(FwInstance *inst, FwStatus st)
{
    inst->clock.mode = st == FW_DISCARD ? FW_MODE_STEP_FAILED : FW_MODE_ERROR;
    fw_set_refused(inst, 1);
    return refusal(st);
}

/* The step's arguments, and the sample instants it reaches from t0 + k dt + phase:
 * *crossed of them (one within the tolerance of the step's end is reached: the end is that
 * instant) and where it ends in the last interval (*rest, 0 at an instant). 0, or 1 when
 * refused (logged). */
static int step_extent(FwInstance *inst, const char *fname, double t, double h, long *crossed,
                       double *rest)
{
    double dt = inst->clock.dt, tol = FW_TIME_TOL * dt, end, ratio;
    if (!isfinite(t)) {
        fw_logmsg(inst, FW_ERROR, "%s refused: currentCommunicationPoint = %s is not finite",
                  fname, LK_REPR(t));
        return 1;
    }
    if (!(isfinite(h) && h > 0.0)) {
        fw_logmsg(inst, FW_ERROR, "%s refused: communication step %s s must be finite and > 0",
                  fname, LK_REPR(h));
        return 1;
    }
    end = inst->clock.phase + h;                /* the step's end, from t0 + k dt */
    ratio = end / dt;
    if (!(ratio <= (double)FW_MAX_SUBSTEPS + 0.5)) {
        fw_logmsg(inst, FW_ERROR, "%s refused: communication step %s s crosses %s sample "
                  "intervals of dt = %s s, at most %ld are taken in one call", fname, LK_REPR(h),
                  LK_REPR(ratio), LK_REPR(dt), (long)FW_MAX_SUBSTEPS);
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
 * is used): FW_WARNING, else FW_OK. */
static FwStatus check_start(FwInstance *inst, const char *fname, double t)
{
    double expected = fw_time(inst), miss = t - expected;
    double scale = expected < 0 ? -expected : expected;
    if (miss < 0.0)
        miss = -miss;
    if (!(miss > 1e-6 * (scale > 1.0 ? scale : 1.0)))
        return FW_OK;
    fw_logmsg(inst, FW_WARNING, "%s: the step starts at t = %s s, %lld steps of dt counted "
              "from t0 (and %s s) give %s s; using the counted time", fname, LK_REPR(t),
              inst->clock.k, LK_REPR(inst->clock.phase), LK_REPR(expected));
    return FW_WARNING;
}

/* Tunables written since the last step, handed to the model before it steps. */
static FwStatus apply_tunables(FwInstance *inst, const char *fname, char *why, size_t n)
{
    FwStatus st;
    if (!inst->clock.tuning_dirty)
        return FW_OK;
    why[0] = '\0';
    inst->clock.tuning_dirty = 0;
    st = (FwStatus)model_tunables_changed(inst, why, n);
    if (st > FW_WARNING) {
        fw_logmsg(inst, refusal(st), "%s: tunable parameters not applied: %s", fname, why);
        return step_failed(inst, st);
    }
    if (st == FW_WARNING && why[0])
        fw_logmsg(inst, FW_WARNING, "%s", why);
    return st;
}

/* The pieces of a step h that reaches `crossed` sample instants and ends `rest` into the
 * last interval: to the first instant reached (the whole step if it reaches none), the whole
 * intervals after it, the part of the last interval. */
static FwStatus run_pieces(FwInstance *inst, const char *fname, double h, long crossed,
                           double rest, char *why, size_t n)
{
    double dt = inst->clock.dt;
    FwStatus worst = FW_OK, st;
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
        if (st > FW_WARNING) {
            fw_logmsg(inst, refusal(st), "%s: the model step at t = %s s failed: %s", fname,
                      LK_REPR(fw_time(inst)), why);
            return step_failed(inst, st);
        }
        if (st == FW_WARNING) {
            if (why[0])
                fw_logmsg(inst, FW_WARNING, "%s", why);
            worst = FW_WARNING;
        }
    }
    return worst;
}

FwStatus fw_do_step(FwInstance *inst, const char *fname, double t, double h,
                    int *model_failed)
{
    char why[FW_MSG_MAX];
    double rest;
    FwStatus worst, st;
    long crossed;
    *model_failed = 0;
    fw_set_refused(inst, 0);
    if (step_extent(inst, fname, t, h, &crossed, &rest)) {
        fw_set_refused(inst, 1);
        return FW_ERROR;
    }
    worst = check_start(inst, fname, t);
    if (check_inputs(inst))
        worst = FW_WARNING;
    st = apply_tunables(inst, fname, why, sizeof why);
    if (st <= FW_WARNING) {
        if (st == FW_WARNING)
            worst = FW_WARNING;
        st = run_pieces(inst, fname, h, crossed, rest, why, sizeof why);
    }
    if (st > FW_WARNING)
        *model_failed = 1;
    return st > worst ? st : worst;
}
