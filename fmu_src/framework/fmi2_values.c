/*
 * fmi2_values.c - the framework's value arrays (fmi2_internal.h): every variable at its start,
 * the table's range checks, and fmi2Get* / fmi2Set* (a set call is validated as a whole
 * before anything is written; a write of Real inputs only is copied as it comes).
 */
#include "fmi2_internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* ------------------------------------------------------------------ values */

static const char *type_name(FwType t)
{
    switch (t) {
    case FW_REAL: return "Real";
    case FW_INTEGER: return "Integer";
    case FW_BOOLEAN: return "Boolean";
    default: return "String";
    }
}


size_t fw_bounded_len(const char *s, size_t max)
{
    size_t n = 0;
    while (n <= max && s[n] != '\0')
        n++;
    return n;                       /* max + 1 means "longer than max" */
}

void fw_values_to_start(FwValues *v)
{
    const FwVar *t = fw_var_table();
    unsigned vr;
    memset(v, 0, sizeof *v);
    for (vr = 0; vr < FW_NVARS; vr++) {
        switch (t[vr].type) {
        case FW_REAL: v->r[t[vr].slot] = t[vr].start; break;
        case FW_INTEGER: v->i[t[vr].slot] = (fmi2Integer)t[vr].start; break;
        case FW_BOOLEAN: v->b[t[vr].slot] = t[vr].start != 0.0 ? fmi2True : fmi2False; break;
        case FW_STRING: {
            size_t len = fw_bounded_len(t[vr].start_str, FW_STRING_MAX);
            if (len > FW_STRING_MAX)
                len = FW_STRING_MAX;
            memcpy(v->s[t[vr].slot], t[vr].start_str, len);
            v->s[t[vr].slot][len] = '\0';
            break;
        }
        }
    }
}

/* fmi2_internal.h */
int fw_check_range(const FwVar *var, const void *value, char *why, size_t n)
{
    if (var->type == FW_REAL) {
        double x = *(const fmi2Real *)value;
        if (var->kind == FW_INPUT || var->kind == FW_OUTPUT || var->kind == FW_LOCAL)
            return 0;               /* inputs are the model's to clamp or reject */
        if (!isfinite(x) || (var->has_min && x < var->min) || (var->has_max && x > var->max)) {
            snprintf(why, n, "%s = %s refused: must be finite in [%g, %g]%s%s",
                     var->name, LK_REPR(x), var->has_min ? var->min : -HUGE_VAL,
                     var->has_max ? var->max : HUGE_VAL, var->unit[0] ? " " : "", var->unit);
            return 1;
        }
    } else if (var->type == FW_INTEGER) {
        double x = (double)*(const fmi2Integer *)value;
        if (var->kind == FW_OUTPUT || var->kind == FW_LOCAL)
            return 0;
        if ((var->has_min && x < var->min) || (var->has_max && x > var->max)) {
            snprintf(why, n, "%s = %d refused: must be an integer in [%.0f, %.0f]", var->name,
                     (int)*(const fmi2Integer *)value, var->has_min ? var->min : -2147483648.0,
                     var->has_max ? var->max : 2147483647.0);
            return 1;
        }
    } else if (var->type == FW_STRING) {
        const char *s = (const char *)value;
        if (fw_bounded_len(s, FW_STRING_MAX) > FW_STRING_MAX) {
            snprintf(why, n, "%s refused: a String value may be at most %d bytes long",
                     var->name, FW_STRING_MAX);
            return 1;
        }
    }
    return 0;
}

/* One value of a set call: its status and, when refused, the reason. */
static fmi2Status check_write(const FwInstance *inst, fmi2ValueReference vr, FwType type,
                              const void *value, char *why, size_t n)
{
    const FwVar *var;
    if (vr >= FW_NVARS) {
        snprintf(why, n, "value reference %u refused: this FMU has value references 0..%d",
                 (unsigned)vr, FW_NVARS - 1);
        return fmi2Error;
    }
    var = &fw_var_table()[vr];
    if (var->type != type) {
        snprintf(why, n, "value reference %u refused: '%s' is a %s variable, not %s",
                 (unsigned)vr, var->name, type_name(var->type), type_name(type));
        return fmi2Error;
    }
    if (var->kind == FW_OUTPUT || var->kind == FW_LOCAL || var->kind == FW_CONSTANT) {
        snprintf(why, n, "%s is %s: it cannot be set", var->name,
                 var->kind == FW_OUTPUT ? "an output" : var->kind == FW_LOCAL ? "a local"
                 : "a constant");
        return fmi2Error;
    }
    if (type == FW_STRING && value == NULL) {
        snprintf(why, n, "%s refused: NULL string", var->name);
        return fmi2Error;
    }
    if (var->kind == FW_PARAMETER && inst->clock.mode == FW_MODE_STEP_COMPLETE) {
        snprintf(why, n, "%s is a fixed parameter: it can only be set before "
                 "fmi2ExitInitializationMode (now in step mode); value kept", var->name);
        return fmi2Discard;
    }
    if (fw_check_range(var, value, why, n))
        return fmi2Discard;
    if (model_check_write(inst, vr, value, why, n))
        return fmi2Discard;
    return fmi2OK;
}

/* 1 if every value reference names a Real input. Such a write cannot be refused: an
 * input's range is the model's to apply at the step (check_range and the model.h contract:
 * model_check_write is not asked about inputs), so the values are copied as they come. A
 * host sets the controller's 116 inputs in one call every step: this is its cost. */
static int real_inputs_only(const FwVar *t, const fmi2ValueReference vr[], size_t nvr)
{
    size_t i;
    for (i = 0; i < nvr; i++)
        if (vr[i] >= FW_NVARS || t[vr[i]].type != FW_REAL || t[vr[i]].kind != FW_INPUT)
            return 0;
    return 1;
}

