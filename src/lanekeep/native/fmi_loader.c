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
 * last_set_refused) into a status: a refused fmi2Set* returns fmi2Discard, a
 * refused tuning at fmi2DoStep returns fmi2Warning. pythonfmu alone returns
 * fmi2OK for every set, whatever the slave decided.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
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
    fmi2Component c = p_fmi2Instantiate(instanceName, fmuType, guid, resourceLocation,
                                        functions, visible, loggingOn);
    if (c) compensate_findclass_decref();
    return c;
}

static const fmi2ValueReference REFUSED_VR = 0;

static fmi2Status refused(fmi2Component c, fmi2Status st, fmi2Status when_refused)
{
    if (st > fmi2Warning) return st;
    fmi2Integer flag = 0;
    if (p_fmi2GetInteger(c, &REFUSED_VR, 1, &flag) != fmi2OK) return st;
    return flag ? when_refused : st;
}

#define SETTER(name, T)                                                                     \
    FMI2_Export fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, \
                                const T value[])                                            \
    {                                                                                       \
        if (!ready()) return fmi2Fatal;                                                     \
        return refused(c, p_##name(c, vr, nvr, value), fmi2Discard);                        \
    }
SETTER(fmi2SetReal, fmi2Real)
SETTER(fmi2SetInteger, fmi2Integer)
SETTER(fmi2SetBoolean, fmi2Boolean)
SETTER(fmi2SetString, fmi2String)

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet)
{
    if (!ready()) return fmi2Fatal;
    fmi2Status st = p_fmi2DoStep(c, t, h, noSet);
    if (st != fmi2OK) return st;
    return refused(c, st, fmi2Warning);
}

/* ---- plain forwards ----------------------------------------------------------- */

#define FWD(ret, name, params, args)                                                         \
    FMI2_Export ret name params                                                              \
    {                                                                                        \
        if (!ready() || !p_##name) return (ret)fmi2Error;                                   \
        return p_##name args;                                                                \
    }

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    if (ready() && p_fmi2FreeInstance) p_fmi2FreeInstance(c);
}

FWD(fmi2Status, fmi2SetDebugLogging,
    (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), (c, on, n, cat))
FWD(fmi2Status, fmi2SetupExperiment,
    (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0, fmi2Boolean stopDef,
     fmi2Real t1), (c, tolDef, tol, t0, stopDef, t1))
FWD(fmi2Status, fmi2EnterInitializationMode, (fmi2Component c), (c))
FWD(fmi2Status, fmi2ExitInitializationMode, (fmi2Component c), (c))
FWD(fmi2Status, fmi2Terminate, (fmi2Component c), (c))
FWD(fmi2Status, fmi2Reset, (fmi2Component c), (c))
FWD(fmi2Status, fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                              fmi2Real v[]), (c, vr, n, v))
FWD(fmi2Status, fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                 fmi2Integer v[]), (c, vr, n, v))
FWD(fmi2Status, fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                 fmi2Boolean v[]), (c, vr, n, v))
FWD(fmi2Status, fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                fmi2String v[]), (c, vr, n, v))
FWD(fmi2Status, fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FWD(fmi2Status, fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))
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
