/*
 * lanekeep native FMI 2.0 co-simulation framework: every fmi2 function of the common and
 * co-simulation interfaces (Model Exchange is not implemented and is refused at
 * fmi2Instantiate). See fmi2_framework.h for what the framework owns, model.h for the hooks.
 *
 * Contract (DESIGN.md, issues 11 and 12):
 * - every function checks the instance, its FMI state and its arguments; a refusal returns
 *   fmi2Error (wrong state, NULL pointer, unknown or wrong-type value reference, a write to an
 *   output/local/constant, a bad step size) or fmi2Discard (a parameter out of its declared
 *   range or non-finite, a fixed parameter after initialisation, a model's own check) and
 *   logs the reason whatever loggingOn says; a refused call changes nothing (a set call is
 *   refused as a whole);
 * - fmi2DoStep takes any step h (finite, > 0, at most FW_MAX_SUBSTEPS sample intervals): it
 *   is cut at the sample instants t0 + k dt it crosses (model.h says what each piece does);
 *   time is t0 + k dt + phase, k counted, phase < dt the offset in the current interval, an
 *   instant within 1e-9 dt of a sample instant is that instant (issue 20);
 * - an FMU state (get/set/serialise) is a snapshot with a header (magic, format version,
 *   GUID, sizes, checksum) that is validated completely, values and model state included,
 *   before anything is changed.
 */
#include "model.h"
#include "lk_repr.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define FW_INSTANCE_MAGIC 0x4C4B4657u   /* "LKFW" */
#define FW_STATE_MAGIC 0x4C4B5354u      /* "LKST" */
#define FW_STATE_FREED 0x46524545u      /* "FREE" */
#define FW_STATE_VERSION 2u      /* 2: the clock's phase (issue 20) */
#define FW_GUID_MAX 64

/* compile-time checks of the generated table and the configuration */
typedef char fw_guid_fits[(sizeof(FW_GUID) <= FW_GUID_MAX) ? 1 : -1];
typedef char fw_substeps_sane[(FW_MAX_SUBSTEPS > 0 && FW_MAX_SUBSTEPS < 2000000000L) ? 1 : -1];

#define ALL_MODES (FW_MODE_INSTANTIATED | FW_MODE_INIT | FW_MODE_STEP_COMPLETE | \
                   FW_MODE_STEP_FAILED | FW_MODE_TERMINATED | FW_MODE_ERROR)
#define GET_MODES (FW_MODE_INIT | FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED | \
                   FW_MODE_TERMINATED | FW_MODE_ERROR)
#define SET_MODES (FW_MODE_INSTANTIATED | FW_MODE_INIT | FW_MODE_STEP_COMPLETE)

/* ------------------------------------------------------------------ logging */

enum { CAT_WARNING = 0, CAT_DISCARD, CAT_ERROR, CAT_FATAL, CAT_ALL, N_CATEGORIES };

static const char *category_name(int cat)
{
    switch (cat) {
    case CAT_WARNING: return "logStatusWarning";
    case CAT_DISCARD: return "logStatusDiscard";
    case CAT_ERROR: return "logStatusError";
    case CAT_FATAL: return "logStatusFatal";
    default: return "logAll";
    }
}

static int status_category(fmi2Status st)
{
    switch (st) {
    case fmi2Warning: return CAT_WARNING;
    case fmi2Discard: return CAT_DISCARD;
    case fmi2Error: return CAT_ERROR;
    case fmi2Fatal: return CAT_FATAL;
    default: return CAT_ALL;
    }
}

/* Hand `text` to the host's logger as its format string, every '%' doubled and no
 * variadic argument: a host that formats it (printf-style, as FMI 2.0 section 2.1.5 says
 * the message is) prints `text`, and a host that cannot read C varargs (a ctypes or JNA
 * callback, FMPy without its C proxy) still receives the whole message, not "%s". The
 * pythonfmu flavor escapes its messages the same way. */
static void emit(const fmi2CallbackFunctions *cb, fmi2String name, fmi2Status st,
                 fmi2String category, const char *text)
{
    char esc[2 * FW_MSG_MAX + 1];
    size_t i = 0;
    for (; *text != '\0' && i + 2 < sizeof esc; text++) {
        if (*text == '%')
            esc[i++] = '%';
        esc[i++] = *text;
    }
    esc[i] = '\0';
    cb->logger(cb->componentEnvironment, name, st, category, esc);
}

/* Log through the host's logger: warnings, discards and errors always, the rest only with
 * loggingOn and the logAll category enabled. */
static void logmsg(FwInstance *inst, fmi2Status st, const char *fmt, ...)
{
    char buf[FW_MSG_MAX];
    va_list ap;
    int cat = status_category(st);
    if (inst == NULL || inst->cb.logger == NULL)
        return;
    if (cat == CAT_ALL && !(inst->logging_on && (inst->log_mask & (1u << CAT_ALL))))
        return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    emit(&inst->cb, inst->name, st, category_name(cat), buf);
}

