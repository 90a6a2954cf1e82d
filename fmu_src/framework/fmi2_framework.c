/*
 * lanekeep native FMI 2.0 co-simulation framework: every fmi2 function of the common and
 * co-simulation interfaces (Model Exchange is not implemented and is refused at
 * fmi2Instantiate). See fmi2_framework.h for what the framework owns, model.h for the hooks,
 * fmi2_internal.h for its files: this one holds logging, the instance's life (its FMI state
 * machine) and the status functions.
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
#include "fmi2_internal.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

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

/* fmi2_internal.h */
void fw_logmsg(FwInstance *inst, fmi2Status st, const char *fmt, ...)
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
    fw_logmsg(inst, st, "%s", msg);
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

/* fmi2_internal.h */
FwInstance *fw_enter(fmi2Component c, const char *fname, int allowed)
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
        fw_logmsg(inst, fmi2Error, "%s refused: not allowed in state %s (allowed: %s)", fname,
                  mode_name(inst->clock.mode), list);
        return NULL;
    }
    return inst;
}

static void reset_instance(FwInstance *inst)
{
    fw_values_to_start(&inst->v);
    memset(&inst->clock, 0, sizeof inst->clock);
    inst->clock.mode = FW_MODE_INSTANTIATED;
    inst->range_bad_n = 0;
    model_reset(inst);                      /* the model zeroes its state (model.h) */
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
    FwInstance *inst = fw_enter(c, "fmi2SetDebugLogging", ALL_MODES);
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
        fw_logmsg(inst, fmi2Error, "fmi2SetDebugLogging refused: NULL categories");
        return fmi2Error;
    }
    mask = inst->logging_on ? inst->log_mask : 0u;
    for (i = 0; i < nCategories; i++) {
        int cat, found = -1;
        if (categories[i] == NULL) {
            fw_logmsg(inst, fmi2Error, "fmi2SetDebugLogging refused: category %u is NULL",
                      (unsigned)i);
            return fmi2Error;
        }
        for (cat = 0; cat < N_CATEGORIES; cat++)
            if (strcmp(categories[i], category_name(cat)) == 0)
                found = cat;
        if (found < 0) {
            fw_logmsg(inst, fmi2Error, "fmi2SetDebugLogging refused: unknown log category "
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
    len = fw_bounded_len(instanceName, FW_NAME_MAX);
    if (len > FW_NAME_MAX)
        len = FW_NAME_MAX;
    memcpy(inst->name, instanceName, len);
    inst->name[len] = '\0';
    memcpy(inst->resources, path, strlen(path) + 1);
    inst->logging_on = loggingOn ? 1 : 0;
    inst->log_mask = (1u << N_CATEGORIES) - 1u;
    reset_instance(inst);
    fw_logmsg(inst, fmi2OK, "instantiated %s (%lu bytes), resources in %s", FW_MODEL_IDENTIFIER,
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
    FwInstance *inst = fw_enter(c, "fmi2SetupExperiment", FW_MODE_INSTANTIATED);
    if (inst == NULL)
        return fmi2Error;
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0.0)) {
        fw_logmsg(inst, fmi2Error, "fmi2SetupExperiment refused: tolerance = %s must be "
                  "finite and > 0", LK_REPR(tolerance));
        return fmi2Error;
    }
    if (!isfinite(startTime)) {
        fw_logmsg(inst, fmi2Error, "fmi2SetupExperiment refused: startTime = %s must be "
                  "finite", LK_REPR(startTime));
        return fmi2Error;
    }
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)) {
        fw_logmsg(inst, fmi2Error, "fmi2SetupExperiment refused: stopTime = %s must be finite "
                  "and >= startTime = %s", LK_REPR(stopTime), LK_REPR(startTime));
        return fmi2Error;
    }
    inst->clock.t0 = startTime;
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    FwInstance *inst = fw_enter(c, "fmi2EnterInitializationMode", FW_MODE_INSTANTIATED);
    if (inst == NULL)
        return fmi2Error;
    inst->clock.mode = FW_MODE_INIT;
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    char why[FW_MSG_MAX] = "";
    FwInstance *inst = fw_enter(c, "fmi2ExitInitializationMode", FW_MODE_INIT);
    fmi2Status st;
    double dt;
    if (inst == NULL)
        return fmi2Error;
    dt = model_dt(inst);
    if (!(isfinite(dt) && dt > 0.0)) {
        fw_logmsg(inst, fmi2Error, "fmi2ExitInitializationMode: the model's dt = %s is not "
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
        fw_logmsg(inst, fmi2Error, "fmi2ExitInitializationMode: parameters inconsistent, the "
                  "model cannot run: %s (fmi2Reset to start again)", why);
        inst->clock.mode = FW_MODE_ERROR;
        return fmi2Error;
    }
    if (st == fmi2Warning && why[0])
        fw_logmsg(inst, fmi2Warning, "%s", why);
    inst->clock.tuning_dirty = 0;
    inst->clock.mode = FW_MODE_STEP_COMPLETE;
    return st;
}

