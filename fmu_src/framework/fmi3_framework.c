/*
 * lanekeep native FMI 3.0 co-simulation framework: every function of fmi3Functions.h (issue
 * 24). Co-simulation is implemented; Model Exchange, Scheduled Execution, Event Mode, clocks,
 * Configuration Mode, derivatives and dependencies are refused, each with its reason logged.
 * See fmi3_framework.h for what the framework owns, model.h for the hooks.
 *
 * The contract is the FMI 2.0 build's (fmu_src/framework/README.md), in FMI 3.0 terms:
 * - every function checks the instance, its state and its arguments; a refusal returns
 *   fmi3Error (wrong state, NULL pointer, unknown value reference or one inside an array, a
 *   value reference of another type, nValues not the number of elements, a write to an
 *   output, local or constant, a bad step) or fmi3Discard (a value out of its declared range
 *   or not finite, a fixed parameter in Step Mode, the model's own check) and logs the reason
 *   whatever loggingOn says; a refused call changes nothing (a set call is refused whole);
 * - fmi3DoStep takes any step h > 0, cut at the sample instants t0 + k dt it crosses (model.h);
 *   the time is counted (t0 + k dt + phase); the same pieces as the FMI 2.0 build, so the same
 *   numbers;
 * - FMU states are validated completely (header, checksum, clock, every value, the model's
 *   check) before anything changes.
 */
#include "model.h"
#include "lk_repr.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define INSTANCE_MAGIC 0x4C4B4633u      /* "LKF3" */
#define SNAP_MAGIC 0x4C4B3353u          /* "LK3S" */
#define SNAP_FREED 0x44454144u          /* "DEAD" */
#define SNAP_VERSION 1u
#define TOKEN_MAX 64

typedef char token_fits[(sizeof(FW_GUID) <= TOKEN_MAX) ? 1 : -1];
typedef char substeps_sane[(FW_MAX_SUBSTEPS > 0 && FW_MAX_SUBSTEPS < 2000000000L) ? 1 : -1];

#define M_ANY (FW_MODE_INSTANTIATED | FW_MODE_INIT | FW_MODE_STEP_COMPLETE | \
               FW_MODE_STEP_FAILED | FW_MODE_TERMINATED | FW_MODE_ERROR)
#define M_GET (FW_MODE_INIT | FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED | \
               FW_MODE_TERMINATED | FW_MODE_ERROR)
#define M_SET (FW_MODE_INSTANTIATED | FW_MODE_INIT | FW_MODE_STEP_COMPLETE)

/* ================================================================== logging */

enum { LOG_WARNING, LOG_DISCARD, LOG_ERROR, LOG_FATAL, LOG_ALL, LOG_COUNT };

static const char *const LOG_NAMES[LOG_COUNT] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"
};

static int category_of(fmi3Status st)
{
    return st == fmi3Warning ? LOG_WARNING : st == fmi3Discard ? LOG_DISCARD
         : st == fmi3Error ? LOG_ERROR : st == fmi3Fatal ? LOG_FATAL : LOG_ALL;
}

/* FMI 3.0 hands the message over as it is (no format string, section 2.3.1): no escaping. */
static void say(FwInstance *inst, fmi3Status st, const char *fmt, ...)
{
    char text[FW_MSG_MAX];
    va_list args;
    int cat = category_of(st);
    if (inst == NULL || inst->log_message == NULL)
        return;
    if (cat == LOG_ALL && !(inst->logging_on && (inst->log_mask & (1u << LOG_ALL))))
        return;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    inst->log_message(inst->env, st, LOG_NAMES[cat], text);
}

void fw_log(void *env, int level, const char *msg)
{
    FwInstance *inst = (FwInstance *)env;
    if (inst == NULL || inst->magic != INSTANCE_MAGIC || msg == NULL)
        return;
    say(inst, level >= FW_LOG_ERROR ? fmi3Error : level == FW_LOG_WARNING ? fmi3Warning
        : fmi3OK, "%s", msg);
}

double fw_time(const FwInstance *inst)
{
    return inst == NULL ? 0.0
        : inst->clock.t0 + (double)inst->clock.k * inst->clock.dt + inst->clock.phase;
}

static const char *state_name(int mode)
{
    switch (mode) {
    case FW_MODE_INSTANTIATED: return "Instantiated";
    case FW_MODE_INIT: return "Initialization Mode";
    case FW_MODE_STEP_COMPLETE: return "Step Mode";
    case FW_MODE_STEP_FAILED: return "Step Mode after a discarded step";
    case FW_MODE_TERMINATED: return "Terminated";
    case FW_MODE_ERROR: return "the error state";
    default: return "an unknown state";
    }
}

static const char *type3_name(Fw3Type t)
{
    static const char *const names[] = {
        "Float64", "Int32", "Int64 (Enumeration)", "Boolean", "String", "Float32", "Int8",
        "UInt8", "Int16", "UInt16", "UInt32", "UInt64", "Binary", "Clock"
    };
    return (unsigned)t < sizeof names / sizeof names[0] ? names[t] : "?";
}

/* The live instance behind `instance` when its state is one of `allowed`, else NULL (the
 * refusal logged, naming the states that would do). */
static FwInstance *open_call(fmi3Instance instance, const char *fname, int allowed)
{
    FwInstance *inst = (FwInstance *)instance;
    char list[256];
    size_t used = 0;
    int m;
    if (inst == NULL || inst->magic != INSTANCE_MAGIC)
        return NULL;
    if (inst->clock.mode & allowed)
        return inst;
    list[0] = '\0';
    for (m = FW_MODE_INSTANTIATED; m <= FW_MODE_ERROR; m <<= 1) {
        if ((allowed & m) && used < sizeof list) {
            int k = snprintf(list + used, sizeof list - used, "%s%s", used ? ", " : "",
                             state_name(m));
            if (k > 0)
                used += (size_t)k;
        }
    }
    say(inst, fmi3Error, "%s refused: not allowed in %s (allowed in: %s)", fname,
        state_name(inst->clock.mode), list);
    return NULL;
}

/* A function of an interface this FMU does not implement: refused, with the reason. */
static fmi3Status unsupported(fmi3Instance instance, const char *fname, const char *why)
{
    FwInstance *inst = open_call(instance, fname, M_ANY);
    if (inst != NULL)
        say(inst, fmi3Error, "%s refused: %s", fname, why);
    return fmi3Error;
}

