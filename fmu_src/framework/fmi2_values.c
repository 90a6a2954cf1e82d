/*
 * fmi2_values.c - the framework's value arrays (fmi2_internal.h): every variable at its start,
 * the table's range checks, and fmi2Get* / fmi2Set* (a set call is validated as a whole
 * before anything is written; a write of Real inputs only is copied as it comes).
 */
#include "fmi2_internal.h"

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


/* One value of a set call: its status and, when refused, the reason. */
static FwStatus check_write(const FwInstance *inst, fmi2ValueReference vr, FwType type,
                            const void *value, char *why, size_t n)
{
    const FwVar *var;
    if (vr >= FW_NVARS) {
        snprintf(why, n, "value reference %u refused: this FMU has value references 0..%d",
                 (unsigned)vr, FW_NVARS - 1);
        return FW_ERROR;
    }
    var = &fw_var_table()[vr];
    if (var->type != type) {
        snprintf(why, n, "value reference %u refused: '%s' is a %s variable, not %s",
                 (unsigned)vr, var->name, type_name(var->type), type_name(type));
        return FW_ERROR;
    }
    return fw_check_write(inst, vr, value, why, n);
}

/* Value i of a set call's array, as the store holds it (a Boolean as 1 or 0, in *bnorm). */
static const void *element(FwType type, const void *values, size_t i, fmi2Boolean *bnorm)
{
    switch (type) {
    case FW_REAL: return &((const fmi2Real *)values)[i];
    case FW_INTEGER: return &((const fmi2Integer *)values)[i];
    case FW_BOOLEAN:
        *bnorm = ((const fmi2Boolean *)values)[i] ? fmi2True : fmi2False;
        return bnorm;
    default: return ((const fmi2String *)values)[i];
    }
}

static fmi2Status set_values(fmi2Component c, const char *fname, FwType type,
                             const fmi2ValueReference vr[], size_t nvr, const void *values)
{
    FwInstance *inst = fw_open_values(c, fname, 1, nvr, vr, values);
    FwStatus worst = FW_OK;
    fmi2Boolean bnorm;
    size_t i;
    if (inst == NULL)
        return fmi2Error;
    /* Real inputs only: copied as they come (a host sets the controller's 116 inputs in one
     * call every step: this is its cost) */
    if (type == FW_REAL && fw_set_real_inputs(inst, vr, nvr, (const fmi2Real *)values))
        return fmi2OK;
    for (i = 0; i < nvr; i++) {             /* validate everything first */
        char why[FW_MSG_MAX];
        FwStatus st = check_write(inst, vr[i], type, element(type, values, i, &bnorm), why,
                                  sizeof why);
        if (st != FW_OK) {
            fw_logmsg(inst, st, "%s: %s", fname, why);
            if (st > worst)
                worst = st;
        }
    }
    if (worst != FW_OK)
        return (fmi2Status)fw_refused_whole(inst, fname, worst, nvr);
    for (i = 0; i < nvr; i++)               /* then apply */
        fw_store(inst, vr[i], element(type, values, i, &bnorm));
    return fmi2OK;
}

static fmi2Status get_values(fmi2Component c, const char *fname, FwType type,
                             const fmi2ValueReference vr[], size_t nvr, void *values)
{
    FwInstance *inst = fw_open_values(c, fname, 0, nvr, vr, values);
    const FwVar *t = fw_var_table();        /* once: it is in another compilation unit */
    size_t i;
    if (inst == NULL)
        return fmi2Error;
    for (i = 0; i < nvr; i++) {             /* validate first: nothing written if refused */
        if (vr[i] >= FW_NVARS) {
            fw_logmsg(inst, FW_ERROR, "%s: value reference %u refused: this FMU has value "
                      "references 0..%d", fname, (unsigned)vr[i], FW_NVARS - 1);
            return fmi2Error;
        }
        if (t[vr[i]].type != type) {
            fw_logmsg(inst, FW_ERROR, "%s: value reference %u refused: '%s' is a %s variable, "
                      "not %s", fname, (unsigned)vr[i], t[vr[i]].name,
                      type_name(t[vr[i]].type), type_name(type));
            return fmi2Error;
        }
    }
    if (type == FW_REAL) {                  /* the common case, without a switch a value */
        const double *r = inst->v.r;
        for (i = 0; i < nvr; i++)
            ((fmi2Real *)values)[i] = r[t[vr[i]].slot];
        return fmi2OK;
    }
    for (i = 0; i < nvr; i++) {
        unsigned slot = t[vr[i]].slot;
        switch (type) {
        case FW_INTEGER: ((fmi2Integer *)values)[i] = inst->v.i[slot]; break;
        case FW_BOOLEAN: ((fmi2Boolean *)values)[i] = inst->v.b[slot]; break;
        default: ((fmi2String *)values)[i] = inst->v.s[slot]; break;
        }
    }
    return fmi2OK;
}

/* fmi2Get<Name> and fmi2Set<Name>, the accessors of the type Code (get_values, set_values). */
#define FW2_ACCESS(Name, Ctype, Code)                                                      \
    FMI2_Export                                                                            \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,   \
                             Ctype value[])                                                \
    {                                                                                      \
        return get_values(c, "fmi2Get" #Name, Code, vr, nvr, (void *)value);               \
    }                                                                                      \
    FMI2_Export                                                                            \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,   \
                             const Ctype value[])                                          \
    {                                                                                      \
        return set_values(c, "fmi2Set" #Name, Code, vr, nvr, (const void *)value);         \
    }

FW2_ACCESS(Real, fmi2Real, FW_REAL)
FW2_ACCESS(Integer, fmi2Integer, FW_INTEGER)
FW2_ACCESS(Boolean, fmi2Boolean, FW_BOOLEAN)
FW2_ACCESS(String, fmi2String, FW_STRING)
