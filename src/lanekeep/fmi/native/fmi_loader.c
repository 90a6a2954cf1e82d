/*
 * lanekeep FMU loader: the binary an FMI host loads (binaries/linux64/<id>.so).
 *
 * pythonfmu's export library does not link libpython, so a native host that
 * dlopen()s it with RTLD_LOCAL fails on `undefined symbol: _Py_NoneStruct`.
 * This loader, on first use:
 *   1. if the process already runs a Python (an FMPy host), uses it;
 *   2. otherwise dlopen()s the libpython recorded at build time with
 *      RTLD_GLOBAL (extension modules resolve their symbols against it) and
 *      starts the interpreter itself, with PYTHONHOME and PYTHONPATH set to the
 *      recorded prefix and site-packages for the duration of Py_InitializeEx
 *      only (see start_python for why pythonfmu must not start it);
 *   3. dlopen()s pythonfmu's library (pythonfmu-export.so beside this file)
 *      and forwards every fmi2 function to it.
 * The recorded values are in ../../resources/lanekeep_python.cfg; the
 * environment variables LANEKEEP_LIBPYTHON, LANEKEEP_PYTHONHOME and
 * LANEKEEP_PYTHONPATH override them (to point the FMU at another Python).
 *
 * It also turns the slave's refusal flag (Integer value reference 0,
 * last_set_refused) into a status: a refused fmi2Set* returns fmi2Discard (fmi2Error for
 * flag 2: an illegal call, such as writing an output, or a step not a multiple of dt), a
 * refused tuning at fmi2DoStep returns fmi2Warning, a refused (malformed or
 * foreign) state at fmi2SetFMUstate fmi2Error. pythonfmu alone returns
 * fmi2OK for every set, whatever the slave decided.
 *
 * Shared block (lanekeep_shared below, mirrored by lanekeep.fmi_shared): while
 * it is constructed inside fmi2Instantiate or fmi2Reset, the slave calls
 * lanekeep_attach() with a block that holds its Real input buffer, the type and
 * input slot of every value reference and its refusal flag. The loader then
 *   - writes a fmi2SetReal of inputs only straight into that buffer, without
 *     entering Python (the slave reads the buffer at fmi2DoStep);
 *   - reads the refusal flag from memory instead of an fmi2GetInteger call;
 *   - refuses with fmi2Error, before Python sees them, value references that
 *     do not exist or name a variable of another type (pythonfmu would raise,
 *     return fmi2Fatal and free the instance twice).
 * The component handed to the host wraps pythonfmu's with this block. Without
 * a block (a slave of another origin) every call is forwarded as before.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define CFG_LINE 4096

static pthread_once_t once = PTHREAD_ONCE_INIT;
static void *impl = NULL;
static char load_error[CFG_LINE + 256] = "";
static int own_python = 0;                    /* 1: we loaded libpython ourselves */
static char cfg_home[CFG_LINE], cfg_path[CFG_LINE], cfg_lib[CFG_LINE];
static char model_id[256] = "";               /* basename of this library = slave module */

/* every fmi2 function pythonfmu's library exports, once: declared and bound from here */
#define FMI2_FUNCTIONS(X)                                                                  \
    X(fmi2GetTypesPlatform) X(fmi2GetVersion) X(fmi2SetDebugLogging) X(fmi2Instantiate)    \
    X(fmi2FreeInstance) X(fmi2SetupExperiment) X(fmi2EnterInitializationMode)              \
    X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) X(fmi2GetReal)             \
    X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) X(fmi2SetReal) X(fmi2SetInteger)  \
    X(fmi2SetBoolean) X(fmi2SetString) X(fmi2GetFMUstate) X(fmi2SetFMUstate)               \
    X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate)             \
    X(fmi2DeSerializeFMUstate) X(fmi2GetDirectionalDerivative)                             \
    X(fmi2SetRealInputDerivatives) X(fmi2GetRealOutputDerivatives) X(fmi2DoStep)           \
    X(fmi2CancelStep) X(fmi2GetStatus) X(fmi2GetRealStatus) X(fmi2GetIntegerStatus)        \
    X(fmi2GetBooleanStatus) X(fmi2GetStringStatus)

#define DECL(name) static name##TYPE *p_##name = NULL;
FMI2_FUNCTIONS(DECL)

/* ---- the block shared with the slave (lanekeep/fmi_shared.py mirrors it) ------- */