static void mark_refused(FwInstance *inst, int refused)
{
#ifdef FW_I_last_set_refused
    inst->v.i[FW_I_last_set_refused] = refused;
#else
    (void)inst;
    (void)refused;
#endif
}

/* ================================================================== values */

static size_t text_len(const char *s, size_t max)
{
    size_t n = 0;
    while (n <= max && s[n] != '\0')
        n++;
    return n;                               /* max + 1: longer than max */
}

static void start_values(FwValues *v)
{
    const FwVar *t = fw_var_table();
    unsigned row;
    memset(v, 0, sizeof *v);
    for (row = 0; row < FW_NVARS; row++) {
        const FwVar *var = &t[row];
        if (var->type == FW_REAL) {
            v->r[var->slot] = var->start;
        } else if (var->type == FW_INTEGER) {
            v->i[var->slot] = (fmi2Integer)var->start;
        } else if (var->type == FW_BOOLEAN) {
            v->b[var->slot] = var->start != 0.0 ? fmi2True : fmi2False;
        } else {
            size_t n = text_len(var->start_str, FW_STRING_MAX);
            memcpy(v->s[var->slot], var->start_str, n > FW_STRING_MAX ? FW_STRING_MAX : n);
        }
    }
}

static void to_start(FwInstance *inst)
{
    start_values(&inst->v);
    memset(&inst->clock, 0, sizeof inst->clock);
    inst->clock.mode = FW_MODE_INSTANTIATED;
    inst->range_bad_n = 0;
    model_reset(inst);
}

/* The table's check of one scalar value (range, finiteness, length): 0 if acceptable, else
 * the reason in why. Real inputs, outputs and locals are not checked (the model's). */
static int value_ok(const FwVar *var, const void *value, char *why, size_t n)
{
    if (var->type == FW_REAL) {
        double x = *(const fmi2Real *)value;
        if (var->kind == FW_INPUT || var->kind == FW_OUTPUT || var->kind == FW_LOCAL)
            return 0;
        if (isfinite(x) && !(var->has_min && x < var->min) && !(var->has_max && x > var->max))
            return 0;
        snprintf(why, n, "%s = %s refused: must be finite in [%g, %g]%s%s", var->name,
                 LK_REPR(x), var->has_min ? var->min : -HUGE_VAL,
                 var->has_max ? var->max : HUGE_VAL, var->unit[0] ? " " : "", var->unit);
        return 1;
    }
    if (var->type == FW_INTEGER) {
        fmi2Integer x = *(const fmi2Integer *)value;
        if (var->kind == FW_OUTPUT || var->kind == FW_LOCAL)
            return 0;
        if (!(var->has_min && (double)x < var->min) && !(var->has_max && (double)x > var->max))
            return 0;
        snprintf(why, n, "%s = %d refused: must be an integer in [%.0f, %.0f]", var->name,
                 (int)x, var->has_min ? var->min : -2147483648.0,
                 var->has_max ? var->max : 2147483647.0);
        return 1;
    }
    if (var->type == FW_STRING && text_len((const char *)value, FW_STRING_MAX) > FW_STRING_MAX) {
        snprintf(why, n, "%s refused: a String value may be at most %d bytes long", var->name,
                 FW_STRING_MAX);
        return 1;
    }
    return 0;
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
            say(inst, fmi3Error, "%s: %s", fname, why);
            return 0;
        }
        total += count;
    }
    if (total != nValues) {
        say(inst, fmi3Error, "%s refused: nValues = %lu, the %lu value references have %lu "
            "values", fname, (unsigned long)nValues, (unsigned long)nvr, (unsigned long)total);
        return 0;
    }
    return 1;
}

static fmi3Status get_any(fmi3Instance instance, const char *fname, Fw3Type want,
                          const fmi3ValueReference vr[], size_t nvr, void *values,
                          size_t nValues)
{
    FwInstance *inst = open_call(instance, fname, M_GET);
    const FwVar *t = fw_var_table();
    const Fw3Var *t3 = fw3_var_table();
    size_t i, at = 0;
    if (inst == NULL)
        return fmi3Error;
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        say(inst, fmi3Error, "%s refused: NULL value reference or value array", fname);
        return fmi3Error;
    }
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
 * differs): a pointer model_check_write and value_ok read, or NULL with the reason. */
static const void *as_stored(Fw3Type type, const void *values, size_t at, const FwVar *var,
                             fmi2Integer *ibuf, fmi2Boolean *bbuf, char *why, size_t n)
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
        *ibuf = (fmi2Integer)x;
        return ibuf;
    }
    case FW3_BOOLEAN: *bbuf = ((const fmi3Boolean *)values)[at] ? fmi2True : fmi2False;
        return bbuf;
    default: {
        fmi3String s = ((const fmi3String *)values)[at];
        if (s == NULL)
            snprintf(why, n, "%s refused: NULL string", var->name);
        return s;
    }
    }
}