static fmi2Status set_values(fmi2Component c, const char *fname, FwType type,
                             const fmi2ValueReference vr[], size_t nvr, const void *values)
{
    FwInstance *inst = fw_enter(c, fname, SET_MODES);
    fmi2Status worst = fmi2OK;
    const FwVar *table = fw_var_table();
    size_t i;
    if (inst == NULL)
        return fmi2Error;
    fw_set_refused(inst, 0);
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        fw_logmsg(inst, fmi2Error, "%s refused: NULL value reference or value array", fname);
        fw_set_refused(inst, 1);
        return fmi2Error;
    }
    if (type == FW_REAL && real_inputs_only(table, vr, nvr)) {
        for (i = 0; i < nvr; i++)
            inst->v.r[table[vr[i]].slot] = ((const fmi2Real *)values)[i];
        return fmi2OK;
    }
    for (i = 0; i < nvr; i++) {             /* validate everything first */
        char why[FW_MSG_MAX];
        const void *p;
        fmi2Boolean bnorm;
        fmi2Status st;
        switch (type) {
        case FW_REAL: p = &((const fmi2Real *)values)[i]; break;
        case FW_INTEGER: p = &((const fmi2Integer *)values)[i]; break;
        case FW_BOOLEAN:
            bnorm = ((const fmi2Boolean *)values)[i] ? fmi2True : fmi2False;
            p = &bnorm;
            break;
        default: p = ((const fmi2String *)values)[i]; break;
        }
        st = check_write(inst, vr[i], type, p, why, sizeof why);
        if (st != fmi2OK) {
            fw_logmsg(inst, st, "%s: %s", fname, why);
            if (st > worst)
                worst = st;
        }
    }
    if (worst != fmi2OK) {
        if (nvr > 1)
            fw_logmsg(inst, worst, "%s: the call is refused as a whole, no value was changed",
                      fname);
        fw_set_refused(inst, 1);
        return worst;
    }
    for (i = 0; i < nvr; i++) {             /* then apply */
        const FwVar *var = &table[vr[i]];
        switch (type) {
        case FW_REAL: inst->v.r[var->slot] = ((const fmi2Real *)values)[i]; break;
        case FW_INTEGER: inst->v.i[var->slot] = ((const fmi2Integer *)values)[i]; break;
        case FW_BOOLEAN:
            inst->v.b[var->slot] = ((const fmi2Boolean *)values)[i] ? fmi2True : fmi2False;
            break;
        default: {
            const char *s = ((const fmi2String *)values)[i];
            size_t len = strlen(s);         /* <= FW_STRING_MAX, checked above */
            memset(inst->v.s[var->slot], 0, sizeof inst->v.s[var->slot]);
            memcpy(inst->v.s[var->slot], s, len);
            break;
        }
        }
        if (var->kind == FW_TUNABLE && inst->clock.mode == FW_MODE_STEP_COMPLETE)
            inst->clock.tuning_dirty = 1;
    }
    return fmi2OK;
}

static fmi2Status get_values(fmi2Component c, const char *fname, FwType type,
                             const fmi2ValueReference vr[], size_t nvr, void *values)
{
    FwInstance *inst = fw_enter(c, fname, GET_MODES);
    const FwVar *t = fw_var_table();        /* once: it is in another compilation unit */
    size_t i;
    if (inst == NULL)
        return fmi2Error;
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        fw_logmsg(inst, fmi2Error, "%s refused: NULL value reference or value array", fname);
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {             /* validate first: nothing written if refused */
        if (vr[i] >= FW_NVARS) {
            fw_logmsg(inst, fmi2Error, "%s: value reference %u refused: this FMU has value "
                      "references 0..%d", fname, (unsigned)vr[i], FW_NVARS - 1);
            return fmi2Error;
        }
        if (t[vr[i]].type != type) {
            fw_logmsg(inst, fmi2Error, "%s: value reference %u refused: '%s' is a %s variable, "
                      "not %s", fname, (unsigned)vr[i], t[vr[i]].name,
                      type_name(t[vr[i]].type), type_name(type));
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        unsigned slot = t[vr[i]].slot;
        switch (type) {
        case FW_REAL: ((fmi2Real *)values)[i] = inst->v.r[slot]; break;
        case FW_INTEGER: ((fmi2Integer *)values)[i] = inst->v.i[slot]; break;
        case FW_BOOLEAN: ((fmi2Boolean *)values)[i] = inst->v.b[slot]; break;
        default: ((fmi2String *)values)[i] = inst->v.s[slot]; break;
        }
    }
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    return get_values(c, "fmi2GetReal", FW_REAL, vr, nvr, value);
}

FMI2_Export
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    return get_values(c, "fmi2GetInteger", FW_INTEGER, vr, nvr, value);
}

FMI2_Export
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    return get_values(c, "fmi2GetBoolean", FW_BOOLEAN, vr, nvr, value);
}

FMI2_Export
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    return get_values(c, "fmi2GetString", FW_STRING, vr, nvr, (void *)value);
}

FMI2_Export
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    return set_values(c, "fmi2SetReal", FW_REAL, vr, nvr, value);
}

FMI2_Export
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    return set_values(c, "fmi2SetInteger", FW_INTEGER, vr, nvr, value);
}

FMI2_Export
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    return set_values(c, "fmi2SetBoolean", FW_BOOLEAN, vr, nvr, value);
}

FMI2_Export
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    return set_values(c, "fmi2SetString", FW_STRING, vr, nvr, (const void *)value);
}
