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
 * flag 2: an illegal call, such as writing an output, or a step <= 0), a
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
#include <math.h>
#include <sys/stat.h>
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
static char cfg_home[CFG_LINE], cfg_path[CFG_LINE], cfg_lib[CFG_LINE], cfg_guid[CFG_LINE];
static char res_dir[PATH_MAX] = "";
static char cfg_pyver[32] = "";               /* X.Y of the recorded Python */           /* realpath of this FMU's resources folder */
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

/* FMI 2.0 co-simulation states (FMI 2.0, 4.2.4): the loader enforces the state machine */
enum { ST_INSTANTIATED = 1, ST_INIT = 2, ST_STEP = 4, ST_TERMINATED = 8, ST_ERROR = 16 };
#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)

typedef struct {
    fmi2Component inner;        /* pythonfmu's component */
    lanekeep_shared *sh;        /* NULL: forward everything */
    fmi2CallbackLogger logger;  /* the host's, for the loader's own refusals */
    fmi2ComponentEnvironment env;
    fmi2CallbackFunctions cb;   /* what pythonfmu is given: our logger, the host's memory */
    int state;                  /* ST_* */
    int logging_on;             /* the host's loggingOn / fmi2SetDebugLogging */
    char name[256];             /* instance name */
} lk_comp;

/* pythonfmu 0.7 forwards its slaves' messages only while logging is on, so errors vanish
   with loggingOn = false. pythonfmu is always given logging on and this logger, which
   passes warnings and errors to the host whatever loggingOn says, and the rest only when
   the host asked for them. The message is the format, with no arguments (pythonfmu's
   convention; the slaves escape '%'): forwarded unchanged. */
static void lk_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st,
                      fmi2String cat, fmi2String msg, ...)
{
    lk_comp *w = (lk_comp *)env;
    if (!w || !w->logger || !msg) return;
    if (st == fmi2OK && !w->logging_on) return;
    /* pythonfmu reports a failed slave construction as "Fatal": the loader returns NULL
       (an error the host can handle), so the message says fmi2Error */
    if (st == fmi2Fatal) st = fmi2Error;
    w->logger(w->env, name ? name : w->name, st, cat ? cat : "logAll", msg);
}

/* a refusal of the loader itself: always logged (the text must hold no '%') */
static void say(lk_comp *w, fmi2Status st, const char *msg)
{
    if (w && w->logger)
        w->logger(w->env, w->name, st, st >= fmi2Error ? "logStatusError" : "logStatusWarning",
                  msg);
}

static const char *state_name(int st)
{
    switch (st) {
    case ST_INSTANTIATED: return "instantiated";
    case ST_INIT: return "initialization mode";
    case ST_STEP: return "step mode";
    case ST_TERMINATED: return "terminated";
    default: return "error";
    }
}

/* 0 if `fn` may be called in the instance's state, else logs why and returns 1 */
static int wrong_state(lk_comp *w, const char *fn, int allowed)
{
    if (w->state & allowed) return 0;
    char msg[200];
    snprintf(msg, sizeof msg, "%s refused: not allowed in the state %s (FMI 2.0, 4.2.4)", fn,
             state_name(w->state));
    say(w, fmi2Error, msg);
    return 1;
}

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
        else if (!strcmp(line, "guid")) snprintf(cfg_guid, sizeof cfg_guid, "%s", val);
        else if (!strcmp(line, "python")) snprintf(cfg_pyver, sizeof cfg_pyver, "%s", val);
    }
    fclose(f);
}

static void override(char *dst, size_t n, const char *env)
{
    const char *v = getenv(env);
    if (v && *v) snprintf(dst, n, "%s", v);
}

/*
 * pythonfmu 0.7 keeps its interpreter state in a static std::shared_ptr (pyState) and
 * also resets it from finalizePythonInterpreter, a destructor run by _dl_fini. At exit
 * the shared_ptr's own static destructor runs first (__run_exit_handlers) and frees the
 * state without clearing the pointer; finalizePythonInterpreter then decrements and
 * destroys it a second time: a double free, found as an abort in libgfortran's
 * close_units (the next free in _dl_fini) with the controller alone in a C host.
 * Calling finalizePythonInterpreter ourselves from a handler registered after
 * pythonfmu's library is loaded (so it runs before that static destructor) clears the
 * pointer once, properly; both later calls then see NULL.
 */