/* The status of writing one element (and the reason when it is refused). */
static fmi3Status element_ok(const FwInstance *inst, unsigned row, const void *p, char *why,
                             size_t n)
{
    const FwVar *var = &fw_var_table()[row];
    if (var->kind == FW_OUTPUT || var->kind == FW_LOCAL || var->kind == FW_CONSTANT) {
        snprintf(why, n, "%s is %s: it cannot be set", var->name, var->kind == FW_OUTPUT
                 ? "an output" : var->kind == FW_LOCAL ? "a local" : "a constant");
        return fmi3Error;
    }
    if (var->kind == FW_PARAMETER && inst->clock.mode == FW_MODE_STEP_COMPLETE) {
        snprintf(why, n, "%s is a fixed parameter: it can only be set before "
                 "fmi3ExitInitializationMode (now in Step Mode); value kept", var->name);
        return fmi3Discard;
    }
    if (value_ok(var, p, why, n) || model_check_write(inst, row, p, why, n))
        return fmi3Discard;
    return fmi3OK;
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

static fmi3Status set_any(fmi3Instance instance, const char *fname, Fw3Type want,
                          const fmi3ValueReference vr[], size_t nvr, const void *values,
                          size_t nValues)
{
    FwInstance *inst = open_call(instance, fname, M_SET);
    const FwVar *t = fw_var_table();
    const Fw3Var *t3 = fw3_var_table();
    fmi3Status worst = fmi3OK;
    size_t i, at;
    if (inst == NULL)
        return fmi3Error;
    mark_refused(inst, 0);
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        say(inst, fmi3Error, "%s refused: NULL value reference or value array", fname);
        mark_refused(inst, 1);
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        if (vr[i] == FW3_VR_TIME) {
            say(inst, fmi3Error, "%s: time is the independent variable: it cannot be set",
                fname);
            mark_refused(inst, 1);
            return fmi3Error;
        }
    }
    if (!check_refs(inst, fname, want, vr, nvr, nValues)) {
        mark_refused(inst, 1);
        return fmi3Error;
    }
    if (want == FW3_FLOAT64 && inputs_only(vr, nvr)) {
        for (i = 0, at = 0; i < nvr; i++) {
            unsigned e;
            for (e = 0; e < t3[vr[i]].n; e++, at++)
                inst->v.r[t[vr[i] + e].slot] = ((const fmi3Float64 *)values)[at];
        }
        return fmi3OK;
    }
    for (i = 0, at = 0; i < nvr; i++) {              /* every element checked first */
        unsigned e;
        for (e = 0; e < t3[vr[i]].n; e++, at++) {
            char why[FW_MSG_MAX];
            fmi2Integer ibuf;
            fmi2Boolean bbuf;
            unsigned row = vr[i] + e;
            const void *p = as_stored(want, values, at, &t[row], &ibuf, &bbuf, why,
                                      sizeof why);
            fmi3Status st = p == NULL ? (want == FW3_STRING ? fmi3Error : fmi3Discard)
                          : element_ok(inst, row, p, why, sizeof why);
            if (st != fmi3OK) {
                say(inst, st, "%s: %s", fname, why);
                if (st > worst)
                    worst = st;
            }
        }
    }
    if (worst != fmi3OK) {
        if (nValues > 1)
            say(inst, worst, "%s: the call is refused as a whole, no value was changed", fname);
        mark_refused(inst, 1);
        return worst;
    }
    for (i = 0, at = 0; i < nvr; i++) {              /* then written */
        unsigned e;
        for (e = 0; e < t3[vr[i]].n; e++, at++) {
            const FwVar *var = &t[vr[i] + e];
            switch (want) {
            case FW3_FLOAT64: inst->v.r[var->slot] = ((const fmi3Float64 *)values)[at]; break;
            case FW3_INT32: inst->v.i[var->slot] = ((const fmi3Int32 *)values)[at]; break;
            case FW3_INT64:
                inst->v.i[var->slot] = (fmi2Integer)((const fmi3Int64 *)values)[at];
                break;
            case FW3_BOOLEAN:
                inst->v.b[var->slot] = ((const fmi3Boolean *)values)[at] ? fmi2True : fmi2False;
                break;
            default: {
                fmi3String s = ((const fmi3String *)values)[at];
                memset(inst->v.s[var->slot], 0, sizeof inst->v.s[var->slot]);
                memcpy(inst->v.s[var->slot], s, strlen(s));   /* <= FW_STRING_MAX: checked */
                break;
            }
            }
            if (var->kind == FW_TUNABLE && inst->clock.mode == FW_MODE_STEP_COMPLETE)
                inst->clock.tuning_dirty = 1;
        }
    }
    return fmi3OK;
}

/* ================================================================== resource folder */

/* FMI 3.0 passes the resources folder as a native path ending in a separator (section
 * 2.3.1): it must be an existing folder named resources, no longer than FW_PATH_MAX. */
static int resource_path(const char *given, char *out, size_t size, char *why, size_t n)
{
    struct stat st;
    size_t len;
    const char *base;
    if (given == NULL) {
        snprintf(why, n, "no resource path (NULL): the FMU's resources folder is needed");
        return 1;
    }
    len = text_len(given, size - 1);
    if (len > size - 1) {
        snprintf(why, n, "resource path refused: longer than %d bytes", FW_PATH_MAX);
        return 1;
    }
    memcpy(out, given, len);
    while (len > 1 && (out[len - 1] == '/' || out[len - 1] == '\\'))
        len--;
    out[len] = '\0';
    if (len == 0 || stat(out, &st) != 0 || !S_ISDIR(st.st_mode)) {
        snprintf(why, n, "resource path '%.300s' refused: not a folder", given);
        return 1;
    }
    for (base = out + len; base > out && base[-1] != '/' && base[-1] != '\\'; base--)
        ;
    if (strcmp(base, "resources") != 0) {
        snprintf(why, n, "resource path '%.300s' refused: not an FMU's resources folder (a "
                 "folder named resources)", given);
        return 1;
    }
    return 0;
}

/* ================================================================== common functions */

FMI3_Export const char *fmi3GetVersion(void)
{
    return fmi3Version;
}

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                                           size_t nCategories, const fmi3String categories[])
{
    FwInstance *inst = open_call(instance, "fmi3SetDebugLogging", M_ANY);
    unsigned mask;
    size_t i;
    if (inst == NULL)
        return fmi3Error;
    if (nCategories == 0) {
        inst->logging_on = loggingOn ? 1 : 0;
        inst->log_mask = (1u << LOG_COUNT) - 1u;
        return fmi3OK;
    }
    if (categories == NULL) {
        say(inst, fmi3Error, "fmi3SetDebugLogging refused: NULL categories");
        return fmi3Error;
    }
    mask = inst->logging_on ? inst->log_mask : 0u;
    for (i = 0; i < nCategories; i++) {
        int c, found = -1;
        if (categories[i] == NULL) {
            say(inst, fmi3Error, "fmi3SetDebugLogging refused: category %u is NULL",
                (unsigned)i);
            return fmi3Error;
        }
        for (c = 0; c < LOG_COUNT; c++)
            if (strcmp(categories[i], LOG_NAMES[c]) == 0)
                found = c;
        if (found < 0) {
            say(inst, fmi3Error, "fmi3SetDebugLogging refused: unknown log category '%.200s'",
                categories[i]);
            return fmi3Error;
        }
        mask = loggingOn ? mask | (1u << found) : mask & ~(1u << found);
    }
    inst->log_mask = mask;
    inst->logging_on = mask != 0u;
    return fmi3OK;
}