void fw_log(void *env, int level, const char *msg)
{
    FwInstance *inst = (FwInstance *)env;
    fmi2Status st = level >= FW_LOG_ERROR ? fmi2Error
                  : level == FW_LOG_WARNING ? fmi2Warning : fmi2OK;
    if (inst == NULL || inst->magic != FW_INSTANCE_MAGIC || msg == NULL)
        return;
    logmsg(inst, st, "%s", msg);
}

double fw_time(const FwInstance *inst)
{
    if (inst == NULL)
        return 0.0;
    return inst->clock.t0 + (double)inst->clock.k * inst->clock.dt + inst->clock.phase;
}

static const char *mode_name(int mode)
{
    switch (mode) {
    case FW_MODE_INSTANTIATED: return "instantiated";
    case FW_MODE_INIT: return "initializationMode";
    case FW_MODE_STEP_COMPLETE: return "stepComplete";
    case FW_MODE_STEP_FAILED: return "stepFailed";
    case FW_MODE_TERMINATED: return "terminated";
    case FW_MODE_ERROR: return "error";
    default: return "unknown";
    }
}

static const char *type_name(FwType t)
{
    switch (t) {
    case FW_REAL: return "Real";
    case FW_INTEGER: return "Integer";
    case FW_BOOLEAN: return "Boolean";
    default: return "String";
    }
}

/* The instance behind c if it is alive and in one of the allowed modes, else NULL (the
 * refusal is logged when the instance is alive). */
static FwInstance *enter(fmi2Component c, const char *fname, int allowed)
{
    FwInstance *inst = (FwInstance *)c;
    if (inst == NULL || inst->magic != FW_INSTANCE_MAGIC)
        return NULL;
    if (!(inst->clock.mode & allowed)) {
        char list[256] = "";
        int m;
        for (m = 1; m <= FW_MODE_ERROR; m <<= 1) {
            if (allowed & m) {
                if (list[0])
                    strcat(list, ", ");
                strcat(list, mode_name(m));
            }
        }
        logmsg(inst, fmi2Error, "%s refused: not allowed in state %s (allowed: %s)", fname,
               mode_name(inst->clock.mode), list);
        return NULL;
    }
    return inst;
}

static void set_refused(FwInstance *inst, int flag)
{
#ifdef FW_I_last_set_refused
    inst->v.i[FW_I_last_set_refused] = flag;
#else
    (void)inst;
    (void)flag;
#endif
}

/* ------------------------------------------------------------------ values */

static size_t bounded_len(const char *s, size_t max)
{
    size_t n = 0;
    while (n <= max && s[n] != '\0')
        n++;
    return n;                       /* max + 1 means "longer than max" */
}

static void values_to_start(FwValues *v)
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
            size_t len = bounded_len(t[vr].start_str, FW_STRING_MAX);
            if (len > FW_STRING_MAX)
                len = FW_STRING_MAX;
            memcpy(v->s[t[vr].slot], t[vr].start_str, len);
            v->s[t[vr].slot][len] = '\0';
            break;
        }
        }
    }
}

static void reset_instance(FwInstance *inst)
{
    values_to_start(&inst->v);
    memset(&inst->clock, 0, sizeof inst->clock);
    inst->clock.mode = FW_MODE_INSTANTIATED;
    inst->range_bad_n = 0;
    model_reset(inst);                      /* the model zeroes its state (model.h) */
}

/* Is the value acceptable for the variable by the table (range, finiteness)? 0 yes, else the
 * reason is written to why. Used for writes and for restored states. */
