/* The orchestrator's communication-step loop in C (lanekeep.system.native_loop).
 *
 * CoSimulation.run's loop of lanekeep/system/cosim.py, call for call: the same FMI functions
 * of the two FMUs (the pointers FMPy resolved), in the same order, with the same arguments,
 * into the same preallocated record table. What it saves is the Python between the calls,
 * which for the native FMUs was most of a run. It holds no state: everything is in the
 * LkLoop the caller passes; it allocates nothing and calls nothing but the FMUs.
 *
 * lk_log is an FMI 2.0 logger (fmi2CallbackLogger) for the same host: it formats the message
 * with its variadic arguments, as the standard has it (a ctypes callback sees no varargs), and
 * appends it to the LkLog its componentEnvironment points to, which the host drains when it
 * reads the messages: no Python call per message.
 *
 * Step i of a run (t = t0 + (k0 + i) * dt):
 *   Gauss-Seidel: plant -> controller, controller fmi2DoStep, controller -> plant, record i;
 *   Jacobi:       plant -> controller and controller -> plant from the values at t,
 *                 record i, controller fmi2DoStep;
 *   then, if i < n, plant fmi2DoStep over [t, t + dt].
 * A status above fmi2Warning stops the loop: `failed_call` names the call, `status` its
 * status, `written` the records complete. C99, -ffp-contract=off (t as Python computes it).
 */
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#define LK_EXPORT __declspec(dllexport)
#else
#define LK_EXPORT __attribute__((visibility("default")))
#endif

typedef int (*LkGetReal)(void *, const unsigned int *, size_t, double *);
typedef int (*LkSetReal)(void *, const unsigned int *, size_t, const double *);
typedef int (*LkGetInt)(void *, const unsigned int *, size_t, int *);
typedef int (*LkDoStep)(void *, double, double, int);

/* fmi2GetReal of `n` outputs of `src` into `buf`, fmi2SetReal of `buf` into `dst`. */
typedef struct {
    LkGetReal get;
    void *src;
    const unsigned int *src_vr;
    LkSetReal set;
    void *dst;
    const unsigned int *dst_vr;
    size_t n;
    double *buf;
} LkTransfer;

/* One FMU's recorded variables of one type: record k is read into base + k * stride, by
 * get_real (fmi2GetReal) or, when that is NULL, by get_int (fmi2GetInteger or
 * fmi2GetBoolean: fmi2Integer and fmi2Boolean are both int). */
typedef struct {
    LkGetReal get_real;
    LkGetInt get_int;
    void *comp;
    const unsigned int *vr;
    size_t n;
    char *base;
    size_t stride;
} LkGroup;

enum {
    LK_CALL_NONE = 0,
    LK_CALL_CTRL_GET, LK_CALL_CTRL_SET, LK_CALL_CTRL_STEP,
    LK_CALL_PLANT_GET, LK_CALL_PLANT_SET, LK_CALL_PLANT_STEP,
    LK_CALL_RECORD
};

typedef struct {
    LkTransfer into_ctrl;            /* plant outputs -> controller inputs */
    LkTransfer into_plant;           /* controller outputs -> plant inputs */
    LkDoStep ctrl_step, plant_step;
    void *ctrl, *plant;
    const LkGroup *groups;
    size_t n_groups;
    double *times;                   /* record k's time at times[k] */
    double t0, dt;
    long long k0;                    /* communication point of record 0 */
    long long n;                     /* plant steps of the run: records 0 .. n */
    int gauss_seidel;
    /* out */
    long long written;               /* records complete */
    long long plant_steps;           /* plant fmi2DoStep calls that returned */
    int failed_call;                 /* LK_CALL_*, LK_CALL_NONE when none failed */
    int failed_group;                /* with LK_CALL_RECORD: the group's index */
    int status;
} LkLoop;

static int transfer_get(const LkTransfer *x)
{
    return x->get(x->src, x->src_vr, x->n, x->buf);
}

static int transfer_set(const LkTransfer *x)
{
    return x->set(x->dst, x->dst_vr, x->n, x->buf);
}

static int record(LkLoop *L, long long k, double t)
{
    size_t g;
    L->times[k] = t;
    for (g = 0; g < L->n_groups; g++) {
        const LkGroup *gr = &L->groups[g];
        char *row = gr->base + (size_t)k * gr->stride;
        int st = gr->get_real != NULL
            ? gr->get_real(gr->comp, gr->vr, gr->n, (double *)(void *)row)
            : gr->get_int(gr->comp, gr->vr, gr->n, (int *)(void *)row);
        if (st > 1) {
            L->failed_group = (int)g;
            return st;
        }
    }
    return 0;
}