#define LANEKEEP_SHARED_MAGIC 0x4c4b5348u     /* "LKSH" */
#define LANEKEEP_SHARED_VERSION 1u
enum { VT_NONE = 0, VT_REAL = 1, VT_INTEGER = 2, VT_BOOLEAN = 3, VT_STRING = 4 };

typedef struct {
    uint32_t magic, version;
    int32_t refused;            /* the slave's refusal flag, 1: the last call was refused */
    uint32_t n_vr;              /* value references 0 .. n_vr-1 exist */
    const uint8_t *type_of_vr;  /* VT_* of each value reference */
    const int32_t *slot_of_vr;  /* index into real[] of a Real input, else -1 */
    double *real;               /* the slave's Real input buffer */
    uint32_t n_slots;           /* length of real[] */
} lanekeep_shared;

typedef struct {
    fmi2Component inner;        /* pythonfmu's component */
    lanekeep_shared *sh;        /* NULL: forward everything */
    fmi2CallbackLogger logger;  /* the host's, for the loader's own refusals */
    fmi2ComponentEnvironment env;
    char name[256];             /* instance name */
} lk_comp;

static _Thread_local lanekeep_shared *pending = NULL;   /* attached during this thread's call */

/* Called by the slave (through ctypes) while fmi2Instantiate/fmi2Reset constructs it. */
FMI2_Export int lanekeep_attach(lanekeep_shared *sh)
{
    if (!sh || sh->magic != LANEKEEP_SHARED_MAGIC || sh->version != LANEKEEP_SHARED_VERSION)
        return -1;
    pending = sh;
    return 0;
}

static fmi2Component inner(fmi2Component c) { return c ? ((lk_comp *)c)->inner : NULL; }

/* n if every value reference exists and has type t, else the index of the first that
   does not (0 for a NULL array) */
static size_t typed(const lanekeep_shared *sh, const fmi2ValueReference vr[], size_t n, int t)
{
    if (n && !vr) return 0;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= sh->n_vr || sh->type_of_vr[vr[i]] != t) return i;
    return n;
}

static const char *const TYPE_NAME[] = {"none", "Real", "Integer", "Boolean", "String"};

/* dst = a + b, or 0 when it does not fit */
static int join(char *dst, size_t n, const char *a, const char *b)
{
    int k = snprintf(dst, n, "%s%s", a, b);
    return k >= 0 && (size_t)k < n;
}

static void read_cfg(const char *root)
{
    char file[PATH_MAX];
    if (!join(file, sizeof file, root, "/resources/lanekeep_python.cfg")) return;
    FILE *f = fopen(file, "r");
    if (!f) return;
    char line[CFG_LINE];
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        char *eq = strchr(line, '=');
        if (!eq) continue;
        *eq = 0;
        const char *val = eq + 1;
        if (!strcmp(line, "libpython")) snprintf(cfg_lib, sizeof cfg_lib, "%s", val);
        else if (!strcmp(line, "home")) snprintf(cfg_home, sizeof cfg_home, "%s", val);
        else if (!strcmp(line, "path")) snprintf(cfg_path, sizeof cfg_path, "%s", val);
    }
    fclose(f);
}

static void override(char *dst, size_t n, const char *env)
{
    const char *v = getenv(env);
    if (v && *v) snprintf(dst, n, "%s", v);
}