/* The refusal of an instantiation, told to the host's logger when there is one. */
static void refuse_new(fmi3InstanceEnvironment env, fmi3LogMessageCallback log_message,
                       const char *fmt, ...)
{
    char text[FW_MSG_MAX + 64];
    va_list args;
    if (log_message == NULL)
        return;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    log_message(env, fmi3Error, LOG_NAMES[LOG_ERROR], text);
}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn;
    refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateModelExchange refused: %s "
               "implements co-simulation only", FW_MODEL_IDENTIFIER);
    return NULL;
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateScheduledExecution refused: "
               "%s implements co-simulation only", FW_MODEL_IDENTIFIER);
    return NULL;
}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    char why[FW_MSG_MAX];
    char path[FW_PATH_MAX + 1];
    FwInstance *inst;
    size_t len;
    (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;               /* never called: no intermediate update */
    if (instanceName == NULL) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: "
                   "NULL instance name");
        return NULL;
    }
    if (instantiationToken == NULL || strcmp(instantiationToken, FW_GUID) != 0) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: "
                   "instantiation token '%.100s' is not this FMU's (%s)",
                   instantiationToken ? instantiationToken : "(NULL)", FW_GUID);
        return NULL;
    }
    if (eventModeUsed) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: "
                   "eventModeUsed, but %s has no Event Mode (hasEventMode=false)",
                   FW_MODEL_IDENTIFIER);
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: %lu "
                   "required intermediate variables, but %s provides no intermediate update "
                   "(providesIntermediateUpdate=false)",
                   (unsigned long)nRequiredIntermediateVariables, FW_MODEL_IDENTIFIER);
        return NULL;
    }
    if (resource_path(resourcePath, path, sizeof path, why, sizeof why) != 0) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: %s",
                   why);
        return NULL;
    }
    inst = (FwInstance *)calloc(1, sizeof *inst);
    if (inst == NULL) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: out "
                   "of memory (%lu bytes)", (unsigned long)sizeof(FwInstance));
        return NULL;
    }
    inst->magic = INSTANCE_MAGIC;
    inst->env = instanceEnvironment;
    inst->log_message = logMessage;
    len = text_len(instanceName, FW_NAME_MAX);
    memcpy(inst->name, instanceName, len > FW_NAME_MAX ? FW_NAME_MAX : len);
    memcpy(inst->resources, path, strlen(path) + 1);
    inst->logging_on = loggingOn ? 1 : 0;
    inst->log_mask = (1u << LOG_COUNT) - 1u;
    to_start(inst);
    say(inst, fmi3OK, "instantiated %s (%lu bytes), resources in %s", FW_MODEL_IDENTIFIER,
        (unsigned long)sizeof(FwInstance), inst->resources);
    return inst;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance instance)
{
    FwInstance *inst = (FwInstance *)instance;
    if (inst == NULL || inst->magic != INSTANCE_MAGIC)
        return;
    inst->magic = 0;
    free(inst);
}

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance instance,
                                                   fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined,
                                                   fmi3Float64 stopTime)
{
    static const char fname[] = "fmi3EnterInitializationMode";
    FwInstance *inst = open_call(instance, fname, FW_MODE_INSTANTIATED);
    if (inst == NULL)
        return fmi3Error;
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0.0)) {
        say(inst, fmi3Error, "%s refused: tolerance = %s must be finite and > 0", fname,
            LK_REPR(tolerance));
        return fmi3Error;
    }
    if (!isfinite(startTime)) {
        say(inst, fmi3Error, "%s refused: startTime = %s must be finite", fname,
            LK_REPR(startTime));
        return fmi3Error;
    }
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)) {
        say(inst, fmi3Error, "%s refused: stopTime = %s must be finite and >= startTime = %s",
            fname, LK_REPR(stopTime), LK_REPR(startTime));
        return fmi3Error;
    }
    inst->clock.t0 = startTime;
    inst->clock.mode = FW_MODE_INIT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    char why[FW_MSG_MAX] = "";
    FwInstance *inst = open_call(instance, "fmi3ExitInitializationMode", FW_MODE_INIT);
    fmi2Status st;
    double dt;
    if (inst == NULL)
        return fmi3Error;
    dt = model_dt(inst);
    if (!(isfinite(dt) && dt > 0.0)) {
        say(inst, fmi3Error, "fmi3ExitInitializationMode: the model's dt = %s is not finite "
            "and > 0; the instance cannot run (fmi3Reset to start again)", LK_REPR(dt));
        inst->clock.mode = FW_MODE_ERROR;
        return fmi3Error;
    }
    inst->clock.dt = dt;
    inst->clock.k = 0;
    inst->clock.phase = 0.0;
    st = model_setup(inst, why, sizeof why);
    if (st > fmi2Warning) {
        say(inst, fmi3Error, "fmi3ExitInitializationMode: parameters inconsistent, the model "
            "cannot run: %s (fmi3Reset to start again)", why);
        inst->clock.mode = FW_MODE_ERROR;
        return fmi3Error;
    }
    if (st == fmi2Warning && why[0])
        say(inst, fmi3Warning, "%s", why);
    inst->clock.tuning_dirty = 0;
    inst->clock.mode = FW_MODE_STEP_COMPLETE;  /* co-simulation without event mode */
    return st == fmi2Warning ? fmi3Warning : fmi3OK;
}

FMI3_Export fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterEventMode", "this FMU has no Event Mode "
                       "(hasEventMode=false)");
}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance instance)
{
    FwInstance *inst = open_call(instance, "fmi3Terminate",
                                 FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED);
    if (inst == NULL)
        return fmi3Error;
    inst->clock.mode = FW_MODE_TERMINATED;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance instance)
{
    FwInstance *inst = open_call(instance, "fmi3Reset", M_ANY);
    if (inst == NULL)
        return fmi3Error;
    to_start(inst);
    return fmi3OK;
}

/* ------------------------------------------------------------------ get and set */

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

#define NO_CLOCKS "this FMU has no clocks"

