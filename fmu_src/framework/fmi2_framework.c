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

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

/* ------------------------------------------------------------------ logging */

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

/* fw_internal.h */
void fw_emit(const FwInstance *inst, FwStatus st, const char *category, const char *text)
{
    if (inst->cb.logger != NULL)
        emit(&inst->cb, inst->name, (fmi2Status)st, category, text);
}

/* The FwMode names of this version's messages (fw_mode_name). */
static const char *const MODE_NAMES[7] = {
    "instantiated", "initializationMode", "stepComplete", "stepFailed",
    "terminated", "error", "unknown"
};

/* fmi2_internal.h */
FwInstance *fw_enter(fmi2Component c, const char *fname, int allowed)
{
    FwInstance *inst = fw_alive(c);
    char list[256];
    if (inst == NULL || (inst->clock.mode & allowed))
        return inst;
    fw_mode_list(allowed, MODE_NAMES, list, sizeof list);
    fw_logmsg(inst, FW_ERROR, "%s refused: not allowed in state %s (allowed: %s)", fname,
              fw_mode_name(inst->clock.mode, MODE_NAMES), list);
    return NULL;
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
    if (inst == NULL)
        return fmi2Error;
    return (fmi2Status)fw_set_debug_logging(inst, "fmi2SetDebugLogging", loggingOn,
                                            nCategories, categories);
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
    inst->cb = *functions;
    fw_init_instance(inst, instanceName, path, loggingOn);
    return inst;
}

FMI2_Export
void fmi2FreeInstance(fmi2Component c)
{
    fw_free_instance(c);
}

FMI2_Export
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    FwInstance *inst = fw_enter(c, "fmi2SetupExperiment", FW_MODE_INSTANTIATED);
    if (inst == NULL)
        return fmi2Error;
    return (fmi2Status)fw_check_experiment(inst, "fmi2SetupExperiment", toleranceDefined,
                                           tolerance, startTime, stopTimeDefined, stopTime);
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
    FwInstance *inst = fw_enter(c, "fmi2ExitInitializationMode", FW_MODE_INIT);
    if (inst == NULL)
        return fmi2Error;
    return (fmi2Status)fw_exit_init(inst, "fmi2ExitInitializationMode");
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
    fw_to_start(inst);
    return fmi2OK;
}

#define STATUS_MODES (FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED | FW_MODE_TERMINATED)

/* A status call's instance, or NULL (refused and logged: wrong state, NULL value pointer). */
static FwInstance *status_enter(fmi2Component c, const char *fname, const void *value)
{
    FwInstance *inst = fw_enter(c, fname, STATUS_MODES);
    if (inst != NULL && value == NULL) {
        fw_logmsg(inst, FW_ERROR, "%s refused: NULL value pointer", fname);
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
    fw_logmsg(inst, FW_DISCARD, "fmi2GetStatus(%d): no status available (fmi2DoStep never "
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
        fw_logmsg(inst, FW_DISCARD, "fmi2GetRealStatus(%d): only fmi2LastSuccessfulTime is "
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
    fw_logmsg(inst, FW_DISCARD, "fmi2GetIntegerStatus(%d): no integer status is defined", (int)s);
    return fmi2Discard;
}

FMI2_Export
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    FwInstance *inst = status_enter(c, "fmi2GetBooleanStatus", value);
    if (inst == NULL)
        return fmi2Error;
    if (s != fmi2Terminated) {
        fw_logmsg(inst, FW_DISCARD, "fmi2GetBooleanStatus(%d): only fmi2Terminated is "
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
    fw_logmsg(inst, FW_DISCARD, "fmi2GetStringStatus(%d): no string status (fmi2DoStep never "
              "returns fmi2Pending)", (int)s);
    return fmi2Discard;
}
