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
    FW_OPEN_AND(c, "fmi2SetDebugLogging", ALL_MODES,
                fw_set_debug_logging(inst, "fmi2SetDebugLogging", loggingOn, nCategories,
                                     categories));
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
    FW_OPEN_AND(c, "fmi2SetupExperiment", FW_MODE_INSTANTIATED,
                fw_check_experiment(inst, "fmi2SetupExperiment", toleranceDefined, tolerance,
                                    startTime, stopTimeDefined, stopTime));
}

FMI2_Export
fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    FW_OPEN_AND(c, "fmi2EnterInitializationMode", FW_MODE_INSTANTIATED,
                fw_set_mode(inst, FW_MODE_INIT));
}

FMI2_Export
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    FW_OPEN_AND(c, "fmi2ExitInitializationMode", FW_MODE_INIT,
                fw_exit_init(inst, "fmi2ExitInitializationMode"));
}

FMI2_Export
fmi2Status fmi2Terminate(fmi2Component c)
{
    FW_OPEN_AND(c, "fmi2Terminate", FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED,
                fw_set_mode(inst, FW_MODE_TERMINATED));
}

FMI2_Export
fmi2Status fmi2Reset(fmi2Component c)
{
    FW_OPEN_AND(c, "fmi2Reset", ALL_MODES, fw_to_start(inst));
}

#define STATUS_MODES (FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED | FW_MODE_TERMINATED)

/* A status call's instance, or NULL (refused and logged: wrong state, a NULL value pointer
 * when need_value). */
static FwInstance *status_enter(fmi2Component c, const char *fname, const void *value,
                                int need_value)
{
    FwInstance *inst = fw_open(c, fname, STATUS_MODES);
    if (inst != NULL && need_value && value == NULL) {
        fw_logmsg(inst, FW_ERROR, "%s refused: NULL value pointer", fname);
        return NULL;
    }
    return inst;
}

/* A status kind this FMU has no value for: fmi2Discard, "fname(s): why" logged (fmi2Error
 * when the call is refused, status_enter). */
static fmi2Status no_status(fmi2Component c, const char *fname, const void *value,
                            int need_value, fmi2StatusKind s, const char *why)
{
    FwInstance *inst = status_enter(c, fname, value, need_value);
    if (inst == NULL)
        return fmi2Error;
    fw_logmsg(inst, FW_DISCARD, "%s(%d): %s", fname, (int)s, why);
    return fmi2Discard;
}

/* A status kind this FMU has a value for, `only` (fmi2LastSuccessfulTime, a Real; or
 * fmi2Terminated, a Boolean): fmi2OK with the value; another kind is no_status(why). */
static fmi2Status known_status(fmi2Component c, const char *fname, void *value,
                               fmi2StatusKind s, fmi2StatusKind only, const char *why)
{
    FwInstance *inst;
    if (s != only)
        return no_status(c, fname, value, 1, s, why);
    inst = status_enter(c, fname, value, 1);
    if (inst == NULL)
        return fmi2Error;
    if (only == fmi2LastSuccessfulTime)
        *(fmi2Real *)value = fw_time(inst);
    else
        *(fmi2Boolean *)value = fmi2False;  /* fmi2Terminated: the model never asks to stop */
    return fmi2OK;
}

/* fmi2Get<Name>(c, s, value) of a value of type Ctype: `call` (no_status, known_status). */
#define FW2_STATUS(Name, Ctype, call)                                                        \
    FMI2_Export                                                                              \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2StatusKind s, Ctype *value)          \
    {                                                                                        \
        return call;                                                                         \
    }

FW2_STATUS(Status, fmi2Status, no_status(c, "fmi2GetStatus", value, 1, s, "no status "
                                         "available (fmi2DoStep never returns fmi2Pending)"))
FW2_STATUS(RealStatus, fmi2Real, known_status(c, "fmi2GetRealStatus", value, s,
                                              fmi2LastSuccessfulTime,
                                              "only fmi2LastSuccessfulTime is available"))
FW2_STATUS(IntegerStatus, fmi2Integer, no_status(c, "fmi2GetIntegerStatus", value, 0, s,
                                                 "no integer status is defined"))
FW2_STATUS(BooleanStatus, fmi2Boolean, known_status(c, "fmi2GetBooleanStatus", value, s,
                                                    fmi2Terminated,
                                                    "only fmi2Terminated is available"))
FW2_STATUS(StringStatus, fmi2String, no_status(c, "fmi2GetStringStatus", value, 0, s,
                                               "no string status (fmi2DoStep never returns "
                                               "fmi2Pending)"))