static int check_range(const FwVar *var, const void *value, char *why, size_t n)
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
        if (bounded_len(s, FW_STRING_MAX) > FW_STRING_MAX) {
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
    if (check_range(var, value, why, n))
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
    FwInstance *inst = enter(c, fname, SET_MODES);
    fmi2Status worst = fmi2OK;
    const FwVar *table = fw_var_table();
    size_t i;
    if (inst == NULL)
        return fmi2Error;
    set_refused(inst, 0);
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        logmsg(inst, fmi2Error, "%s refused: NULL value reference or value array", fname);
        set_refused(inst, 1);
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
            logmsg(inst, st, "%s: %s", fname, why);
            if (st > worst)
                worst = st;
        }
    }
    if (worst != fmi2OK) {
        if (nvr > 1)
            logmsg(inst, worst, "%s: the call is refused as a whole, no value was changed",
                   fname);
        set_refused(inst, 1);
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
    FwInstance *inst = enter(c, fname, GET_MODES);
    const FwVar *t = fw_var_table();        /* once: it is in another compilation unit */
    size_t i;
    if (inst == NULL)
        return fmi2Error;
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        logmsg(inst, fmi2Error, "%s refused: NULL value reference or value array", fname);
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {             /* validate first: nothing written if refused */
        if (vr[i] >= FW_NVARS) {
            logmsg(inst, fmi2Error, "%s: value reference %u refused: this FMU has value "
                   "references 0..%d", fname, (unsigned)vr[i], FW_NVARS - 1);
            return fmi2Error;
        }
        if (t[vr[i]].type != type) {
            logmsg(inst, fmi2Error, "%s: value reference %u refused: '%s' is a %s variable, "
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

/* ------------------------------------------------------------------ resource URI */

static int hexval(char ch)
{
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* file:///p, file://localhost/p or file:/p, percent-decoded, into out; 0 on success, else
 * the reason in why. The result must be an existing folder. */
static int resource_folder(const char *uri, char *out, size_t outsize, char *why, size_t n)
{
    const char *p;
    size_t len = 0;
    struct stat st;
    if (uri == NULL) {
        snprintf(why, n, "no resource location (NULL): the FMU's resources folder is needed");
        return 1;
    }
    if (strncmp(uri, "file:", 5) != 0) {
        snprintf(why, n, "resource location '%.300s' refused: only file: URIs are supported",
                 uri);
        return 1;
    }
    p = uri + 5;
    if (p[0] == '/' && p[1] == '/') {
        p += 2;
        if (strncmp(p, "localhost/", 10) == 0)
            p += 9;
        else if (p[0] != '/') {
            snprintf(why, n, "resource location '%.300s' refused: a remote host is not "
                     "supported", uri);
            return 1;
        }
    }
    if (p[0] != '/') {
        snprintf(why, n, "resource location '%.300s' refused: not an absolute file URI", uri);
        return 1;
    }
#ifdef _WIN32
    if (((p[1] >= 'A' && p[1] <= 'Z') || (p[1] >= 'a' && p[1] <= 'z')) && p[2] == ':')
        p++;                                /* file:///C:/dir -> C:/dir */
#endif
    for (; *p; p++) {
        char ch = *p;
        if (ch == '%') {
            int hi = hexval(p[1]), lo = hi < 0 ? -1 : hexval(p[2]);
            if (hi < 0 || lo < 0 || (hi == 0 && lo == 0)) {
                snprintf(why, n, "resource location '%.300s' refused: bad %%-escape", uri);
                return 1;
            }
            ch = (char)(hi * 16 + lo);
            p += 2;
        }
        if (len + 1 >= outsize) {
            snprintf(why, n, "resource location refused: longer than %d bytes", FW_PATH_MAX);
            return 1;
        }
        out[len++] = ch;
    }
    while (len > 1 && out[len - 1] == '/')
        len--;
    out[len] = '\0';
    if (stat(out, &st) != 0 || !S_ISDIR(st.st_mode)) {
        snprintf(why, n, "resource location '%.300s' refused: '%.300s' is not a folder", uri,
                 out);
        return 1;
    }
    {   /* the FMU's resources folder is named resources (FMPy extracts only binaries/ and
         * resources/ for simulate_fmu, so nothing beside it can be required) */
        const char *base = strrchr(out, '/'), *back = strrchr(out, '\\');
        if (back != NULL && (base == NULL || back > base))
            base = back;
        base = base != NULL ? base + 1 : out;
        if (strcmp(base, "resources") != 0) {
            snprintf(why, n, "resource location '%.300s' refused: not an FMU's resources "
                     "folder (a folder named resources)", uri);
            return 1;
        }
    }
    return 0;
}

/* ------------------------------------------------------------------ common functions */

FMI2_Export
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

FMI2_Export
const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    FwInstance *inst = enter(c, "fmi2SetDebugLogging", ALL_MODES);
    unsigned mask;
    size_t i;
    if (inst == NULL)
        return fmi2Error;
    if (nCategories == 0) {
        inst->logging_on = loggingOn ? 1 : 0;
        inst->log_mask = (1u << N_CATEGORIES) - 1u;
        return fmi2OK;
    }
    if (categories == NULL) {
        logmsg(inst, fmi2Error, "fmi2SetDebugLogging refused: NULL categories");
        return fmi2Error;
    }
    mask = inst->logging_on ? inst->log_mask : 0u;
    for (i = 0; i < nCategories; i++) {
        int cat, found = -1;
        if (categories[i] == NULL) {
            logmsg(inst, fmi2Error, "fmi2SetDebugLogging refused: category %u is NULL",
                   (unsigned)i);
            return fmi2Error;
        }
        for (cat = 0; cat < N_CATEGORIES; cat++)
            if (strcmp(categories[i], category_name(cat)) == 0)
                found = cat;
        if (found < 0) {
            logmsg(inst, fmi2Error, "fmi2SetDebugLogging refused: unknown log category "
                   "'%.200s'", categories[i]);
            return fmi2Error;
        }
        if (loggingOn)
            mask |= 1u << found;
        else
            mask &= ~(1u << found);
    }
    inst->log_mask = mask;
    inst->logging_on = mask != 0u;
    return fmi2OK;
}

FMI2_Export
fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    char why[FW_MSG_MAX];
    char msg[FW_MSG_MAX + 64];
    char path[FW_PATH_MAX + 1];
    const char *name = instanceName ? instanceName : "?";
    FwInstance *inst;
    size_t len;
    (void)visible;
    if (functions == NULL || functions->logger == NULL)
        return NULL;                        /* nobody to tell why */
#define REFUSE_INSTANTIATE(...) do { \
        snprintf(msg, sizeof msg, __VA_ARGS__); \
        emit(functions, name, fmi2Error, "logStatusError", msg); \
        return NULL; } while (0)
    if (instanceName == NULL)
        REFUSE_INSTANTIATE("fmi2Instantiate refused: NULL instance name");
    if (fmuType != fmi2CoSimulation)
        REFUSE_INSTANTIATE("fmi2Instantiate refused: %s implements co-simulation only "
                           "(fmuType %d is not fmi2CoSimulation)", FW_MODEL_IDENTIFIER,
                           (int)fmuType);
    if (fmuGUID == NULL || strcmp(fmuGUID, FW_GUID) != 0)
        REFUSE_INSTANTIATE("fmi2Instantiate refused: GUID '%.100s' is not this FMU's (%s)",
                           fmuGUID ? fmuGUID : "(NULL)", FW_GUID);
    if (resource_folder(fmuResourceLocation, path, sizeof path, why, sizeof why) != 0)
        REFUSE_INSTANTIATE("fmi2Instantiate refused: %s", why);
    inst = (FwInstance *)calloc(1, sizeof *inst);
    if (inst == NULL)
        REFUSE_INSTANTIATE("fmi2Instantiate refused: out of memory (%lu bytes)",
                           (unsigned long)sizeof(FwInstance));
#undef REFUSE_INSTANTIATE
    inst->magic = FW_INSTANCE_MAGIC;
    inst->cb = *functions;
    len = bounded_len(instanceName, FW_NAME_MAX);
    if (len > FW_NAME_MAX)
        len = FW_NAME_MAX;
    memcpy(inst->name, instanceName, len);
    inst->name[len] = '\0';
    memcpy(inst->resources, path, strlen(path) + 1);
    inst->logging_on = loggingOn ? 1 : 0;
    inst->log_mask = (1u << N_CATEGORIES) - 1u;
    reset_instance(inst);
    logmsg(inst, fmi2OK, "instantiated %s (%lu bytes), resources in %s", FW_MODEL_IDENTIFIER,
           (unsigned long)sizeof(FwInstance), inst->resources);
    return inst;
}

FMI2_Export
void fmi2FreeInstance(fmi2Component c)
{
    FwInstance *inst = (FwInstance *)c;
    if (inst == NULL || inst->magic != FW_INSTANCE_MAGIC)
        return;
    inst->magic = 0;
    free(inst);
}

FMI2_Export
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    FwInstance *inst = enter(c, "fmi2SetupExperiment", FW_MODE_INSTANTIATED);
    if (inst == NULL)
        return fmi2Error;
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0.0)) {
        logmsg(inst, fmi2Error, "fmi2SetupExperiment refused: tolerance = %s must be "
               "finite and > 0", LK_REPR(tolerance));
        return fmi2Error;
    }
    if (!isfinite(startTime)) {
        logmsg(inst, fmi2Error, "fmi2SetupExperiment refused: startTime = %s must be "
               "finite", LK_REPR(startTime));
        return fmi2Error;
    }
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)) {
        logmsg(inst, fmi2Error, "fmi2SetupExperiment refused: stopTime = %s must be finite "
               "and >= startTime = %s", LK_REPR(stopTime), LK_REPR(startTime));
        return fmi2Error;
    }
    inst->clock.t0 = startTime;
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    FwInstance *inst = enter(c, "fmi2EnterInitializationMode", FW_MODE_INSTANTIATED);
    if (inst == NULL)
        return fmi2Error;
    inst->clock.mode = FW_MODE_INIT;
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    char why[FW_MSG_MAX] = "";
    FwInstance *inst = enter(c, "fmi2ExitInitializationMode", FW_MODE_INIT);
    fmi2Status st;
    double dt;
    if (inst == NULL)
        return fmi2Error;
    dt = model_dt(inst);
    if (!(isfinite(dt) && dt > 0.0)) {
        logmsg(inst, fmi2Error, "fmi2ExitInitializationMode: the model's dt = %s is not "
               "finite and > 0; the instance cannot run (fmi2Reset to start again)",
               LK_REPR(dt));
        inst->clock.mode = FW_MODE_ERROR;
        return fmi2Error;
    }
    inst->clock.dt = dt;
    inst->clock.k = 0;
    inst->clock.phase = 0.0;
    st = model_setup(inst, why, sizeof why);
    if (st > fmi2Warning) {
        logmsg(inst, fmi2Error, "fmi2ExitInitializationMode: parameters inconsistent, the "
               "model cannot run: %s (fmi2Reset to start again)", why);
        inst->clock.mode = FW_MODE_ERROR;
        return fmi2Error;
    }
    if (st == fmi2Warning && why[0])
        logmsg(inst, fmi2Warning, "%s", why);
    inst->clock.tuning_dirty = 0;
    inst->clock.mode = FW_MODE_STEP_COMPLETE;
    return st;
}