FMI3_Export fmi3Status fmi3GetClock(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    return unsupported(instance, "fmi3GetClock", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetClock(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    return unsupported(instance, "fmi3SetClock", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                                           fmi3ValueReference valueReference,
                                                           size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies", "this FMU declares "
                       "its dependencies in modelDescription.xml only "
                       "(providesPerElementDependencies=false)");
}

FMI3_Export fmi3Status fmi3GetVariableDependencies(fmi3Instance instance,
                                                   fmi3ValueReference dependent,
                                                   size_t elementIndicesOfDependent[],
                                                   fmi3ValueReference independents[],
                                                   size_t elementIndicesOfIndependents[],
                                                   fmi3DependencyKind dependencyKinds[],
                                                   size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies", "this FMU declares its "
                       "dependencies in modelDescription.xml only "
                       "(providesPerElementDependencies=false)");
}

/* ================================================================== FMU state */

typedef struct {
    unsigned magic, version, size, nvars, values_size, model_size;
    char token[TOKEN_MAX];
    unsigned long long checksum;    /* FNV-1a 64 of everything after the header */
} SnapHeader;

typedef struct {
    SnapHeader h;
    FwClock clock;
    FwValues v;
    ModelState state;
} Snapshot;

static unsigned long long fnv1a64(const unsigned char *p, size_t n)
{
    unsigned long long h = 0xcbf29ce484222325ULL;
    while (n--) {
        h ^= *p++;
        h *= 0x100000001b3ULL;
    }
    return h;
}

static unsigned long long snap_sum(const Snapshot *s)
{
    return fnv1a64((const unsigned char *)&s->clock, sizeof *s - offsetof(Snapshot, clock));
}

static void take_snapshot(Snapshot *s, const FwInstance *inst)
{
    memset(s, 0, sizeof *s);
    s->h.magic = SNAP_MAGIC;
    s->h.version = SNAP_VERSION;
    s->h.size = (unsigned)sizeof *s;
    s->h.nvars = FW_NVARS;
    s->h.values_size = (unsigned)sizeof(FwValues);
    s->h.model_size = (unsigned)sizeof(ModelState);
    memcpy(s->h.token, FW_GUID, sizeof FW_GUID);
    s->clock = inst->clock;
    memcpy(&s->v, &inst->v, sizeof s->v);
    memcpy(&s->state, &inst->state, sizeof s->state);
    s->h.checksum = snap_sum(s);
}

static int known_mode(int mode)
{
    return mode == FW_MODE_INSTANTIATED || mode == FW_MODE_INIT
        || mode == FW_MODE_STEP_COMPLETE || mode == FW_MODE_STEP_FAILED
        || mode == FW_MODE_TERMINATED || mode == FW_MODE_ERROR;
}

static int clock_ok(const FwClock *c)
{
    int running = (c->mode & (FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED
                              | FW_MODE_TERMINATED)) != 0;
    return (c->tuning_dirty == 0 || c->tuning_dirty == 1) && c->k >= 0 && isfinite(c->t0)
        && isfinite(c->dt) && c->dt >= 0.0 && c->phase >= 0.0
        && (c->phase == 0.0 || c->phase < c->dt) && (!running || c->dt > 0.0);
}

/* 0 if s is a whole, consistent state of this FMU, else the reason. Reads s only. */
static int snapshot_ok(FwInstance *inst, const Snapshot *s, char *why, size_t n)
{
    const FwVar *t = fw_var_table();
    unsigned row;
    if (s->h.magic != SNAP_MAGIC) {
        snprintf(why, n, "not an FMU state of the lanekeep FMI 3.0 framework%s",
                 s->h.magic == SNAP_FREED ? " (it was freed)" : "");
        return 1;
    }
    if (s->h.version != SNAP_VERSION) {
        snprintf(why, n, "state format version %u, this FMU reads version %u", s->h.version,
                 SNAP_VERSION);
        return 1;
    }
    if (memchr(s->h.token, '\0', sizeof s->h.token) == NULL || strcmp(s->h.token, FW_GUID)) {
        snprintf(why, n, "a state of another FMU (instantiation token %.64s, this FMU is %s)",
                 memchr(s->h.token, '\0', sizeof s->h.token) ? s->h.token : "unreadable",
                 FW_GUID);
        return 1;
    }
    if (s->h.size != sizeof *s || s->h.nvars != FW_NVARS
        || s->h.values_size != sizeof(FwValues) || s->h.model_size != sizeof(ModelState)) {
        snprintf(why, n, "state sizes %u/%u/%u/%u differ from this FMU's %lu/%d/%lu/%lu",
                 s->h.size, s->h.nvars, s->h.values_size, s->h.model_size,
                 (unsigned long)sizeof *s, FW_NVARS, (unsigned long)sizeof(FwValues),
                 (unsigned long)sizeof(ModelState));
        return 1;
    }
    if (s->h.checksum != snap_sum(s)) {
        snprintf(why, n, "checksum mismatch: the state was altered or damaged");
        return 1;
    }
    if (!known_mode(s->clock.mode)) {
        snprintf(why, n, "unknown FMI state %d", s->clock.mode);
        return 1;
    }
    if (!clock_ok(&s->clock)) {
        snprintf(why, n, "inconsistent clock (k = %lld, t0 = %s, dt = %s, phase = %s)",
                 s->clock.k, LK_REPR(s->clock.t0), LK_REPR(s->clock.dt),
                 LK_REPR(s->clock.phase));
        return 1;
    }
    for (row = 0; row < FW_NVARS; row++) {
        const FwVar *var = &t[row];
        const void *p;
        if (var->type == FW_BOOLEAN) {
            if (s->v.b[var->slot] != fmi2True && s->v.b[var->slot] != fmi2False) {
                snprintf(why, n, "%s = %d is not a Boolean", var->name, (int)s->v.b[var->slot]);
                return 1;
            }
            continue;
        }
        if (var->type == FW_STRING
            && memchr(s->v.s[var->slot], '\0', sizeof s->v.s[var->slot]) == NULL) {
            snprintf(why, n, "%s is not a terminated string", var->name);
            return 1;
        }
        if (var->kind == FW_CONSTANT && var->type == FW_INTEGER
            && s->v.i[var->slot] != (fmi2Integer)var->start) {
            snprintf(why, n, "constant %s = %d differs from %d", var->name,
                     (int)s->v.i[var->slot], (int)var->start);
            return 1;
        }
        p = var->type == FW_REAL ? (const void *)&s->v.r[var->slot]
          : var->type == FW_INTEGER ? (const void *)&s->v.i[var->slot]
          : (const void *)s->v.s[var->slot];
        if (value_ok(var, p, why, n))
            return 1;
    }
    return model_check_state(inst, &s->clock, &s->v, &s->state, why, n) != 0;
}

FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    FwInstance *inst = open_call(instance, "fmi3GetFMUState", M_ANY);
    Snapshot *s;
    if (inst == NULL)
        return fmi3Error;
    if (FMUState == NULL) {
        say(inst, fmi3Error, "fmi3GetFMUState refused: NULL FMUState pointer");
        return fmi3Error;
    }
    s = (Snapshot *)*FMUState;
    if (s != NULL && s->h.magic != SNAP_MAGIC) {
        say(inst, fmi3Error, "fmi3GetFMUState refused: *FMUState is neither NULL nor a state "
            "of this FMU");
        return fmi3Error;
    }
    if (s == NULL && (s = (Snapshot *)calloc(1, sizeof *s)) == NULL) {
        say(inst, fmi3Error, "fmi3GetFMUState: out of memory");
        return fmi3Error;
    }
    take_snapshot(s, inst);
    *FMUState = s;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    char why[FW_MSG_MAX];
    FwInstance *inst = open_call(instance, "fmi3SetFMUState", M_ANY);
    const Snapshot *s = (const Snapshot *)FMUState;
    if (inst == NULL)
        return fmi3Error;
    if (s == NULL) {
        say(inst, fmi3Error, "fmi3SetFMUState refused: NULL state; the instance is unchanged");
        return fmi3Error;
    }
    if (snapshot_ok(inst, s, why, sizeof why)) {
        say(inst, fmi3Error, "fmi3SetFMUState refused: %s; the instance is unchanged", why);
        return fmi3Error;
    }
    inst->clock = s->clock;
    memcpy(&inst->v, &s->v, sizeof inst->v);
    memcpy(&inst->state, &s->state, sizeof inst->state);
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    FwInstance *inst = open_call(instance, "fmi3FreeFMUState", M_ANY);
    Snapshot *s;
    if (inst == NULL)
        return fmi3Error;
    if (FMUState == NULL) {
        say(inst, fmi3Error, "fmi3FreeFMUState refused: NULL FMUState pointer");
        return fmi3Error;
    }
    s = (Snapshot *)*FMUState;
    if (s == NULL)
        return fmi3OK;
    if (s->h.magic != SNAP_MAGIC) {
        say(inst, fmi3Error, "fmi3FreeFMUState refused: not a state of this FMU%s",
            s->h.magic == SNAP_FREED ? " (already freed)" : "");
        return fmi3Error;
    }
    s->h.magic = SNAP_FREED;
    free(s);
    *FMUState = NULL;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                                  size_t *size)
{
    FwInstance *inst = open_call(instance, "fmi3SerializedFMUStateSize", M_ANY);
    if (inst == NULL)
        return fmi3Error;
    if (FMUState == NULL || size == NULL) {
        say(inst, fmi3Error, "fmi3SerializedFMUStateSize refused: NULL %s",
            FMUState == NULL ? "state" : "size pointer");
        return fmi3Error;
    }
    if (((const Snapshot *)FMUState)->h.magic != SNAP_MAGIC) {
        say(inst, fmi3Error, "fmi3SerializedFMUStateSize refused: not a state of this FMU");
        return fmi3Error;
    }
    *size = sizeof(Snapshot);
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                             fmi3Byte serializedState[], size_t size)
{
    char why[FW_MSG_MAX];
    FwInstance *inst = open_call(instance, "fmi3SerializeFMUState", M_ANY);
    if (inst == NULL)
        return fmi3Error;
    if (FMUState == NULL || serializedState == NULL) {
        say(inst, fmi3Error, "fmi3SerializeFMUState refused: NULL %s",
            FMUState == NULL ? "state" : "buffer");
        return fmi3Error;
    }
    if (size < sizeof(Snapshot)) {
        say(inst, fmi3Error, "fmi3SerializeFMUState refused: buffer of %lu bytes, the state "
            "needs %lu (fmi3SerializedFMUStateSize)", (unsigned long)size,
            (unsigned long)sizeof(Snapshot));
        return fmi3Error;
    }
    if (snapshot_ok(inst, (const Snapshot *)FMUState, why, sizeof why)) {
        say(inst, fmi3Error, "fmi3SerializeFMUState refused: %s", why);
        return fmi3Error;
    }
    memcpy(serializedState, FMUState, sizeof(Snapshot));   /* the state's bytes, no more */
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance instance,
                                               const fmi3Byte serializedState[], size_t size,
                                               fmi3FMUState *FMUState)
{
    char why[FW_MSG_MAX];
    FwInstance *inst = open_call(instance, "fmi3DeserializeFMUState", M_ANY);
    Snapshot *s, *old;
    if (inst == NULL)
        return fmi3Error;
    if (serializedState == NULL || FMUState == NULL) {
        say(inst, fmi3Error, "fmi3DeserializeFMUState refused: NULL %s",
            serializedState == NULL ? "buffer" : "FMUState pointer");
        return fmi3Error;
    }
    if (size != sizeof(Snapshot)) {
        say(inst, fmi3Error, "fmi3DeserializeFMUState refused: %lu bytes, a state of this FMU "
            "has %lu%s", (unsigned long)size, (unsigned long)sizeof(Snapshot),
            size < sizeof(Snapshot) ? " (truncated)" : "");
        return fmi3Error;
    }
    if ((s = (Snapshot *)calloc(1, sizeof *s)) == NULL) {
        say(inst, fmi3Error, "fmi3DeserializeFMUState: out of memory");
        return fmi3Error;
    }
    memcpy(s, serializedState, sizeof *s);
    if (snapshot_ok(inst, s, why, sizeof why)) {
        free(s);
        say(inst, fmi3Error, "fmi3DeserializeFMUState refused: %s", why);
        return fmi3Error;
    }
    old = (Snapshot *)*FMUState;
    if (old != NULL && old->h.magic == SNAP_MAGIC) {
        memcpy(old, s, sizeof *s);          /* the host's state, updated in place */
        free(s);
    } else {
        *FMUState = s;
    }
    return fmi3OK;
}