#define LK_CALL(which, expr) do { \
        int st_ = (expr); \
        if (st_ > 1) { L->failed_call = (which); L->status = st_; return L->written; } \
    } while (0)

/* Records `first` .. `first + count - 1` (the caller keeps them within 0 .. n); returns
 * the records complete so far. */
LK_EXPORT long long lk_run(LkLoop *L, long long first, long long count)
{
    long long i;
    L->failed_call = LK_CALL_NONE;
    L->status = 0;
    for (i = first; i < first + count; i++) {
        double t = L->t0 + (double)(L->k0 + i) * L->dt;
        if (L->gauss_seidel) {
            LK_CALL(LK_CALL_CTRL_GET, transfer_get(&L->into_ctrl));
            LK_CALL(LK_CALL_CTRL_SET, transfer_set(&L->into_ctrl));
            LK_CALL(LK_CALL_CTRL_STEP, L->ctrl_step(L->ctrl, t, L->dt, 1));
            LK_CALL(LK_CALL_PLANT_GET, transfer_get(&L->into_plant));
            LK_CALL(LK_CALL_PLANT_SET, transfer_set(&L->into_plant));
            LK_CALL(LK_CALL_RECORD, record(L, i, t));
        } else {
            LK_CALL(LK_CALL_CTRL_GET, transfer_get(&L->into_ctrl));
            LK_CALL(LK_CALL_PLANT_GET, transfer_get(&L->into_plant));
            LK_CALL(LK_CALL_CTRL_SET, transfer_set(&L->into_ctrl));
            LK_CALL(LK_CALL_PLANT_SET, transfer_set(&L->into_plant));
            LK_CALL(LK_CALL_RECORD, record(L, i, t));
            LK_CALL(LK_CALL_CTRL_STEP, L->ctrl_step(L->ctrl, t, L->dt, 1));
        }
        L->written = i + 1;
        if (i < L->n) {
            LK_CALL(LK_CALL_PLANT_STEP, L->plant_step(L->plant, t, L->dt, 1));
            L->plant_steps++;
        }
    }
    return L->written;
}

/* ------------------------------------------------------------------ the logger */
/* Messages as records "<status digit><text>\0", appended at len; `lost` counts those that
 * found no memory. */
typedef struct {
    char *buf;
    size_t len, cap;
    size_t lost;
} LkLog;

static int log_reserve(LkLog *L, size_t more)
{
    size_t cap = L->cap ? L->cap : 4096;
    char *p;
    if (L->len + more <= L->cap)
        return 1;
    while (cap < L->len + more) {
        if (cap > ((size_t)-1) / 2)
            return 0;
        cap *= 2;
    }
    p = (char *)realloc(L->buf, cap);
    if (p == NULL)
        return 0;
    L->buf = p;
    L->cap = cap;
    return 1;
}

LK_EXPORT void lk_log(void *env, const char *instance, int status, const char *category,
                      const char *message, ...)
{
    LkLog *L = (LkLog *)env;
    char small[1024];
    char *text = small;
    va_list ap, again;
    int n;
    (void)instance;
    (void)category;
    if (L == NULL || message == NULL)
        return;
    va_start(ap, message);
    va_copy(again, ap);
    n = vsnprintf(small, sizeof small, message, ap);
    va_end(ap);
    if (n >= (int)sizeof small) {               /* a long message: format it again, whole */
        text = (char *)malloc((size_t)n + 1);
        if (text != NULL)
            vsnprintf(text, (size_t)n + 1, message, again);
    }
    va_end(again);
    if (n < 0 || text == NULL || !log_reserve(L, (size_t)n + 2)) {
        L->lost++;
    } else {
        L->buf[L->len++] = (char)('0' + (status >= 0 && status <= 9 ? status : 9));
        memcpy(L->buf + L->len, text, (size_t)n);
        L->len += (size_t)n;
        L->buf[L->len++] = '\0';
    }
    if (text != small)
        free(text);
}

/* The log's memory returned (the host calls it after fmi2FreeInstance). */
LK_EXPORT void lk_log_free(LkLog *L)
{
    if (L == NULL)
        return;
    free(L->buf);
    L->buf = NULL;
    L->len = L->cap = 0;
}

/* The SHA-256 of this file's text when it was built ("" when built without it): a build
   made at install is used only while the source is the one it was built from. */
#ifndef LK_SOURCE_SHA256
#define LK_SOURCE_SHA256 ""
#endif
LK_EXPORT const char *lk_source_sha256(void)
{
    return LK_SOURCE_SHA256;
}