FMI2_Export
fmi2Status fmi2Terminate(fmi2Component c)
{
    FwInstance *inst = enter(c, "fmi2Terminate", FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED);
    if (inst == NULL)
        return fmi2Error;
    inst->clock.mode = FW_MODE_TERMINATED;
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2Reset(fmi2Component c)
{
    FwInstance *inst = enter(c, "fmi2Reset", ALL_MODES);
    if (inst == NULL)
        return fmi2Error;
    reset_instance(inst);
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

/* ------------------------------------------------------------------ FMU state */

typedef struct {
    unsigned magic;
    unsigned version;
    unsigned size;                  /* sizeof(FwSnapshot) */
    unsigned nvars;
    unsigned values_size;           /* sizeof(FwValues) */
    unsigned model_size;            /* sizeof(ModelState) */
    char guid[FW_GUID_MAX];
    unsigned long long checksum;    /* FNV-1a 64 of clock, values and model state */
} FwStateHeader;

typedef struct {
    FwStateHeader h;
    FwClock clock;
    FwValues v;
    ModelState state;
} FwSnapshot;

static unsigned long long fnv1a(const void *data, size_t n)
{
    const unsigned char *p = (const unsigned char *)data;
    unsigned long long h = 1469598103934665603ULL;
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ULL;
    }
    return h;
}

static unsigned long long snapshot_checksum(const FwSnapshot *s)
{
    const unsigned char *start = (const unsigned char *)&s->clock;
    return fnv1a(start, sizeof *s - (size_t)(start - (const unsigned char *)s));
}

static void fill_snapshot(FwSnapshot *s, const FwInstance *inst)
{
    memset(s, 0, sizeof *s);
    s->h.magic = FW_STATE_MAGIC;
    s->h.version = FW_STATE_VERSION;
    s->h.size = (unsigned)sizeof *s;
    s->h.nvars = FW_NVARS;
    s->h.values_size = (unsigned)sizeof(FwValues);
    s->h.model_size = (unsigned)sizeof(ModelState);
    memcpy(s->h.guid, FW_GUID, sizeof(FW_GUID));
    s->clock = inst->clock;
    memcpy(&s->v, &inst->v, sizeof s->v);
    memcpy(&s->state, &inst->state, sizeof s->state);
    s->h.checksum = snapshot_checksum(s);
}

/* Is s a complete, consistent state of this FMU? 0 yes, else the reason. Reads only s. */
static int check_snapshot(FwInstance *inst, const FwSnapshot *s, char *why, size_t n)
{
    const FwVar *t = fw_var_table();
    unsigned vr;
    int mode = s->clock.mode;
    if (s->h.magic != FW_STATE_MAGIC) {
        snprintf(why, n, "not an FMU state of the lanekeep framework%s",
                 s->h.magic == FW_STATE_FREED ? " (it was freed)" : "");
        return 1;
    }
    if (s->h.version != FW_STATE_VERSION) {
        snprintf(why, n, "state format version %u, this FMU reads version %u", s->h.version,
                 FW_STATE_VERSION);
        return 1;
    }
    if (memchr(s->h.guid, '\0', sizeof s->h.guid) == NULL || strcmp(s->h.guid, FW_GUID)) {
        snprintf(why, n, "a state of another FMU (GUID %.64s, this FMU is %s)",
                 memchr(s->h.guid, '\0', sizeof s->h.guid) ? s->h.guid : "unreadable",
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
    if (s->h.checksum != snapshot_checksum(s)) {
        snprintf(why, n, "checksum mismatch: the state was altered or damaged");
        return 1;
    }
    if (mode != FW_MODE_INSTANTIATED && mode != FW_MODE_INIT && mode != FW_MODE_STEP_COMPLETE
        && mode != FW_MODE_STEP_FAILED && mode != FW_MODE_TERMINATED && mode != FW_MODE_ERROR) {
        snprintf(why, n, "unknown FMI state %d", mode);
        return 1;
    }
    if ((s->clock.tuning_dirty != 0 && s->clock.tuning_dirty != 1) || s->clock.k < 0
        || !isfinite(s->clock.t0) || !isfinite(s->clock.dt) || s->clock.dt < 0.0
        || !(s->clock.phase >= 0.0) || (s->clock.phase > 0.0 && !(s->clock.phase < s->clock.dt))
        || ((mode & (FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED | FW_MODE_TERMINATED))
            && !(s->clock.dt > 0.0))) {
        snprintf(why, n, "inconsistent clock (k = %lld, t0 = %s, dt = %s, phase = %s)",
                 s->clock.k, LK_REPR(s->clock.t0), LK_REPR(s->clock.dt),
                 LK_REPR(s->clock.phase));
        return 1;
    }
    for (vr = 0; vr < FW_NVARS; vr++) {
        const FwVar *var = &t[vr];
        char reason[FW_MSG_MAX];
        const void *p = NULL;
        switch (var->type) {
        case FW_REAL: p = &s->v.r[var->slot]; break;
        case FW_INTEGER: p = &s->v.i[var->slot]; break;
        case FW_BOOLEAN:
            if (s->v.b[var->slot] != fmi2True && s->v.b[var->slot] != fmi2False) {
                snprintf(why, n, "%s = %d is not a Boolean", var->name, (int)s->v.b[var->slot]);
                return 1;
            }
            break;
        case FW_STRING:
            if (memchr(s->v.s[var->slot], '\0', sizeof s->v.s[var->slot]) == NULL) {
                snprintf(why, n, "%s is not a terminated string", var->name);
                return 1;
            }
            p = s->v.s[var->slot];
            break;
        }
        if (var->kind == FW_CONSTANT && var->type == FW_INTEGER
            && s->v.i[var->slot] != (fmi2Integer)var->start) {
            snprintf(why, n, "constant %s = %d differs from %d", var->name,
                     (int)s->v.i[var->slot], (int)var->start);
            return 1;
        }
        if (p != NULL && check_range(var, p, reason, sizeof reason)) {
            snprintf(why, n, "%s", reason);
            return 1;
        }
    }
    if (model_check_state(inst, &s->clock, &s->v, &s->state, why, n))
        return 1;
    return 0;
}

static void restore_snapshot(FwInstance *inst, const FwSnapshot *s)
{
    inst->clock = s->clock;
    memcpy(&inst->v, &s->v, sizeof inst->v);
    memcpy(&inst->state, &s->state, sizeof inst->state);
}

FMI2_Export
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    FwInstance *inst = enter(c, "fmi2GetFMUstate", ALL_MODES);
    FwSnapshot *s;
    if (inst == NULL)
        return fmi2Error;
    if (FMUstate == NULL) {
        logmsg(inst, fmi2Error, "fmi2GetFMUstate refused: NULL FMUstate pointer");
        return fmi2Error;
    }
    s = (FwSnapshot *)*FMUstate;
    if (s != NULL && s->h.magic != FW_STATE_MAGIC) {
        logmsg(inst, fmi2Error, "fmi2GetFMUstate refused: *FMUstate is neither NULL nor a "
               "state of this FMU");
        return fmi2Error;
    }
    if (s == NULL) {
        s = (FwSnapshot *)calloc(1, sizeof *s);
        if (s == NULL) {
            logmsg(inst, fmi2Error, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    }
    fill_snapshot(s, inst);
    *FMUstate = s;
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    char why[FW_MSG_MAX];
    FwInstance *inst = enter(c, "fmi2SetFMUstate", ALL_MODES);
    if (inst == NULL)
        return fmi2Error;
    if (FMUstate == NULL) {
        logmsg(inst, fmi2Error, "fmi2SetFMUstate refused: NULL state; the instance is "
               "unchanged");
        return fmi2Error;
    }
    if (check_snapshot(inst, (const FwSnapshot *)FMUstate, why, sizeof why)) {
        logmsg(inst, fmi2Error, "fmi2SetFMUstate refused: %s; the instance is unchanged", why);
        return fmi2Error;
    }
    restore_snapshot(inst, (const FwSnapshot *)FMUstate);
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    FwInstance *inst = enter(c, "fmi2FreeFMUstate", ALL_MODES);
    FwSnapshot *s;
    if (inst == NULL)
        return fmi2Error;
    if (FMUstate == NULL) {
        logmsg(inst, fmi2Error, "fmi2FreeFMUstate refused: NULL FMUstate pointer");
        return fmi2Error;
    }
    s = (FwSnapshot *)*FMUstate;
    if (s == NULL)
        return fmi2OK;
    if (s->h.magic != FW_STATE_MAGIC) {
        logmsg(inst, fmi2Error, "fmi2FreeFMUstate refused: not a state of this FMU%s",
               s->h.magic == FW_STATE_FREED ? " (already freed)" : "");
        return fmi2Error;
    }
    s->h.magic = FW_STATE_FREED;
    free(s);
    *FMUstate = NULL;
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    FwInstance *inst = enter(c, "fmi2SerializedFMUstateSize", ALL_MODES);
    if (inst == NULL)
        return fmi2Error;
    if (FMUstate == NULL || size == NULL) {
        logmsg(inst, fmi2Error, "fmi2SerializedFMUstateSize refused: NULL %s",
               FMUstate == NULL ? "state" : "size pointer");
        return fmi2Error;
    }
    if (((const FwSnapshot *)FMUstate)->h.magic != FW_STATE_MAGIC) {
        logmsg(inst, fmi2Error, "fmi2SerializedFMUstateSize refused: not a state of this FMU");
        return fmi2Error;
    }
    *size = sizeof(FwSnapshot);
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    char why[FW_MSG_MAX];
    FwInstance *inst = enter(c, "fmi2SerializeFMUstate", ALL_MODES);
    if (inst == NULL)
        return fmi2Error;
    if (FMUstate == NULL || serializedState == NULL) {
        logmsg(inst, fmi2Error, "fmi2SerializeFMUstate refused: NULL %s",
               FMUstate == NULL ? "state" : "buffer");
        return fmi2Error;
    }
    if (size < sizeof(FwSnapshot)) {
        logmsg(inst, fmi2Error, "fmi2SerializeFMUstate refused: buffer of %lu bytes, the state "
               "needs %lu (fmi2SerializedFMUstateSize)", (unsigned long)size,
               (unsigned long)sizeof(FwSnapshot));
        return fmi2Error;
    }
    if (check_snapshot(inst, (const FwSnapshot *)FMUstate, why, sizeof why)) {
        logmsg(inst, fmi2Error, "fmi2SerializeFMUstate refused: %s", why);
        return fmi2Error;
    }
    memcpy(serializedState, FMUstate, sizeof(FwSnapshot));   /* exactly the state's bytes */
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    char why[FW_MSG_MAX];
    FwInstance *inst = enter(c, "fmi2DeSerializeFMUstate", ALL_MODES);
    FwSnapshot *s;
    if (inst == NULL)
        return fmi2Error;
    if (serializedState == NULL || FMUstate == NULL) {
        logmsg(inst, fmi2Error, "fmi2DeSerializeFMUstate refused: NULL %s",
               serializedState == NULL ? "buffer" : "FMUstate pointer");
        return fmi2Error;
    }
    if (size != sizeof(FwSnapshot)) {
        logmsg(inst, fmi2Error, "fmi2DeSerializeFMUstate refused: %lu bytes, a state of this "
               "FMU has %lu%s", (unsigned long)size, (unsigned long)sizeof(FwSnapshot),
               size < sizeof(FwSnapshot) ? " (truncated)" : "");
        return fmi2Error;
    }
    s = (FwSnapshot *)calloc(1, sizeof *s);
    if (s == NULL) {
        logmsg(inst, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    memcpy(s, serializedState, sizeof *s);
    if (check_snapshot(inst, s, why, sizeof why)) {
        free(s);
        logmsg(inst, fmi2Error, "fmi2DeSerializeFMUstate refused: %s", why);
        return fmi2Error;
    }
    if (*FMUstate != NULL && ((FwSnapshot *)*FMUstate)->h.magic == FW_STATE_MAGIC) {
        memcpy(*FMUstate, s, sizeof *s);    /* update the host's state in place */
        free(s);
    } else {
        *FMUstate = s;
    }
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    FwInstance *inst = enter(c, "fmi2GetDirectionalDerivative", GET_MODES);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    if (inst != NULL)
        logmsg(inst, fmi2Error, "fmi2GetDirectionalDerivative refused: this FMU does not "
               "provide directional derivatives (providesDirectionalDerivative=false)");
    return fmi2Error;
}

/* ------------------------------------------------------------------ co-simulation */

FMI2_Export
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    FwInstance *inst = enter(c, "fmi2SetRealInputDerivatives", SET_MODES);
    (void)vr; (void)nvr; (void)order; (void)value;
    if (inst != NULL)
        logmsg(inst, fmi2Error, "fmi2SetRealInputDerivatives refused: this FMU does not "
               "interpolate inputs (canInterpolateInputs=false)");
    return fmi2Error;
}

FMI2_Export
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    FwInstance *inst = enter(c, "fmi2GetRealOutputDerivatives", GET_MODES);
    (void)vr; (void)nvr; (void)order; (void)value;
    if (inst != NULL)
        logmsg(inst, fmi2Error, "fmi2GetRealOutputDerivatives refused: this FMU provides no "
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
        logmsg(inst, fmi2Warning, "inputs %s: %s%s", FW_INPUT_POLICY == FW_INPUT_CLAMP
               ? "clamped to their declared range"
               : "outside their declared range, taken as invalid (not measured)", text,
               bad > 5 ? ", ..." : "");
    } else if (changed) {
        logmsg(inst, fmi2OK, "inputs back inside their declared range");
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

FMI2_Export
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    char why[FW_MSG_MAX];
    FwInstance *inst = enter(c, "fmi2DoStep", FW_MODE_STEP_COMPLETE);
    double h = communicationStepSize, dt, ratio, expected, phase, end, rest, tol;
    fmi2Status worst = fmi2OK, st;
    long crossed, j;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL)
        return fmi2Error;
    set_refused(inst, 0);
    dt = inst->clock.dt;
    phase = inst->clock.phase;
    tol = FW_TIME_TOL * dt;
    if (!isfinite(currentCommunicationPoint)) {
        logmsg(inst, fmi2Error, "fmi2DoStep refused: currentCommunicationPoint = %s is not "
               "finite", LK_REPR(currentCommunicationPoint));
        set_refused(inst, 1);
        return fmi2Error;
    }
    if (!(isfinite(h) && h > 0.0)) {
        logmsg(inst, fmi2Error, "fmi2DoStep refused: communication step %s s must be finite "
               "and > 0", LK_REPR(h));
        set_refused(inst, 1);
        return fmi2Error;
    }
    end = phase + h;                            /* the step's end, from t0 + k dt */
    ratio = end / dt;
    if (!(ratio <= (double)FW_MAX_SUBSTEPS + 0.5)) {
        logmsg(inst, fmi2Error, "fmi2DoStep refused: communication step %s s crosses %s "
               "sample intervals of dt = %s s, at most %ld are taken in one call", LK_REPR(h),
               LK_REPR(ratio), LK_REPR(dt), (long)FW_MAX_SUBSTEPS);
        set_refused(inst, 1);
        return fmi2Error;
    }
    /* the sample instants the step reaches (one within tol of its end is reached: the end
     * is that instant), and where it ends in the last interval */
    crossed = (long)floor((end + tol) / dt);
    rest = crossed > 0 ? end - (double)crossed * dt : end;
    if (crossed > 0 && rest <= tol)
        rest = 0.0;
    if (rest >= dt - tol) {                     /* rounding at the boundary */
        crossed++;
        rest = 0.0;
    }
    expected = fw_time(inst);
    {
        double miss = currentCommunicationPoint - expected, scale = expected < 0 ? -expected
                                                                                 : expected;
        if (miss < 0.0)
            miss = -miss;
        if (miss > 1e-6 * (scale > 1.0 ? scale : 1.0)) {
            logmsg(inst, fmi2Warning, "fmi2DoStep: the step starts at t = %s s, %lld steps "
                   "of dt counted from t0 (and %s s) give %s s; using the counted time",
                   LK_REPR(currentCommunicationPoint), inst->clock.k, LK_REPR(phase),
                   LK_REPR(expected));
            worst = fmi2Warning;
        }
    }
    if (check_inputs(inst))
        worst = fmi2Warning;
    if (inst->clock.tuning_dirty) {
        why[0] = '\0';
        inst->clock.tuning_dirty = 0;
        st = model_tunables_changed(inst, why, sizeof why);
        if (st > fmi2Warning) {
            logmsg(inst, st, "fmi2DoStep: tunable parameters not applied: %s", why);
            inst->clock.mode = st == fmi2Discard ? FW_MODE_STEP_FAILED : FW_MODE_ERROR;
            set_refused(inst, 1);
            return st == fmi2Discard ? fmi2Discard : fmi2Error;
        }
        if (st == fmi2Warning) {
            if (why[0])
                logmsg(inst, fmi2Warning, "%s", why);
            worst = fmi2Warning;
        }
    }
    /* the pieces: to the first instant reached (the whole step if it reaches none), the
     * whole intervals after it, the part of the last interval */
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
        st = run_piece(inst, to, len, why, sizeof why);
        if (st > fmi2Warning) {
            logmsg(inst, st, "fmi2DoStep: the model step at t = %s s failed: %s",
                   LK_REPR(fw_time(inst)), why);
            inst->clock.mode = st == fmi2Discard ? FW_MODE_STEP_FAILED : FW_MODE_ERROR;
            set_refused(inst, 1);
            return st == fmi2Discard ? fmi2Discard : fmi2Error;
        }
        if (st == fmi2Warning) {
            if (why[0])
                logmsg(inst, fmi2Warning, "%s", why);
            worst = fmi2Warning;
        }
    }
    return worst;
}

FMI2_Export
fmi2Status fmi2CancelStep(fmi2Component c)
{
    FwInstance *inst = enter(c, "fmi2CancelStep", ALL_MODES);
    if (inst != NULL)
        logmsg(inst, fmi2Error, "fmi2CancelStep refused: no step is in progress (fmi2DoStep "
               "is synchronous)");
    return fmi2Error;
}

#define STATUS_MODES (FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED | FW_MODE_TERMINATED)

FMI2_Export
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    FwInstance *inst = enter(c, "fmi2GetStatus", STATUS_MODES);
    if (inst == NULL)
        return fmi2Error;
    if (value == NULL) {
        logmsg(inst, fmi2Error, "fmi2GetStatus refused: NULL value pointer");
        return fmi2Error;
    }
    logmsg(inst, fmi2Discard, "fmi2GetStatus(%d): no status available (fmi2DoStep never "
           "returns fmi2Pending)", (int)s);
    return fmi2Discard;
}

FMI2_Export
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    FwInstance *inst = enter(c, "fmi2GetRealStatus", STATUS_MODES);
    if (inst == NULL)
        return fmi2Error;
    if (value == NULL) {
        logmsg(inst, fmi2Error, "fmi2GetRealStatus refused: NULL value pointer");
        return fmi2Error;
    }
    if (s != fmi2LastSuccessfulTime) {
        logmsg(inst, fmi2Discard, "fmi2GetRealStatus(%d): only fmi2LastSuccessfulTime is "
               "available", (int)s);
        return fmi2Discard;
    }
    *value = fw_time(inst);
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    FwInstance *inst = enter(c, "fmi2GetIntegerStatus", STATUS_MODES);
    (void)value;
    if (inst == NULL)
        return fmi2Error;
    logmsg(inst, fmi2Discard, "fmi2GetIntegerStatus(%d): no integer status is defined", (int)s);
    return fmi2Discard;
}

FMI2_Export
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    FwInstance *inst = enter(c, "fmi2GetBooleanStatus", STATUS_MODES);
    if (inst == NULL)
        return fmi2Error;
    if (value == NULL) {
        logmsg(inst, fmi2Error, "fmi2GetBooleanStatus refused: NULL value pointer");
        return fmi2Error;
    }
    if (s != fmi2Terminated) {
        logmsg(inst, fmi2Discard, "fmi2GetBooleanStatus(%d): only fmi2Terminated is "
               "available", (int)s);
        return fmi2Discard;
    }
    *value = fmi2False;                     /* the model never asks to stop */
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    FwInstance *inst = enter(c, "fmi2GetStringStatus", STATUS_MODES);
    (void)value;
    if (inst == NULL)
        return fmi2Error;
    logmsg(inst, fmi2Discard, "fmi2GetStringStatus(%d): no string status (fmi2DoStep never "
           "returns fmi2Pending)", (int)s);
    return fmi2Discard;
}