/* ================================================================== not provided */

#define NO_DERIVATIVES "this FMU provides no partial derivatives " \
                       "(providesDirectionalDerivatives=false, providesAdjointDerivatives=false)"

FMI3_Export fmi3Status fmi3GetDirectionalDerivative(
    fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative", NO_DERIVATIVES);
}

FMI3_Export fmi3Status fmi3GetAdjointDerivative(
    fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", NO_DERIVATIVES);
}

#define NO_CONFIGURATION "this FMU has no structural parameters (no Configuration Mode)"

FMI3_Export fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterConfigurationMode", NO_CONFIGURATION);
}

FMI3_Export fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3ExitConfigurationMode", NO_CONFIGURATION);
}

FMI3_Export fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance,
                                              const fmi3ValueReference valueReferences[],
                                              size_t nValueReferences, fmi3Float64 intervals[],
                                              fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                               const fmi3ValueReference valueReferences[],
                                               size_t nValueReferences, fmi3UInt64 counters[],
                                               fmi3UInt64 resolutions[],
                                               fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetShiftDecimal(fmi3Instance instance,
                                           const fmi3ValueReference valueReferences[],
                                           size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetShiftFraction(fmi3Instance instance,
                                            const fmi3ValueReference valueReferences[],
                                            size_t nValueReferences, fmi3UInt64 counters[],
                                            fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance,
                                              const fmi3ValueReference valueReferences[],
                                              size_t nValueReferences,
                                              const fmi3Float64 intervals[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                               const fmi3ValueReference valueReferences[],
                                               size_t nValueReferences,
                                               const fmi3UInt64 counters[],
                                               const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetShiftDecimal(fmi3Instance instance,
                                           const fmi3ValueReference valueReferences[],
                                           size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetShiftFraction(fmi3Instance instance,
                                            const fmi3ValueReference valueReferences[],
                                            size_t nValueReferences,
                                            const fmi3UInt64 counters[],
                                            const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

#define NO_EVENTS "this FMU has no Event Mode (hasEventMode=false)"

FMI3_Export fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EvaluateDiscreteStates", "this FMU does not provide it "
                       "(providesEvaluateDiscreteStates=false)");
}

FMI3_Export fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance,
                                                fmi3Boolean *discreteStatesNeedUpdate,
                                                fmi3Boolean *terminateSimulation,
                                                fmi3Boolean *nominalsOfContinuousStatesChanged,
                                                fmi3Boolean *valuesOfContinuousStatesChanged,
                                                fmi3Boolean *nextEventTimeDefined,
                                                fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates", NO_EVENTS);
}

/* Model Exchange: never instantiated, so no instance reaches these; refused all the same. */
#define NO_ME "this FMU implements co-simulation only (no Model Exchange)"

FMI3_Export fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterContinuousTimeMode", NO_ME);
}

FMI3_Export fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                                   fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi3Boolean *enterEventMode,
                                                   fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep", NO_ME);
}