static void load(void)
{
    Dl_info info;
    if (!dladdr((void *)&load, &info) || !info.dli_fname) {
        snprintf(load_error, sizeof load_error, "lanekeep loader: cannot find its own path");
        return;
    }
    char dir[PATH_MAX], root[PATH_MAX];
    snprintf(dir, sizeof dir, "%s", info.dli_fname);
    char *slash = strrchr(dir, '/');
    if (slash) *slash = 0; else snprintf(dir, sizeof dir, ".");
    const char *base = strrchr(info.dli_fname, '/');
    snprintf(model_id, sizeof model_id, "%s", base ? base + 1 : info.dli_fname);
    char *dot = strrchr(model_id, '.');
    if (dot) *dot = 0;
    if (!join(root, sizeof root, dir, "/../..")) {
        snprintf(load_error, sizeof load_error, "lanekeep loader: FMU path too long");
        return;
    }
    read_cfg(root);
    override(cfg_lib, sizeof cfg_lib, "LANEKEEP_LIBPYTHON");
    override(cfg_home, sizeof cfg_home, "LANEKEEP_PYTHONHOME");
    override(cfg_path, sizeof cfg_path, "LANEKEEP_PYTHONPATH");

    if (!dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {       /* a native host: bring Python */
        if (!cfg_lib[0]) {
            snprintf(load_error, sizeof load_error,
                     "lanekeep loader: no libpython recorded in resources/lanekeep_python.cfg "
                     "and LANEKEEP_LIBPYTHON is not set");
            return;
        }
        if (!dlopen(cfg_lib, RTLD_NOW | RTLD_GLOBAL)) {
            snprintf(load_error, sizeof load_error, "lanekeep loader: cannot load %s: %s",
                     cfg_lib, dlerror());
            return;
        }
        own_python = 1;
    }
    char lib[PATH_MAX];
    if (!join(lib, sizeof lib, dir, "/pythonfmu-export.so")) {
        snprintf(load_error, sizeof load_error, "lanekeep loader: FMU path too long");
        return;
    }
    impl = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    if (!impl) {
        snprintf(load_error, sizeof load_error, "lanekeep loader: cannot load %s: %s", lib,
                 dlerror());
        return;
    }
#define BIND(name) p_##name = (name##TYPE *)dlsym(impl, #name);
    FMI2_FUNCTIONS(BIND)
    if (!p_fmi2Instantiate || !p_fmi2DoStep || !p_fmi2GetInteger) {
        snprintf(load_error, sizeof load_error, "lanekeep loader: %s lacks fmi2 functions", lib);
        impl = NULL;
    }
}

static int ready(void)
{
    pthread_once(&once, load);
    return impl != NULL;
}

/* ---- functions with a meaning of their own ------------------------------------ */

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

static void swap_env(const char *name, const char *value, char **saved);
static void restore_env(const char *name, char *saved);
static pthread_mutex_t start_lock = PTHREAD_MUTEX_INITIALIZER;

/*
 * Start the interpreter here rather than let pythonfmu do it: pythonfmu
 * finalises a Python it started from a static destructor at process exit, after
 * extension modules' libraries are gone, which crashes the host. A Python started
 * here is never finalised (the process exit reclaims it). Only stable-ABI calls.
 */
static int start_python(void)
{
    int (*is_init)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    void (*init_ex)(int) = (void (*)(int))dlsym(RTLD_DEFAULT, "Py_InitializeEx");
    void *(*save)(void) = (void *(*)(void))dlsym(RTLD_DEFAULT, "PyEval_SaveThread");
    if (!is_init || !init_ex || !save) {
        snprintf(load_error, sizeof load_error,
                 "lanekeep loader: %s lacks Py_IsInitialized/Py_InitializeEx", cfg_lib);
        return -1;
    }
    pthread_mutex_lock(&start_lock);
    if (!is_init()) {
        char *s_home = NULL, *s_path = NULL, *s_pyc = NULL;
        swap_env("PYTHONHOME", cfg_home, &s_home);
        swap_env("PYTHONPATH", cfg_path, &s_path);
        swap_env("PYTHONDONTWRITEBYTECODE", "1", &s_pyc);
        init_ex(0);                         /* 0: leave the host's signal handlers alone */
        save();                             /* release the GIL for pythonfmu's threads */
        restore_env("PYTHONHOME", s_home);
        restore_env("PYTHONPATH", s_path);
        restore_env("PYTHONDONTWRITEBYTECODE", s_pyc);
    }
    pthread_mutex_unlock(&start_lock);
    return 0;
}

static void swap_env(const char *name, const char *value, char **saved)
{
    const char *old = getenv(name);
    *saved = old ? strdup(old) : NULL;
    if (value && *value) setenv(name, value, 1);
}

static void restore_env(const char *name, char *saved)
{
    if (saved) { setenv(name, saved, 1); free(saved); }
    else unsetenv(name);
}

/*
 * pythonfmu 0.7's findClass() calls Py_DECREF on the borrowed result of
 * PyModule_GetDict(slave module): every instantiation takes one reference from
 * the module's globals, which are freed after a few instances while the module
 * still uses them (seen as "module has no attribute <class>" on the second
 * instance, or a crash). Give that reference back after each instantiation.
 */
static void compensate_findclass_decref(void)
{
    int (*ensure)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
    void (*release)(int) = (void (*)(int))dlsym(RTLD_DEFAULT, "PyGILState_Release");
    void *(*add_module)(const char *) =
        (void *(*)(const char *))dlsym(RTLD_DEFAULT, "PyImport_AddModule");
    void *(*get_dict)(void *) = (void *(*)(void *))dlsym(RTLD_DEFAULT, "PyModule_GetDict");
    void (*incref)(void *) = (void (*)(void *))dlsym(RTLD_DEFAULT, "Py_IncRef");
    if (!ensure || !release || !add_module || !get_dict || !incref || !model_id[0]) return;
    int g = ensure();
    void *mod = add_module(model_id);                 /* borrowed */
    if (mod) {
        void *dict = get_dict(mod);                   /* borrowed */
        if (dict) incref(dict);
    }
    release(g);
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String guid, fmi2String resourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (!ready()) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal,
                              "logStatusFatal", "%s", load_error);
        else
            fprintf(stderr, "%s\n", load_error);
        return NULL;
    }
    if (own_python && start_python() != 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal,
                              "logStatusFatal", "%s", load_error);
        return NULL;
    }
    lk_comp *w = (lk_comp *)calloc(1, sizeof *w);
    if (!w) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal,
                              "logStatusFatal", "lanekeep loader: out of memory");
        return NULL;
    }
    if (functions) { w->logger = functions->logger; w->env = functions->componentEnvironment; }
    snprintf(w->name, sizeof w->name, "%s", instanceName ? instanceName : "");
    pending = NULL;
    fmi2Component c = p_fmi2Instantiate(instanceName, fmuType, guid, resourceLocation,
                                        functions, visible, loggingOn);
    w->sh = pending;
    pending = NULL;
    if (!c) { free(w); return NULL; }
    compensate_findclass_decref();
    w->inner = c;
    return (fmi2Component)w;
}

