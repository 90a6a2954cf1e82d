/*
 * fw_values.c - the core's value arrays (fw_internal.h), for both FMI versions: every
 * variable at its start, the table's range checks, the checks of one write and its store.
 * The layers resolve value references and convert their version's types; a set call is
 * validated as a whole before anything is stored.
 */
#include "fw_internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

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
        case FW_INTEGER: v->i[t[vr].slot] = (FwInteger)t[vr].start; break;
        case FW_BOOLEAN: v->b[t[vr].slot] = t[vr].start != 0.0 ? 1 : 0; break;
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

int fw_check_range(const FwVar *var, const void *value, char *why, size_t n)
{
    if (var->type == FW_REAL) {
        double x = *(const FwReal *)value;
        if (var->kind == FW_INPUT || var->kind == FW_OUTPUT || var->kind == FW_LOCAL)
            return 0;               /* inputs are the model's to clamp or reject */
        if (!isfinite(x) || (var->has_min && x < var->min) || (var->has_max && x > var->max)) {
            snprintf(why, n, "%s = %s refused: must be finite in [%g, %g]%s%s",
                     var->name, LK_REPR(x), var->has_min ? var->min : -HUGE_VAL,
                     var->has_max ? var->max : HUGE_VAL, var->unit[0] ? " " : "", var->unit);
            return 1;
        }
    } else if (var->type == FW_INTEGER) {
        double x = (double)*(const FwInteger *)value;
        if (var->kind == FW_OUTPUT || var->kind == FW_LOCAL)
            return 0;
        if ((var->has_min && x < var->min) || (var->has_max && x > var->max)) {
            snprintf(why, n, "%s = %d refused: must be an integer in [%.0f, %.0f]", var->name,
                     (int)*(const FwInteger *)value, var->has_min ? var->min : -2147483648.0,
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

FwStatus fw_check_write(const FwInstance *inst, unsigned row, const void *p, char *why,
                        size_t n)
{
    const FwVar *var = &fw_var_table()[row];
    if (var->kind == FW_OUTPUT || var->kind == FW_LOCAL || var->kind == FW_CONSTANT) {
        snprintf(why, n, "%s is %s: it cannot be set", var->name,
                 var->kind == FW_OUTPUT ? "an output" : var->kind == FW_LOCAL ? "a local"
                 : "a constant");
        return FW_ERROR;
    }
    if (p == NULL) {
        snprintf(why, n, "%s refused: NULL string", var->name);
        return FW_ERROR;
    }
    if (var->kind == FW_PARAMETER && inst->clock.mode == FW_MODE_STEP_COMPLETE) {
        snprintf(why, n, "%s is a fixed parameter: it can only be set before " FW_API_PREFIX
                 "ExitInitializationMode (now in " FW_API_STEP_MODE "); value kept", var->name);
        return FW_DISCARD;
    }
    if (fw_check_range(var, p, why, n))
        return FW_DISCARD;
    if (model_check_write(inst, row, p, why, n))
        return FW_DISCARD;
    return FW_OK;
}

void fw_store(FwInstance *inst, unsigned row, const void *p)
{
    const FwVar *var = &fw_var_table()[row];
    switch (var->type) {
    case FW_REAL: inst->v.r[var->slot] = *(const FwReal *)p; break;
    case FW_INTEGER: inst->v.i[var->slot] = *(const FwInteger *)p; break;
    case FW_BOOLEAN: inst->v.b[var->slot] = *(const FwBoolean *)p ? 1 : 0; break;
    default: {
        const char *s = (const char *)p;
        size_t len = strlen(s);             /* <= FW_STRING_MAX, checked */
        memset(inst->v.s[var->slot], 0, sizeof inst->v.s[var->slot]);
        memcpy(inst->v.s[var->slot], s, len);
        break;
    }
    }
    if (var->kind == FW_TUNABLE && inst->clock.mode == FW_MODE_STEP_COMPLETE)
        inst->clock.tuning_dirty = 1;
}