FMI3_Export fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return unsupported(instance, "fmi3SetTime", NO_ME);
}

FMI3_Export fmi3Status fmi3SetContinuousStates(fmi3Instance instance,
                                               const fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates", NO_ME);
}

FMI3_Export fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance,
                                                         fmi3Float64 derivatives[],
                                                         size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives", NO_ME);
}

FMI3_Export fmi3Status fmi3GetEventIndicators(fmi3Instance instance,
                                              fmi3Float64 eventIndicators[],
                                              size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators", NO_ME);
}

FMI3_Export fmi3Status fmi3GetContinuousStates(fmi3Instance instance,
                                               fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates", NO_ME);
}

FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance,
                                                         fmi3Float64 nominals[],
                                                         size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates", NO_ME);
}

FMI3_Export fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance,
                                                      size_t *nEventIndicators)
{
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators", NO_ME);
}

FMI3_Export fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance,
                                                       size_t *nContinuousStates)
{
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates", NO_ME);
}

FMI3_Export fmi3Status fmi3ActivateModelPartition(fmi3Instance instance,
                                                  fmi3ValueReference clockReference,
                                                  fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", "this FMU implements "
                       "co-simulation only (no Scheduled Execution)");
}

/* ================================================================== co-simulation */

FMI3_Export fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterStepMode", "without Event Mode the FMU is in Step "
                       "Mode after fmi3ExitInitializationMode (hasEventMode=false)");
}

FMI3_Export fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                                const fmi3ValueReference valueReferences[],
                                                size_t nValueReferences,
                                                const fmi3Int32 orders[], fmi3Float64 values[],
                                                size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", "this FMU provides no output "
                       "derivatives (maxOutputDerivativeOrder=0)");
}

/* A finite input outside its declared range becomes NaN (FW_INPUT_INVALID, the default) or
 * its nearest bound (FW_INPUT_CLAMP), as in the FMI 2.0 build; a warning names the first five
 * when the set of such inputs changes, an info line when they are back. 1 if any was. */
#ifndef FW_INPUT_POLICY
#define FW_INPUT_POLICY FW_INPUT_INVALID
#endif
static int police_inputs(FwInstance *inst)
{
    const FwVar *t = fw_var_table();
    unsigned row, bad = 0, first[5] = {0, 0, 0, 0, 0};
    double was[5] = {0.0, 0.0, 0.0, 0.0, 0.0};
    unsigned kept;
    for (row = 0; row < FW_NVARS; row++) {
        const FwVar *var = &t[row];
        fmi2Real *x = &inst->v.r[var->slot];
        if (var->kind != FW_INPUT || var->type != FW_REAL || !isfinite(*x)
            || ((!var->has_min || *x >= var->min) && (!var->has_max || *x <= var->max)))
            continue;
        if (bad < 5) {
            first[bad] = row;
            was[bad] = *x;
        }
        bad++;
        *x = FW_INPUT_POLICY == FW_INPUT_CLAMP
            ? ((var->has_min && *x < var->min) ? var->min : var->max) : NAN;
    }
    kept = bad < 5 ? bad : 5;
    if (bad != inst->range_bad_n || memcmp(first, inst->range_bad_vr, kept * sizeof first[0])) {
        if (bad) {
            char list[FW_MSG_MAX];
            size_t used = 0;
            unsigned j;
            list[0] = '\0';
            for (j = 0; j < kept && used < sizeof list; j++) {
                int k = snprintf(list + used, sizeof list - used, "%s%s = %s", j ? ", " : "",
                                 t[first[j]].name, LK_REPR(was[j]));
                if (k > 0)
                    used += (size_t)k;
            }
            say(inst, fmi3Warning, "inputs %s: %s%s", FW_INPUT_POLICY == FW_INPUT_CLAMP
                ? "clamped to their declared range"
                : "outside their declared range, taken as invalid (not measured)", list,
                bad > 5 ? ", ..." : "");
        } else {
            say(inst, fmi3OK, "inputs back inside their declared range");
        }
    }
    inst->range_bad_n = bad;
    memcpy(inst->range_bad_vr, first, kept * sizeof first[0]);
    return bad != 0;
}