/* pythonfmu's reset constructs a new slave object: the old block goes with the old one */
FMI2_Export fmi2Status fmi2Reset(fmi2Component c)
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    w->sh = NULL;
    pending = NULL;
    fmi2Status st = p_fmi2Reset(w->inner);
    w->sh = pending;
    pending = NULL;
    return st;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    lk_comp *w = (lk_comp *)c;
    if (ready() && p_fmi2FreeInstance) p_fmi2FreeInstance(w->inner);
    free(w);
}

static const fmi2ValueReference REFUSED_VR = 0;

static fmi2Status refused(lk_comp *w, fmi2Status st, fmi2Status when_refused)
{
    if (st > fmi2Warning) return st;
    fmi2Integer flag = 0;
    if (w->sh) flag = w->sh->refused;
    else if (p_fmi2GetInteger(w->inner, &REFUSED_VR, 1, &flag) != fmi2OK) return st;
    if (flag >= 2) return fmi2Error;          /* refused as an illegal call (FMI 2.0) */
    return flag ? when_refused : st;
}

/* 0 if the call's arrays are sound, else logs why and returns 1 */
static int bad_call(lk_comp *w, const char *fn, const fmi2ValueReference vr[], size_t n,
                    const void *value, int t)
{
    const lanekeep_shared *sh = w->sh;
    if (!sh) return 0;
    char msg[320];
    size_t i = typed(sh, vr, n, t);
    if (i == n && (!n || value)) return 0;
    if (n && !vr)
        snprintf(msg, sizeof msg, "%s refused: the value reference array is NULL", fn);
    else if (i == n)
        snprintf(msg, sizeof msg, "%s refused: the value array is NULL", fn);
    else if (vr[i] >= sh->n_vr)
        snprintf(msg, sizeof msg, "%s refused: value reference %u does not exist (0 .. %u)",
                 fn, (unsigned)vr[i], (unsigned)sh->n_vr - 1u);
    else
        snprintf(msg, sizeof msg, "%s refused: value reference %u is a%s %s, not a%s %s", fn,
                 (unsigned)vr[i], sh->type_of_vr[vr[i]] == VT_INTEGER ? "n" : "",
                 TYPE_NAME[sh->type_of_vr[vr[i]] % 5], t == VT_INTEGER ? "n" : "",
                 TYPE_NAME[t]);
    /* the message is the format (no '%' in it), as pythonfmu's are: hosts that print
       the format without arguments read the same text */
    if (w->logger) w->logger(w->env, w->name, fmi2Error, "logStatusError", msg);
    return 1;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[])
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    lanekeep_shared *sh = w->sh;
    if (sh) {
        if (bad_call(w, "fmi2SetReal", vr, nvr, value, VT_REAL)) return fmi2Error;
        size_t i = 0;
        while (i < nvr && sh->slot_of_vr[vr[i]] >= 0) i++;
        if (i == nvr) {                               /* inputs only: no Python */
            for (i = 0; i < nvr; i++) sh->real[sh->slot_of_vr[vr[i]]] = value[i];
            sh->refused = 0;
            return fmi2OK;
        }
    }
    return refused(w, p_fmi2SetReal(w->inner, vr, nvr, value), fmi2Discard);
}

