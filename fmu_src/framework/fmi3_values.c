/*
 * fmi3_values.c - fmi3Get* / fmi3Set* (fmi3_internal.h): the FMI 3.0 view of the variable
 * table (fw3_vars.c: arrays, types, time), the value references resolved and the elements
 * counted here, each element converted to the store's type and checked and stored by the
 * core (fw_values.c). A set call is validated as a whole before anything is written; a
 * Float64 write of inputs only is copied as it comes.
 */
#include "fmi3_internal.h"

#include <stdint.h>
#include <stdio.h>

static const char *type3_name(Fw3Type t)
{
    static const char *const names[] = {
        "Float64", "Int32", "Int64 (Enumeration)", "Boolean", "String", "Float32", "Int8",
        "UInt8", "Int16", "UInt16", "UInt32", "UInt64", "Binary", "Clock"
    };
    return (unsigned)t < sizeof names / sizeof names[0] ? names[t] : "?";
}

/* What a value reference of a get or set call names: its first row and its element count,
 * or 0 with the reason (fmi3Error). Time is FW3_VR_TIME (one Float64, read only). */
static int resolve(fmi3ValueReference vr, Fw3Type want, unsigned *row, unsigned *count,
                   char *why, size_t n)
{
    const Fw3Var *t3 = fw3_var_table();
    if (vr == FW3_VR_TIME) {
        if (want != FW3_FLOAT64) {
            snprintf(why, n, "value reference %u refused: 'time' is a Float64 variable, not "
                     "%s", (unsigned)vr, type3_name(want));
            return 0;
        }
        *row = FW3_VR_TIME;
        *count = 1;
        return 1;
    }
    if (vr >= FW_NVARS) {
        snprintf(why, n, "value reference %u refused: this FMU has no variable of that value "
                 "reference (its variables are in 0..%u)", (unsigned)vr, FW3_VR_TIME);
        return 0;
    }
    if (t3[vr].n == 0) {
        unsigned head = vr;
        while (head > 0 && t3[head].n == 0)
            head--;
        snprintf(why, n, "value reference %u refused: it is inside the array '%s' (value "
                 "reference %u), not a variable of its own", (unsigned)vr, t3[head].name, head);
        return 0;
    }
    if (t3[vr].type != want) {
        snprintf(why, n, "value reference %u refused: '%s' is a %s variable, not %s",
                 (unsigned)vr, t3[vr].name, type3_name(t3[vr].type), type3_name(want));
        return 0;
    }
    *row = vr;
    *count = t3[vr].n;
    return 1;
}

/* Every value reference resolved and the elements counted against nValues: 1 if the call
 * may go on, else 0 with the refusal logged. */
static int check_refs(FwInstance *inst, const char *fname, Fw3Type want,
                      const fmi3ValueReference vr[], size_t nvr, size_t nValues)
{
    char why[FW_MSG_MAX];
    size_t i, total = 0;
    for (i = 0; i < nvr; i++) {
        unsigned row, count;
        if (!resolve(vr[i], want, &row, &count, why, sizeof why)) {
            fw_logmsg(inst, FW_ERROR, "%s: %s", fname, why);
            return 0;
        }
        total += count;
    }
    if (total != nValues) {
        fw_logmsg(inst, FW_ERROR, "%s refused: nValues = %lu, the %lu value references have %lu "
            "values", fname, (unsigned long)nValues, (unsigned long)nvr, (unsigned long)total);
        return 0;
    }
    return 1;
}

static fmi3Status get_any(fmi3Instance instance, const char *fname, Fw3Type want,
                          const fmi3ValueReference vr[], size_t nvr, void *values,
                          size_t nValues)
{
    FwInstance *inst = fw_open_values(instance, fname, 0, nvr, vr, values);
    const FwVar *t = fw_var_table();
    const Fw3Var *t3 = fw3_var_table();
    size_t i, at = 0;
    if (inst == NULL)
        return fmi3Error;
    if (!check_refs(inst, fname, want, vr, nvr, nValues))
        return fmi3Error;
    for (i = 0; i < nvr; i++) {
        unsigned row = vr[i], e, count = row == FW3_VR_TIME ? 1u : t3[row].n;
        for (e = 0; e < count; e++, at++) {
            unsigned slot = row == FW3_VR_TIME ? 0u : t[row + e].slot;
            switch (want) {
            case FW3_FLOAT64:
                ((fmi3Float64 *)values)[at] = row == FW3_VR_TIME ? fw_time(inst)
                                                                 : inst->v.r[slot];
                break;
            case FW3_INT32: ((fmi3Int32 *)values)[at] = inst->v.i[slot]; break;
            case FW3_INT64: ((fmi3Int64 *)values)[at] = inst->v.i[slot]; break;
            case FW3_BOOLEAN: ((fmi3Boolean *)values)[at] = inst->v.b[slot] != 0; break;
            default: ((fmi3String *)values)[at] = inst->v.s[slot]; break;
            }
        }
    }
    return fmi3OK;
}

