/*
 * fw_core.c - the core's logging and the instance's life (fw_internal.h), for both FMI
 * versions: the log categories and their gate, fw_log, fw_time, the debug logging setting,
 * a new instance, its start, the experiment's times and the end of initialisation.
 */
#include "fw_internal.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ------------------------------------------------------------------ logging */

const char *fw_category_name(int cat)
{
    switch (cat) {
    case FW_CAT_WARNING: return "logStatusWarning";
    case FW_CAT_DISCARD: return "logStatusDiscard";
    case FW_CAT_ERROR: return "logStatusError";
    case FW_CAT_FATAL: return "logStatusFatal";
    default: return "logAll";
    }
}

static int status_category(FwStatus st)
{
    switch (st) {
    case FW_WARNING: return FW_CAT_WARNING;
    case FW_DISCARD: return FW_CAT_DISCARD;
    case FW_ERROR: return FW_CAT_ERROR;
    case FW_FATAL: return FW_CAT_FATAL;
    default: return FW_CAT_ALL;
    }
}

void fw_logmsg(FwInstance *inst, FwStatus st, const char *fmt, ...)
{
    char buf[FW_MSG_MAX];
    va_list ap;
    int cat = status_category(st);
    if (inst == NULL)
        return;
    if (cat == FW_CAT_ALL && !(inst->logging_on && (inst->log_mask & (1u << FW_CAT_ALL))))
        return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    fw_emit(inst, st, fw_category_name(cat), buf);
}

void fw_log(void *env, int level, const char *msg)
{
    FwInstance *inst = (FwInstance *)env;
    FwStatus st = level >= FW_LOG_ERROR ? FW_ERROR
                : level == FW_LOG_WARNING ? FW_WARNING : FW_OK;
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

FwStatus fw_set_debug_logging(FwInstance *inst, const char *fname, int on, size_t ncat,
                              const char *const categories[])
{
    unsigned mask;
    size_t i;
    if (ncat == 0) {
        inst->logging_on = on ? 1 : 0;
        inst->log_mask = (1u << FW_N_CATEGORIES) - 1u;
        return FW_OK;
    }
    if (categories == NULL) {
        fw_logmsg(inst, FW_ERROR, "%s refused: NULL categories", fname);
        return FW_ERROR;
    }
    mask = inst->logging_on ? inst->log_mask : 0u;
    for (i = 0; i < ncat; i++) {
        int cat, found = -1;
        if (categories[i] == NULL) {
            fw_logmsg(inst, FW_ERROR, "%s refused: category %u is NULL", fname, (unsigned)i);
            return FW_ERROR;
        }
        for (cat = 0; cat < FW_N_CATEGORIES; cat++)
            if (strcmp(categories[i], fw_category_name(cat)) == 0)
                found = cat;
        if (found < 0) {
            fw_logmsg(inst, FW_ERROR, "%s refused: unknown log category '%.200s'", fname,
                      categories[i]);
            return FW_ERROR;
        }
        mask = on ? mask | (1u << found) : mask & ~(1u << found);
    }
    inst->log_mask = mask;
    inst->logging_on = mask != 0u;
    return FW_OK;
}

/* ------------------------------------------------------------------ the instance */

FwInstance *fw_alive(void *c)
{
    FwInstance *inst = (FwInstance *)c;
    return inst != NULL && inst->magic == FW_INSTANCE_MAGIC ? inst : NULL;
}

/* The name of a mode in the version's words (FW_API_MODE_NAMES: one per FwMode, in their
 * order, and the name of an unknown mode last). */
static const char *const MODE_NAMES[7] = { FW_API_MODE_NAMES };

static const char *mode_name(int mode)
{
    int i;
    for (i = 0; i < 6; i++)
        if (mode == 1 << i)
            return MODE_NAMES[i];
    return MODE_NAMES[6];
}

/* The names of the modes in `allowed`, ", " between them, into buf. */
static void mode_list(int allowed, char *buf, size_t n)
{
    size_t used = 0;
    int m;
    buf[0] = '\0';
    for (m = FW_MODE_INSTANTIATED; m <= FW_MODE_ERROR; m <<= 1) {
        if ((allowed & m) && used < n) {
            int k = snprintf(buf + used, n - used, "%s%s", used ? ", " : "", mode_name(m));
            if (k > 0)
                used += (size_t)k;
        }
    }
}

FwInstance *fw_open(void *c, const char *fname, int allowed)
{
    FwInstance *inst = fw_alive(c);
    char list[256];
    if (inst == NULL || (inst->clock.mode & allowed))
        return inst;
    mode_list(allowed, list, sizeof list);
    fw_logmsg(inst, FW_ERROR, FW_API_NOT_ALLOWED, fname, mode_name(inst->clock.mode), list);
    return NULL;
}

FwStatus fw_refuse(void *c, const char *fname, int allowed, const char *why)
{
    FwInstance *inst = fw_open(c, fname, allowed);
    if (inst != NULL)
        fw_logmsg(inst, FW_ERROR, "%s refused: %s", fname, why);
    return FW_ERROR;
}

FwInstance *fw_open_values(void *c, const char *fname, int set, size_t nvr, const void *vr,
                           const void *values)
{
    FwInstance *inst = fw_open(c, fname, set ? SET_MODES : GET_MODES);
    if (inst == NULL)
        return NULL;
    if (set)
        fw_set_refused(inst, 0);
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        fw_logmsg(inst, FW_ERROR, "%s refused: NULL value reference or value array", fname);
        if (set)
            fw_set_refused(inst, 1);
        return NULL;
    }
    return inst;
}