#define SETTER(name, T, VT)                                                                 \
    FMI2_Export fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, \
                                const T value[])                                            \
    {                                                                                       \
        if (!ready() || !c) return fmi2Error;                                               \
        lk_comp *w = (lk_comp *)c;                                                          \
        if (bad_call(w, #name, vr, nvr, value, VT)) return fmi2Error;                       \
        return refused(w, p_##name(w->inner, vr, nvr, value), fmi2Discard);                 \
    }
SETTER(fmi2SetInteger, fmi2Integer, VT_INTEGER)
SETTER(fmi2SetBoolean, fmi2Boolean, VT_BOOLEAN)
SETTER(fmi2SetString, fmi2String, VT_STRING)

#define GETTER(name, T, VT)                                                                 \
    FMI2_Export fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, \
                                T value[])                                                  \
    {                                                                                       \
        if (!ready() || !c) return fmi2Error;                                               \
        lk_comp *w = (lk_comp *)c;                                                          \
        if (bad_call(w, #name, vr, nvr, value, VT)) return fmi2Error;                       \
        return p_##name(w->inner, vr, nvr, value);                                          \
    }
GETTER(fmi2GetReal, fmi2Real, VT_REAL)
GETTER(fmi2GetInteger, fmi2Integer, VT_INTEGER)
GETTER(fmi2GetBoolean, fmi2Boolean, VT_BOOLEAN)
GETTER(fmi2GetString, fmi2String, VT_STRING)

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet)
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    fmi2Status st = p_fmi2DoStep(w->inner, t, h, noSet);
    if (st == fmi2Discard && w->sh && w->sh->refused >= 2) return fmi2Error;
    if (st != fmi2OK) return st;
    return refused(w, st, fmi2Warning);
}

/* ---- plain forwards ----------------------------------------------------------- */

/* `args` name the component `c`: it is pythonfmu's inside the body */
#define FWD(ret, name, params, args)                                                         \
    FMI2_Export ret name params                                                              \
    {                                                                                        \
        if (!ready() || !p_##name || !c) return (ret)fmi2Error;                              \
        c = inner(c);                                                                        \
        return p_##name args;                                                                \
    }

FWD(fmi2Status, fmi2SetDebugLogging,
    (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), (c, on, n, cat))
FWD(fmi2Status, fmi2SetupExperiment,
    (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0, fmi2Boolean stopDef,
     fmi2Real t1), (c, tolDef, tol, t0, stopDef, t1))
FWD(fmi2Status, fmi2EnterInitializationMode, (fmi2Component c), (c))
FWD(fmi2Status, fmi2ExitInitializationMode, (fmi2Component c), (c))
FWD(fmi2Status, fmi2Terminate, (fmi2Component c), (c))
FWD(fmi2Status, fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
/* a malformed or foreign state is refused by the slave (flag raised): fmi2Error */
FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    if (!ready() || !p_fmi2SetFMUstate || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    return refused(w, p_fmi2SetFMUstate(w->inner, s), fmi2Error);
}
FWD(fmi2Status, fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FWD(fmi2Status, fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n),
    (c, s, n))
FWD(fmi2Status, fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[],
                                        size_t n), (c, s, b, n))
FWD(fmi2Status, fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n,
                                          fmi2FMUstate *s), (c, b, n, s))
FWD(fmi2Status, fmi2GetDirectionalDerivative,
    (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
     size_t nz, const fmi2Real dv[], fmi2Real dz[]), (c, u, nu, z, nz, dv, dz))
FWD(fmi2Status, fmi2SetRealInputDerivatives,
    (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[],
     const fmi2Real v[]), (c, vr, n, o, v))
FWD(fmi2Status, fmi2GetRealOutputDerivatives,
    (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[],
     fmi2Real v[]), (c, vr, n, o, v))
FWD(fmi2Status, fmi2CancelStep, (fmi2Component c), (c))
FWD(fmi2Status, fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v),
    (c, k, v))
FWD(fmi2Status, fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v),
    (c, k, v))
FWD(fmi2Status, fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k,
                                       fmi2Integer *v), (c, k, v))
FWD(fmi2Status, fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k,
                                       fmi2Boolean *v), (c, k, v))
FWD(fmi2Status, fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v),
    (c, k, v))