/* One element of a set call as the store holds it (converted into *buf where the type
 * differs): a pointer fw_check_write reads, or NULL with the reason. */
static const void *as_stored(Fw3Type type, const void *values, size_t at, const FwVar *var,
                             FwInteger *ibuf, FwBoolean *bbuf, char *why, size_t n)
{
    switch (type) {
    case FW3_FLOAT64: return &((const fmi3Float64 *)values)[at];
    case FW3_INT32: *ibuf = ((const fmi3Int32 *)values)[at]; return ibuf;
    case FW3_INT64: {
        fmi3Int64 x = ((const fmi3Int64 *)values)[at];
        if (x < INT32_MIN || x > INT32_MAX) {
            snprintf(why, n, "%s = %lld refused: must be an integer in [%.0f, %.0f]", var->name,
                     (long long)x, var->has_min ? var->min : -2147483648.0,
                     var->has_max ? var->max : 2147483647.0);
            return NULL;
        }
        *ibuf = (FwInteger)x;
        return ibuf;
    }
    case FW3_BOOLEAN: *bbuf = ((const fmi3Boolean *)values)[at] ? 1 : 0;
        return bbuf;
    default: {
        fmi3String s = ((const fmi3String *)values)[at];
        if (s == NULL)
            snprintf(why, n, "%s refused: NULL string", var->name);
        return s;
    }
    }
}

/* A Float64 write of inputs only is never refused (their range is the model's, at the step):
 * copied as it comes, the cost of a host's 116 inputs (or one c_preview) every step. */
static int inputs_only(const fmi3ValueReference vr[], size_t nvr)
{
    const FwVar *t = fw_var_table();
    const Fw3Var *t3 = fw3_var_table();
    size_t i;
    for (i = 0; i < nvr; i++)
        if (vr[i] >= FW_NVARS || t3[vr[i]].n == 0 || t3[vr[i]].type != FW3_FLOAT64
            || t[vr[i]].kind != FW_INPUT)
            return 0;
    return 1;
}

/* Every element of a set call, converted to the store's type: checked (store == 0; the
 * refusals logged, the worst returned) or stored (store == 1, after they were checked). */
static FwStatus each_element(FwInstance *inst, const char *fname, Fw3Type want,
                             const fmi3ValueReference vr[], size_t nvr, const void *values,
                             int store)
{
    const FwVar *t = fw_var_table();
    const Fw3Var *t3 = fw3_var_table();
    FwStatus worst = FW_OK;
    size_t i, at;
    for (i = 0, at = 0; i < nvr; i++) {
        unsigned e;
        for (e = 0; e < t3[vr[i]].n; e++, at++) {
            char why[FW_MSG_MAX];
            FwInteger ibuf;
            FwBoolean bbuf;
            unsigned row = vr[i] + e;
            const void *p = as_stored(want, values, at, &t[row], &ibuf, &bbuf, why,
                                      sizeof why);
            FwStatus st;
            if (store) {
                fw_store(inst, row, p);
                continue;
            }
            st = p == NULL ? (want == FW3_STRING ? FW_ERROR : FW_DISCARD)
               : fw_check_write(inst, row, p, why, sizeof why);
            if (st != FW_OK) {
                fw_logmsg(inst, st, "%s: %s", fname, why);
                if (st > worst)
                    worst = st;
            }
        }
    }
    return worst;
}

/* The references of a set call: no time, every one resolved; 1 if the call may go on. */
static int settable_refs(FwInstance *inst, const char *fname, Fw3Type want,
                         const fmi3ValueReference vr[], size_t nvr, size_t nValues)
{
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == FW3_VR_TIME) {
            fw_logmsg(inst, FW_ERROR, "%s: time is the independent variable: it cannot be "
                      "set", fname);
            return 0;
        }
    }
    return check_refs(inst, fname, want, vr, nvr, nValues);
}