static void (*p_finalize_pythonfmu)(void) = NULL;
static void release_pythonfmu_state(void)
{
    if (p_finalize_pythonfmu) p_finalize_pythonfmu();
    p_finalize_pythonfmu = NULL;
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
    {
        char res[PATH_MAX];
        if (join(res, sizeof res, root, "/resources") && !realpath(res, res_dir)) res_dir[0] = 0;
    }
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
        return;
    }
    *(void **)(&p_finalize_pythonfmu) = dlsym(impl, "finalizePythonInterpreter");
    if (p_finalize_pythonfmu) atexit(release_pythonfmu_state);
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
/* The Python home must hold the standard library of the libpython loaded (its version
   from the library's name, else the recorded one): Py_InitializeEx with a wrong home ends
   the process (init_fs_encoding), so it is checked first. */
static int check_home(void)
{
    char ver[32] = "";
    const char *b = strstr(cfg_lib, "libpython");
    if (b) {
        b += 9;
        size_t k = 0;
        while (k + 1 < sizeof ver && ((b[k] >= '0' && b[k] <= '9') || b[k] == '.')) {
            ver[k] = b[k];
            k++;
        }
        ver[k] = 0;
        while (k && ver[k - 1] == '.') ver[--k] = 0;     /* "3.12." of libpython3.12.so */
    }
    if (!ver[0]) snprintf(ver, sizeof ver, "%s", cfg_pyver);
    if (!cfg_home[0]) {
        snprintf(load_error, sizeof load_error, "lanekeep loader: no Python home recorded in "
                 "resources/lanekeep_python.cfg and LANEKEEP_PYTHONHOME is not set");
        return -1;
    }
    char enc[PATH_MAX];
    struct stat st;
    int n = snprintf(enc, sizeof enc, "%s/lib/python%s/encodings/__init__.py", cfg_home, ver);
    if (!ver[0] || n < 0 || (size_t)n >= sizeof enc || stat(enc, &st) || !S_ISREG(st.st_mode)) {
        snprintf(load_error, sizeof load_error, "lanekeep loader: the Python home %.1000s has "
                 "no standard library of Python %s (no %.1200s); set LANEKEEP_PYTHONHOME to the "
                 "prefix of the Python of %.1000s", cfg_home, ver[0] ? ver : "?", enc, cfg_lib);
        return -1;
    }
    return 0;
}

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
    if (!is_init() && check_home() != 0) {
        pthread_mutex_unlock(&start_lock);
        return -1;
    }
    if (!is_init()) {
        setenv("LANEKEEP_EMBEDDED", "1", 1);   /* read by _pythonfmu_compat.preflight */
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

/* The reason the slave module gave for failing (lanekeep_report), logged by fmi2Instantiate */
static _Thread_local char slave_report[1024] = "";

/* Called by the slave module (lanekeep.fmi._pythonfmu_compat, through ctypes) when it
   cannot run, e.g. numpy missing: pythonfmu would only print a traceback to stderr. */
FMI2_Export int lanekeep_report(const char *msg)
{
    if (!msg) return -1;
    snprintf(slave_report, sizeof slave_report, "%s", msg);
    for (char *p = slave_report; *p; p++)
        if (*p == '%') *p = ' ';                 /* the text becomes a printf format */
    return 0;
}

static int hexval(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* The folder a file: URI names (file:///p, file:/p, file://localhost/p; %XX decoded) into
   out, or 0 when it is not such a URI */
static int uri_path(const char *uri, char *out, size_t n)
{
    const char *p;
    if (!uri || strncmp(uri, "file:", 5)) return 0;
    p = uri + 5;
    if (!strncmp(p, "///", 3)) p += 2;
    else if (!strncmp(p, "//localhost/", 12)) p += 11;
    else if (p[0] == '/' && p[1] != '/') { /* file:/p */ }
    else return 0;
    size_t k = 0;
    for (; *p; p++) {
        int c = (unsigned char)*p;
        if (c == '%') {
            int hi = hexval(p[1]), lo = hi < 0 ? -1 : hexval(p[2]);
            if (hi < 0 || lo < 0) return 0;
            c = hi * 16 + lo;
            p += 2;
        }
        if (c == 0 || k + 1 >= n) return 0;
        out[k++] = (char)c;
    }
    while (k > 1 && out[k - 1] == '/') k--;   /* a trailing slash names the same folder */
    out[k] = 0;
    return 1;
}

/* A refusal of fmi2Instantiate, always logged. The text is the format, with '%' escaped
   (pythonfmu's convention: a Python host receives the format alone). */
static void fail(const fmi2CallbackFunctions *functions, fmi2String instanceName,
                 const char *msg)
{
    char text[2 * (CFG_LINE + 400)];
    size_t k = 0;
    for (const char *p = msg; *p && k + 2 < sizeof text; p++) {
        if (*p == '%') text[k++] = '%';
        text[k++] = *p;
    }
    text[k] = 0;
    if (functions && functions->logger)
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "",
                          fmi2Error, "logStatusError", text);
    else
        fprintf(stderr, "%s\n", msg);
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String guid, fmi2String resourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char msg[CFG_LINE + 400];
    if (!ready()) { fail(functions, instanceName, load_error); return NULL; }
    if (!functions || !functions->logger || !instanceName || !instanceName[0]) {
        fail(functions, instanceName, "lanekeep loader: fmi2Instantiate refused: the instance "
             "name and the logger callback are required (FMI 2.0, 2.1.5)");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        fail(functions, instanceName, "lanekeep loader: fmi2Instantiate refused: this FMU "
             "implements co-simulation only, not Model Exchange");
        return NULL;
    }
    if (!guid || (cfg_guid[0] && strcmp(guid, cfg_guid))) {
        snprintf(msg, sizeof msg, "lanekeep loader: fmi2Instantiate refused: the GUID %.80s is "
                 "not this FMU's (%.80s)", guid ? guid : "(null)", cfg_guid);
        fail(functions, instanceName, msg);
        return NULL;
    }
    char given[PATH_MAX], real[PATH_MAX];
    if (!uri_path(resourceLocation, given, sizeof given) || !realpath(given, real) ||
        !res_dir[0] || strcmp(real, res_dir)) {
        snprintf(msg, sizeof msg, "lanekeep loader: fmi2Instantiate refused: the resource "
                 "location %.300s is not a file: URI of this FMU's resources folder %.300s",
                 resourceLocation ? resourceLocation : "(null)", res_dir);
        fail(functions, instanceName, msg);
        return NULL;
    }
    if (own_python && start_python() != 0) { fail(functions, instanceName, load_error); return NULL; }
    lk_comp *w = (lk_comp *)calloc(1, sizeof *w);
    if (!w) { fail(functions, instanceName, "lanekeep loader: out of memory"); return NULL; }
    w->logger = functions->logger;
    w->env = functions->componentEnvironment;
    w->logging_on = loggingOn != 0;
    w->cb = *functions;
    w->cb.logger = lk_logger;
    w->cb.componentEnvironment = w;
    snprintf(w->name, sizeof w->name, "%s", instanceName);
    char uri[PATH_MAX + 16];
    snprintf(uri, sizeof uri, "file://%s", res_dir);   /* the form pythonfmu reads */
    pending = NULL;
    slave_report[0] = 0;
    fmi2Component c = p_fmi2Instantiate(instanceName, fmuType, guid, uri, &w->cb, visible,
                                        fmi2True);
    w->sh = pending;
    pending = NULL;
    if (!c) {
        snprintf(msg, sizeof msg, "lanekeep loader: the Python slave could not be created: %s",
                 slave_report[0] ? slave_report : "pythonfmu gave no reason (its traceback, if "
                 "any, is on stderr)");
        fail(functions, instanceName, msg);
        free(w);
        return NULL;
    }
    compensate_findclass_decref();
    w->inner = c;
    w->state = ST_INSTANTIATED;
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
    w->state = st <= fmi2Warning ? ST_INSTANTIATED : ST_ERROR;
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
    if (wrong_state(w, "fmi2SetReal", ST_INSTANTIATED | ST_INIT | ST_STEP)) return fmi2Error;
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

/* 0 if every string is non-NULL, at most MAX_STRING bytes and valid UTF-8, else logs why
   (pythonfmu 0.7 decodes with PyUnicode_FromString: a failure there is fmi2Fatal) */
#define MAX_STRING 4096
static int bad_strings(lk_comp *w, const fmi2String value[], size_t n)
{
    for (size_t i = 0; i < n; i++) {
        const unsigned char *p = (const unsigned char *)value[i];
        const char *why = NULL;
        if (!p) why = "a NULL string";
        else if (strnlen((const char *)p, MAX_STRING + 1) > MAX_STRING)
            why = "a string longer than 4096 bytes";
        else
            while (*p && !why) {
                int len = *p < 0x80 ? 1 : (*p >> 5) == 6 ? 2 : (*p >> 4) == 14 ? 3
                          : (*p >> 3) == 30 ? 4 : 0;
                if (!len) { why = "a string that is not UTF-8"; break; }
                for (int k = 1; k < len; k++)
                    if ((p[k] & 0xC0) != 0x80) { why = "a string that is not UTF-8"; break; }
                if (len == 2 && *p < 0xC2) why = "a string that is not UTF-8";
                p += why ? 0 : len;
            }
        if (why) {
            char msg[160];
            snprintf(msg, sizeof msg, "fmi2SetString refused: value %u is %s", (unsigned)i, why);
            say(w, fmi2Error, msg);
            return 1;
        }
    }
    return 0;
}
#define CHECK_STRINGS_fmi2SetString(w, v, n) if (bad_strings(w, v, n)) return fmi2Error;
#define CHECK_STRINGS_fmi2SetInteger(w, v, n)
#define CHECK_STRINGS_fmi2SetBoolean(w, v, n)

#define SETTER(name, T, VT)                                                                 \
    FMI2_Export fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, \
                                const T value[])                                            \
    {                                                                                       \
        if (!ready() || !c) return fmi2Error;                                               \
        lk_comp *w = (lk_comp *)c;                                                          \
        if (wrong_state(w, #name, ST_INSTANTIATED | ST_INIT | ST_STEP)) return fmi2Error;   \
        if (bad_call(w, #name, vr, nvr, value, VT)) return fmi2Error;                       \
        CHECK_STRINGS_##name(w, value, nvr)                                                 \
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
        if (wrong_state(w, #name, ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR))            \
            return fmi2Error;                                                               \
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
    if (wrong_state(w, "fmi2DoStep", ST_STEP)) return fmi2Error;
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0) || fabs(t) > 1e15 || h > 1e15) {
        char msg[200];
        snprintf(msg, sizeof msg, "fmi2DoStep refused: the communication point %g s and step "
                 "size %g s must be finite, the step > 0", t, h);
        say(w, fmi2Error, msg);
        return fmi2Error;
    }
    fmi2Status st = p_fmi2DoStep(w->inner, t, h, noSet);
    if (st == fmi2Discard && w->sh && w->sh->refused >= 2) return fmi2Error;
    if (st != fmi2OK) return st > fmi2Discard ? fmi2Error : st;
    return refused(w, st, fmi2Warning);
}

/* ---- life cycle, states, forwards ------------------------------------------------ */

/* `args` name the component `c`: it is pythonfmu's inside the body */
#define FWD(ret, name, allowed, params, args)                                                \
    FMI2_Export ret name params                                                              \
    {                                                                                        \
        if (!ready() || !p_##name || !c) return (ret)fmi2Error;                              \
        if (wrong_state((lk_comp *)c, #name, allowed)) return (ret)fmi2Error;                \
        c = inner(c);                                                                        \
        return p_##name args;                                                                \
    }

/* the host's choice is kept here; pythonfmu always logs to lk_logger, which filters */
FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                                           const fmi2String cat[])
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    if (n && !cat) { say(w, fmi2Error, "fmi2SetDebugLogging refused: categories NULL"); return fmi2Error; }
    for (size_t i = 0; i < n; i++)
        if (!cat[i]) { say(w, fmi2Error, "fmi2SetDebugLogging refused: a NULL category"); return fmi2Error; }
    w->logging_on = on != 0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol,
                                           fmi2Real t0, fmi2Boolean stopDef, fmi2Real t1)
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    if (wrong_state(w, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    if (!isfinite(t0) || fabs(t0) > 1e15 || (stopDef && (!isfinite(t1) || t1 < t0)) ||
        (tolDef && !(tol > 0.0 && isfinite(tol)))) {
        say(w, fmi2Error, "fmi2SetupExperiment refused: the start time must be finite, a "
            "defined stop time finite and not before it, a defined tolerance finite and > 0");
        return fmi2Error;
    }
    return p_fmi2SetupExperiment(w->inner, tolDef, tol, t0, stopDef, t1);
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    if (wrong_state(w, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    fmi2Status st = p_fmi2EnterInitializationMode(w->inner);
    if (st <= fmi2Warning) w->state = ST_INIT;
    return st;
}

/* a refused initialisation (inconsistent parameters) is fmi2Error, not OK with a log */
FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    if (wrong_state(w, "fmi2ExitInitializationMode", ST_INIT)) return fmi2Error;
    fmi2Status st = refused(w, p_fmi2ExitInitializationMode(w->inner), fmi2Error);
    w->state = st <= fmi2Warning ? ST_STEP : ST_ERROR;
    return st;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c)
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    if (wrong_state(w, "fmi2Terminate", ST_STEP | ST_ERROR)) return fmi2Error;
    fmi2Status st = p_fmi2Terminate(w->inner);
    w->state = ST_TERMINATED;
    return st;
}

/* A state handed to the host: pythonfmu's, with the loader's FMI state beside it, so a
   restore puts both back. A serialised state carries the same in an 8-byte header. */
#define LK_STATE_MAGIC 0x4c4b5354u               /* "LKST" */
typedef struct { uint32_t magic; int32_t state; fmi2FMUstate inner; } lk_state;
static const unsigned char SER_MAGIC[4] = {'L', 'K', 'S', '1'};

static lk_state *own_state(lk_comp *w, const char *fn, fmi2FMUstate s)
{
    lk_state *x = (lk_state *)s;
    if (!x || x->magic != LK_STATE_MAGIC) {
        char msg[160];
        snprintf(msg, sizeof msg, "%s refused: %s", fn, x ? "not a state of this FMU" :
                 "the state is NULL");
        say(w, fmi2Error, msg);
        return NULL;
    }
    return x;
}

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    if (wrong_state(w, "fmi2GetFMUstate", ST_ANY)) return fmi2Error;
    if (!s) { say(w, fmi2Error, "fmi2GetFMUstate refused: the state pointer is NULL"); return fmi2Error; }
    lk_state *x = (lk_state *)*s;
    if (x && x->magic != LK_STATE_MAGIC) {
        say(w, fmi2Error, "fmi2GetFMUstate refused: *state is neither NULL nor a state of "
            "this FMU");
        return fmi2Error;
    }
    fmi2FMUstate in = x ? x->inner : NULL;
    fmi2Status st = p_fmi2GetFMUstate(w->inner, &in);
    if (st > fmi2Warning) return st;
    if (!x) {
        x = (lk_state *)calloc(1, sizeof *x);
        if (!x) { say(w, fmi2Error, "fmi2GetFMUstate: out of memory"); return fmi2Error; }
        x->magic = LK_STATE_MAGIC;
    }
    x->inner = in;
    x->state = w->state;
    *s = x;
    return st;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    if (!ready() || !p_fmi2SetFMUstate || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    if (wrong_state(w, "fmi2SetFMUstate", ST_ANY)) return fmi2Error;
    lk_state *x = own_state(w, "fmi2SetFMUstate", s);
    if (!x) return fmi2Error;
    if (!x->inner) {
        say(w, fmi2Error, "fmi2SetFMUstate refused: the bytes it was deserialised from are not "
            "a serialised state of this FMU; the state is unchanged");
        return fmi2Error;
    }
    fmi2Status st = refused(w, p_fmi2SetFMUstate(w->inner, x->inner), fmi2Error);
    if (st <= fmi2Warning) w->state = x->state;
    return st;
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    if (!s) { say(w, fmi2Error, "fmi2FreeFMUstate refused: the state pointer is NULL"); return fmi2Error; }
    if (!*s) return fmi2OK;                        /* freeing nothing is allowed */
    lk_state *x = own_state(w, "fmi2FreeFMUstate", *s);
    if (!x) return fmi2Error;
    fmi2Status st = x->inner ? p_fmi2FreeFMUstate(w->inner, &x->inner) : fmi2OK;
    x->magic = 0;
    free(x);
    *s = NULL;
    return st;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    if (!n) { say(w, fmi2Error, "fmi2SerializedFMUstateSize refused: size pointer NULL"); return fmi2Error; }
    lk_state *x = own_state(w, "fmi2SerializedFMUstateSize", s);
    if (!x) return fmi2Error;
    if (!x->inner) { say(w, fmi2Error, "fmi2SerializedFMUstateSize refused: a foreign state"); return fmi2Error; }
    size_t k = 0;
    fmi2Status st = p_fmi2SerializedFMUstateSize(w->inner, x->inner, &k);
    if (st <= fmi2Warning) *n = k + 8;
    return st;
}

/* only the state's own bytes are written (pythonfmu 0.7 copies `n` bytes from a buffer of
   the state's size: an over-read when the host's buffer is larger, as FMI allows) */
FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[],
                                             size_t n)
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    lk_state *x = own_state(w, "fmi2SerializeFMUstate", s);
    if (!x) return fmi2Error;
    if (!x->inner) { say(w, fmi2Error, "fmi2SerializeFMUstate refused: a foreign state"); return fmi2Error; }
    size_t k = 0;
    if (!b) { say(w, fmi2Error, "fmi2SerializeFMUstate refused: the buffer is NULL"); return fmi2Error; }
    fmi2Status st = p_fmi2SerializedFMUstateSize(w->inner, x->inner, &k);
    if (st > fmi2Warning) return st;
    if (n < k + 8) {
        say(w, fmi2Error, "fmi2SerializeFMUstate refused: the buffer is smaller than "
            "fmi2SerializedFMUstateSize");
        return fmi2Error;
    }
    memcpy(b, SER_MAGIC, 4);
    int32_t fs = x->state;
    memcpy(b + 4, &fs, 4);
    return p_fmi2SerializeFMUstate(w->inner, x->inner, b + 8, k);
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                               fmi2FMUstate *s)
{
    if (!ready() || !c) return fmi2Error;
    lk_comp *w = (lk_comp *)c;
    int32_t fs = 0;
    if (!b || !s) {
        say(w, fmi2Error, "fmi2DeSerializeFMUstate refused: a NULL buffer or state pointer");
        return fmi2Error;
    }
    if (n < 8 || memcmp(b, SER_MAGIC, 4) ||
        (memcpy(&fs, b + 4, 4), fs != ST_INSTANTIATED && fs != ST_INIT && fs != ST_STEP &&
         fs != ST_TERMINATED && fs != ST_ERROR)) {
        /* only read here: a state fmi2SetFMUstate refuses (and fmi2FreeFMUstate frees) */
        lk_state *f = (lk_state *)calloc(1, sizeof *f);
        if (!f) { say(w, fmi2Error, "fmi2DeSerializeFMUstate: out of memory"); return fmi2Error; }
        f->magic = LK_STATE_MAGIC;
        *s = f;
        return fmi2OK;
    }
    lk_state *x = (lk_state *)calloc(1, sizeof *x);
    if (!x) { say(w, fmi2Error, "fmi2DeSerializeFMUstate: out of memory"); return fmi2Error; }
    fmi2Status st = p_fmi2DeSerializeFMUstate(w->inner, b + 8, n - 8, &x->inner);
    if (st > fmi2Warning || !x->inner) { free(x); return st > fmi2Warning ? st : fmi2Error; }
    x->magic = LK_STATE_MAGIC;
    x->state = fs;
    *s = x;
    return st;
}

/* not provided (modelDescription: providesDirectionalDerivative false, no input
   derivatives, maxOutputDerivativeOrder 0) */
static fmi2Status unsupported(fmi2Component c, const char *msg)
{
    if (c) say((lk_comp *)c, fmi2Error, msg);
    return fmi2Error;
}
FMI2_Export fmi2Status fmi2GetDirectionalDerivative(
    fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
    size_t nz, const fmi2Real dv[], fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative refused: not provided by this FMU");
}
FMI2_Export fmi2Status fmi2SetRealInputDerivatives(
    fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[],
    const fmi2Real v[])
{
    (void)vr; (void)n; (void)o; (void)v;
    return unsupported(c, "fmi2SetRealInputDerivatives refused: not provided by this FMU");
}
FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(
    fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[],
    fmi2Real v[])
{
    (void)vr; (void)n; (void)o; (void)v;
    return unsupported(c, "fmi2GetRealOutputDerivatives refused: not provided by this FMU");
}

FWD(fmi2Status, fmi2CancelStep, ST_STEP, (fmi2Component c), (c))
#define STATUS_FWD(name, T)                                                                  \
    FMI2_Export fmi2Status name(fmi2Component c, const fmi2StatusKind k, T *v)               \
    {                                                                                        \
        if (!ready() || !p_##name || !c) return fmi2Error;                                   \
        if (wrong_state((lk_comp *)c, #name, ST_STEP | ST_TERMINATED | ST_ERROR))            \
            return fmi2Error;                                                                \
        if (!v) { say((lk_comp *)c, fmi2Error, #name " refused: value pointer NULL");        \
                  return fmi2Error; }                                                        \
        return p_##name(inner(c), k, v);                                                     \
    }
STATUS_FWD(fmi2GetStatus, fmi2Status)
STATUS_FWD(fmi2GetRealStatus, fmi2Real)
STATUS_FWD(fmi2GetIntegerStatus, fmi2Integer)
STATUS_FWD(fmi2GetBooleanStatus, fmi2Boolean)
STATUS_FWD(fmi2GetStringStatus, fmi2String)