/* One piece [phase, to] of sample interval k, `len` long (model.h): a whole interval is
 * model_step; a part is model_advance (continuous models) or, for a sampled model, its
 * sample when the piece starts at the instant and nothing otherwise. */
static fmi2Status piece(FwInstance *inst, double to, double len, char *why, size_t n)
{
    const double dt = inst->clock.dt;
    const int starts = inst->clock.phase == 0.0;
    fmi2Status st = fmi2OK;
    why[0] = '\0';
    if (starts && to == dt) {
        st = model_step(inst, why, n);
    } else {
#ifdef MODEL_HAS_ADVANCE
        st = model_advance(inst, to, len, why, n);
#else
        (void)len;
        if (starts)
            st = model_step(inst, why, n);
#endif
    }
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

/* A hook's refusal during fmi3DoStep: Discard leaves the instance in Step Mode after a
 * discarded step (terminateSimulation), Error in the error state. */
static fmi3Status step_refused(FwInstance *inst, fmi2Status st, fmi3Boolean *terminate)
{
    inst->clock.mode = st == fmi2Discard ? FW_MODE_STEP_FAILED : FW_MODE_ERROR;
    *terminate = fmi3True;
    mark_refused(inst, 1);
    return st == fmi2Discard ? fmi3Discard : fmi3Error;
}

FMI3_Export fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                                  fmi3Float64 communicationStepSize,
                                  fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                  fmi3Boolean *eventHandlingNeeded,
                                  fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                                  fmi3Float64 *lastSuccessfulTime)
{
    char why[FW_MSG_MAX];
    FwInstance *inst = open_call(instance, "fmi3DoStep", FW_MODE_STEP_COMPLETE);
    const double h = communicationStepSize;
    double dt, tol, end, rest, counted;
    fmi3Status result = fmi3OK;
    fmi2Status st;
    long crossed, j;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL)
        return fmi3Error;
    mark_refused(inst, 0);
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL
        || lastSuccessfulTime == NULL) {
        say(inst, fmi3Error, "fmi3DoStep refused: NULL eventHandlingNeeded, "
            "terminateSimulation, earlyReturn or lastSuccessfulTime pointer");
        mark_refused(inst, 1);
        return fmi3Error;
    }
    *eventHandlingNeeded = *terminateSimulation = *earlyReturn = fmi3False;
    *lastSuccessfulTime = fw_time(inst);
    dt = inst->clock.dt;
    tol = FW_TIME_TOL * dt;
    if (!isfinite(currentCommunicationPoint)) {
        say(inst, fmi3Error, "fmi3DoStep refused: currentCommunicationPoint = %s is not "
            "finite", LK_REPR(currentCommunicationPoint));
        mark_refused(inst, 1);
        return fmi3Error;
    }
    if (!(isfinite(h) && h > 0.0)) {
        say(inst, fmi3Error, "fmi3DoStep refused: communication step %s s must be finite and "
            "> 0", LK_REPR(h));
        mark_refused(inst, 1);
        return fmi3Error;
    }
    end = inst->clock.phase + h;                /* from the last sample instant */
    if (!(end / dt <= (double)FW_MAX_SUBSTEPS + 0.5)) {
        say(inst, fmi3Error, "fmi3DoStep refused: communication step %s s crosses %s sample "
            "intervals of dt = %s s, at most %ld are taken in one call", LK_REPR(h),
            LK_REPR(end / dt), LK_REPR(dt), (long)FW_MAX_SUBSTEPS);
        mark_refused(inst, 1);
        return fmi3Error;
    }
    /* the sample instants reached (one within tol of the end is reached) and the part of
     * the last interval after them: the FMI 2.0 build's cut, piece for piece */
    crossed = (long)floor((end + tol) / dt);
    rest = crossed > 0 ? end - (double)crossed * dt : end;
    if (crossed > 0 && rest <= tol)
        rest = 0.0;
    if (rest >= dt - tol) {
        crossed++;
        rest = 0.0;
    }
    counted = fw_time(inst);
    if (fabs(currentCommunicationPoint - counted) > 1e-6 * fmax(fabs(counted), 1.0)) {
        say(inst, fmi3Warning, "fmi3DoStep: the step starts at t = %s s, %lld steps of dt "
            "counted from t0 (and %s s) give %s s; using the counted time",
            LK_REPR(currentCommunicationPoint), inst->clock.k, LK_REPR(inst->clock.phase),
            LK_REPR(counted));
        result = fmi3Warning;
    }
    if (police_inputs(inst))
        result = fmi3Warning;
    if (inst->clock.tuning_dirty) {
        why[0] = '\0';
        inst->clock.tuning_dirty = 0;
        st = model_tunables_changed(inst, why, sizeof why);
        if (st > fmi2Warning) {
            say(inst, st == fmi2Discard ? fmi3Discard : fmi3Error, "fmi3DoStep: tunable "
                "parameters not applied: %s", why);
            return step_refused(inst, st, terminateSimulation);
        }
        if (st == fmi2Warning) {
            if (why[0])
                say(inst, fmi3Warning, "%s", why);
            result = fmi3Warning;
        }
    }
    for (j = 0; j <= crossed; j++) {
        double to, len;
        if (j < crossed) {
            to = dt;
            len = (j == 0 && crossed == 1 && rest == 0.0) ? h : dt - inst->clock.phase;
        } else if (rest > 0.0) {
            to = rest;
            len = crossed == 0 ? h : rest;
        } else {
            break;
        }
        st = piece(inst, to, len, why, sizeof why);
        if (st > fmi2Warning) {
            say(inst, st == fmi2Discard ? fmi3Discard : fmi3Error, "fmi3DoStep: the model "
                "step at t = %s s failed: %s", LK_REPR(fw_time(inst)), why);
            *lastSuccessfulTime = fw_time(inst);
            return step_refused(inst, st, terminateSimulation);
        }
        if (st == fmi2Warning) {
            if (why[0])
                say(inst, fmi3Warning, "%s", why);
            result = fmi3Warning;
        }
    }
    *lastSuccessfulTime = fw_time(inst);
    return result;
}