static fmi3Status set_any(fmi3Instance instance, const char *fname, Fw3Type want,
                          const fmi3ValueReference vr[], size_t nvr, const void *values,
                          size_t nValues)
{
    FwInstance *inst = fw_open_values(instance, fname, 1, nvr, vr, values);
    const FwVar *t = fw_var_table();
    const Fw3Var *t3 = fw3_var_table();
    FwStatus worst;
    size_t i, at;
    if (inst == NULL)
        return fmi3Error;
    if (!settable_refs(inst, fname, want, vr, nvr, nValues)) {
        fw_set_refused(inst, 1);
        return fmi3Error;
    }
    if (want == FW3_FLOAT64 && inputs_only(vr, nvr)) {
        int out = 0;                        /* one outside its range: the step checks */
        for (i = 0, at = 0; i < nvr; i++) {
            unsigned e;
            for (e = 0; e < t3[vr[i]].n; e++, at++) {
                unsigned s = t[vr[i] + e].slot;
                double x = ((const fmi3Float64 *)values)[at];
                inst->v.r[s] = x;
                out |= (x < inst->in.lo[s]) | (x > inst->in.hi[s]);
            }
        }
        if (out)
            inst->in.in_range = 0;
        return fmi3OK;
    }
    worst = each_element(inst, fname, want, vr, nvr, values, 0);   /* every one first */
    if (worst != FW_OK)
        return (fmi3Status)fw_refused_whole(inst, fname, worst, nValues);
    each_element(inst, fname, want, vr, nvr, values, 1);          /* then written */
    return fmi3OK;
}

/* The accessors of this FMU's types (get_any/set_any), and those of the others, which refuse
 * every value reference by its type (check_refs). */
#define FW3_ACCESS(Name, Ctype, Code)                                                      \
    FMI3_Export fmi3Status fmi3Get##Name(fmi3Instance instance,                           \
                                         const fmi3ValueReference valueReferences[],      \
                                         size_t nValueReferences, Ctype values[],         \
                                         size_t nValues)                                  \
    {                                                                                     \
        return get_any(instance, "fmi3Get" #Name, Code, valueReferences, nValueReferences, \
                       (void *)values, nValues);                                          \
    }                                                                                     \
    FMI3_Export fmi3Status fmi3Set##Name(fmi3Instance instance,                           \
                                         const fmi3ValueReference valueReferences[],      \
                                         size_t nValueReferences, const Ctype values[],   \
                                         size_t nValues)                                  \
    {                                                                                     \
        return set_any(instance, "fmi3Set" #Name, Code, valueReferences, nValueReferences, \
                       (const void *)values, nValues);                                    \
    }

FW3_ACCESS(Float64, fmi3Float64, FW3_FLOAT64)
FW3_ACCESS(Int32, fmi3Int32, FW3_INT32)
FW3_ACCESS(Int64, fmi3Int64, FW3_INT64)
FW3_ACCESS(Boolean, fmi3Boolean, FW3_BOOLEAN)
FW3_ACCESS(String, fmi3String, FW3_STRING)
FW3_ACCESS(Float32, fmi3Float32, FW3_FLOAT32)
FW3_ACCESS(Int8, fmi3Int8, FW3_INT8)
FW3_ACCESS(UInt8, fmi3UInt8, FW3_UINT8)
FW3_ACCESS(Int16, fmi3Int16, FW3_INT16)
FW3_ACCESS(UInt16, fmi3UInt16, FW3_UINT16)
FW3_ACCESS(UInt32, fmi3UInt32, FW3_UINT32)
FW3_ACCESS(UInt64, fmi3UInt64, FW3_UINT64)

/* Binary: no variable of this type; a call is checked (state, arguments) and refused by the
 * type of each value reference. */
FMI3_Export fmi3Status fmi3GetBinary(fmi3Instance instance,
                                     const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, size_t valueSizes[],
                                     fmi3Binary values[], size_t nValues)
{
    (void)valueSizes;
    return get_any(instance, "fmi3GetBinary", FW3_BINARY, valueReferences, nValueReferences,
                   (void *)values, nValues);
}

FMI3_Export fmi3Status fmi3SetBinary(fmi3Instance instance,
                                     const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, const size_t valueSizes[],
                                     const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes;
    return set_any(instance, "fmi3SetBinary", FW3_BINARY, valueReferences, nValueReferences,
                   (const void *)values, nValues);
}