FwStatus fw_refused_whole(FwInstance *inst, const char *fname, FwStatus worst, size_t n)
{
    if (n > 1)
        fw_logmsg(inst, worst, "%s: the call is refused as a whole, no value was changed",
                  fname);
    fw_set_refused(inst, 1);
    return worst;
}

FwStatus fw_to_start(FwInstance *inst)
{
    fw_values_to_start(&inst->v);
    memset(&inst->clock, 0, sizeof inst->clock);
    inst->clock.mode = FW_MODE_INSTANTIATED;
    inst->range_bad_n = 0;
    inst->in.in_range = 0;                  /* the first step checks the start values */
    model_reset(inst);                      /* the model zeroes its state (model.h) */
    return FW_OK;
}

FwStatus fw_set_mode(FwInstance *inst, int mode)
{
    inst->clock.mode = mode;
    return FW_OK;
}

void fw_init_instance(FwInstance *inst, const char *name, const char *resources, int on)
{
    size_t len = fw_bounded_len(name, FW_NAME_MAX);
    if (len > FW_NAME_MAX)
        len = FW_NAME_MAX;
    inst->magic = FW_INSTANCE_MAGIC;
    memcpy(inst->name, name, len);
    inst->name[len] = '\0';
    memcpy(inst->resources, resources, strlen(resources) + 1);
    inst->logging_on = on ? 1 : 0;
    inst->log_mask = (1u << FW_N_CATEGORIES) - 1u;
    fw_input_path_init(&inst->in);
    fw_to_start(inst);
    fw_logmsg(inst, FW_OK, "instantiated %s (%lu bytes), resources in %s", FW_MODEL_IDENTIFIER,
              (unsigned long)sizeof(FwInstance), inst->resources);
}

void fw_free_instance(void *c)
{
    FwInstance *inst = fw_alive(c);
    if (inst == NULL)
        return;
    inst->magic = 0;
    free(inst);
}

FwStatus fw_check_experiment(FwInstance *inst, const char *fname, int tolerance_defined,
                             double tolerance, double start, int stop_defined, double stop)
{
    if (tolerance_defined && !(isfinite(tolerance) && tolerance > 0.0)) {
        fw_logmsg(inst, FW_ERROR, "%s refused: tolerance = %s must be finite and > 0", fname,
                  LK_REPR(tolerance));
        return FW_ERROR;
    }
    if (!isfinite(start)) {
        fw_logmsg(inst, FW_ERROR, "%s refused: startTime = %s must be finite", fname,
                  LK_REPR(start));
        return FW_ERROR;
    }
    if (stop_defined && !(isfinite(stop) && stop >= start)) {
        fw_logmsg(inst, FW_ERROR, "%s refused: stopTime = %s must be finite and >= startTime "
                  "= %s", fname, LK_REPR(stop), LK_REPR(start));
        return FW_ERROR;
    }
    inst->clock.t0 = start;
    return FW_OK;
}

FwStatus fw_exit_init(FwInstance *inst, const char *fname)
{
    char why[FW_MSG_MAX] = "";
    FwStatus st;
    double dt = model_dt(inst);
    if (!(isfinite(dt) && dt > 0.0)) {
        fw_logmsg(inst, FW_ERROR, "%s: the model's dt = %s is not finite and > 0; the instance "
                  "cannot run (" FW_API_PREFIX "Reset to start again)", fname, LK_REPR(dt));
        inst->clock.mode = FW_MODE_ERROR;
        return FW_ERROR;
    }
    inst->clock.dt = dt;
    inst->clock.k = 0;
    inst->clock.phase = 0.0;
    st = (FwStatus)model_setup(inst, why, sizeof why);
    if (st > FW_WARNING) {
        fw_logmsg(inst, FW_ERROR, "%s: parameters inconsistent, the model cannot run: %s ("
                  FW_API_PREFIX "Reset to start again)", fname, why);
        inst->clock.mode = FW_MODE_ERROR;
        return FW_ERROR;
    }
    if (st == FW_WARNING && why[0])
        fw_logmsg(inst, FW_WARNING, "%s", why);
    inst->clock.tuning_dirty = 0;
    inst->clock.mode = FW_MODE_STEP_COMPLETE;
    return st;
}