FMI2_Export
fmi2Status fmi2Terminate(fmi2Component c)
{
    FwInstance *inst = fw_enter(c, "fmi2Terminate", FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED);
    if (inst == NULL)
        return fmi2Error;
    inst->clock.mode = FW_MODE_TERMINATED;
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2Reset(fmi2Component c)
{
    FwInstance *inst = fw_enter(c, "fmi2Reset", ALL_MODES);
    if (inst == NULL)
        return fmi2Error;
    reset_instance(inst);
    return fmi2OK;
}

#define STATUS_MODES (FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED | FW_MODE_TERMINATED)

/* A status call's instance, or NULL (refused and logged: wrong state, NULL value pointer). */
static FwInstance *status_enter(fmi2Component c, const char *fname, const void *value)
{
    FwInstance *inst = fw_enter(c, fname, STATUS_MODES);
    if (inst != NULL && value == NULL) {
        fw_logmsg(inst, fmi2Error, "%s refused: NULL value pointer", fname);
        return NULL;
    }
    return inst;
}

FMI2_Export
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    FwInstance *inst = status_enter(c, "fmi2GetStatus", value);
    if (inst == NULL)
        return fmi2Error;
    fw_logmsg(inst, fmi2Discard, "fmi2GetStatus(%d): no status available (fmi2DoStep never "
              "returns fmi2Pending)", (int)s);
    return fmi2Discard;
}

FMI2_Export
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    FwInstance *inst = status_enter(c, "fmi2GetRealStatus", value);
    if (inst == NULL)
        return fmi2Error;
    if (s != fmi2LastSuccessfulTime) {
        fw_logmsg(inst, fmi2Discard, "fmi2GetRealStatus(%d): only fmi2LastSuccessfulTime is "
                  "available", (int)s);
        return fmi2Discard;
    }
    *value = fw_time(inst);
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    FwInstance *inst = fw_enter(c, "fmi2GetIntegerStatus", STATUS_MODES);
    (void)value;
    if (inst == NULL)
        return fmi2Error;
    fw_logmsg(inst, fmi2Discard, "fmi2GetIntegerStatus(%d): no integer status is defined", (int)s);
    return fmi2Discard;
}

FMI2_Export
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    FwInstance *inst = status_enter(c, "fmi2GetBooleanStatus", value);
    if (inst == NULL)
        return fmi2Error;
    if (s != fmi2Terminated) {
        fw_logmsg(inst, fmi2Discard, "fmi2GetBooleanStatus(%d): only fmi2Terminated is "
                  "available", (int)s);
        return fmi2Discard;
    }
    *value = fmi2False;                     /* the model never asks to stop */
    return fmi2OK;
}

FMI2_Export
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    FwInstance *inst = fw_enter(c, "fmi2GetStringStatus", STATUS_MODES);
    (void)value;
    if (inst == NULL)
        return fmi2Error;
    fw_logmsg(inst, fmi2Discard, "fmi2GetStringStatus(%d): no string status (fmi2DoStep never "
              "returns fmi2Pending)", (int)s);
    return fmi2Discard;
}
