/*
 * fw_values.c - the core's value arrays (fw_internal.h), for both FMI versions: every
 * variable at its start, the table's range checks, the checks of one write and its store.
 * The layers resolve value references and convert their version's types; a set call is
 * validated as a whole before anything is stored.
 */
#include "fw_internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

size_t fw_bounded_len(const char *s, size_t max)
{
    size_t n = 0;
    while (n <= max && s[n] != '\0')
        n++;
    return n;                       /* max + 1 means "longer than max" */
}

void fw_values_to_start(FwValues *v)
{
    const FwVar *t = fw_var_table();
    unsigned vr;
    memset(v, 0, sizeof *v);
    for (vr = 0; vr < FW_NVARS; vr++) {
        switch (t[vr].type) {
        case FW_REAL: v->r[t[vr].slot] = t[vr].start; break;
        case FW_INTEGER: v->i[t[vr].slot] = (FwInteger)t[vr].start; break;
        case FW_BOOLEAN: v->b[t[vr].slot] = t[vr].start != 0.0 ? 1 : 0; break;
        case FW_STRING: {
            size_t len = fw_bounded_len(t[vr].start_str, FW_STRING_MAX);
            if (len > FW_STRING_MAX)
                len = FW_STRING_MAX;
            memcpy(v->s[t[vr].slot], t[vr].start_str, len);
            v->s[t[vr].slot][len] = '\0';
            break;
        }
        }
    }
}

int fw_check_range(const FwVar *var, const void *value, char *why, size_t n)
{
    if (var->type == FW_REAL) {
        double x = *(const FwReal *)value;
        if (var->kind == FW_INPUT || var->kind == FW_OUTPUT || var->kind == FW_LOCAL)
            return 0;               /* inputs are the model's to clamp or reject */
        if (!isfinite(x) || (var->has_min && x < var->min) || (var->has_max && x > var->max)) {
            snprintf(why, n, "%s = %s refused: must be finite in [%g, %g]%s%s",
                     var->name, LK_REPR(x), var->has_min ? var->min : -HUGE_VAL,
                     var->has_max ? var->max : HUGE_VAL, var->unit[0] ? " " : "", var->unit);
            return 1;
        }
    } else if (var->type == FW_INTEGER) {
        double x = (double)*(const FwInteger *)value;
        if (var->kind == FW_OUTPUT || var->kind == FW_LOCAL)
            return 0;
        if ((var->has_min && x < var->min) || (var->has_max && x > var->max)) {
            snprintf(why, n, "%s = %d refused: must be an integer in [%.0f, %.0f]", var->name,
                     (int)*(const FwInteger *)value, var->has_min ? var->min : -2147483648.0,
                     var->has_max ? var->max : 2147483647.0);
            return 1;
        }
    } else if (var->type == FW_STRING) {
        const char *s = (const char *)value;
        if (fw_bounded_len(s, FW_STRING_MAX) > FW_STRING_MAX) {
            snprintf(why, n, "%s refused: a String value may be at most %d bytes long",
                     var->name, FW_STRING_MAX);
            return 1;
        }
    }
    return 0;
}

FwStatus fw_check_write(const FwInstance *inst, unsigned row, const void *p, char *why,
                        size_t n)
{
    const FwVar *var = &fw_var_table()[row];
    if (var->kind == FW_OUTPUT || var->kind == FW_LOCAL || var->kind == FW_CONSTANT) {
        snprintf(why, n, "%s is %s: it cannot be set", var->name,
                 var->kind == FW_OUTPUT ? "an output" : var->kind == FW_LOCAL ? "a local"
                 : "a constant");
        return FW_ERROR;
    }
    if (p == NULL) {
        snprintf(why, n, "%s refused: NULL string", var->name);
        return FW_ERROR;
    }
    if (var->kind == FW_PARAMETER && inst->clock.mode == FW_MODE_STEP_COMPLETE) {
        snprintf(why, n, "%s is a fixed parameter: it can only be set before " FW_API_PREFIX
                 "ExitInitializationMode (now in " FW_API_STEP_MODE "); value kept", var->name);
        return FW_DISCARD;
    }
    if (fw_check_range(var, p, why, n))
        return FW_DISCARD;
    if (model_check_write(inst, row, p, why, n))
        return FW_DISCARD;
    return FW_OK;
}

void fw_store(FwInstance *inst, unsigned row, const void *p)
{
    const FwVar *var = &fw_var_table()[row];
    switch (var->type) {
    case FW_REAL: inst->v.r[var->slot] = *(const FwReal *)p; break;
    case FW_INTEGER: inst->v.i[var->slot] = *(const FwInteger *)p; break;
    case FW_BOOLEAN: inst->v.b[var->slot] = *(const FwBoolean *)p ? 1 : 0; break;
    default: {
        const char *s = (const char *)p;
        size_t len = strlen(s);             /* <= FW_STRING_MAX, checked */
        memset(inst->v.s[var->slot], 0, sizeof inst->v.s[var->slot]);
        memcpy(inst->v.s[var->slot], s, len);
        break;
    }
    }
    if (var->kind == FW_TUNABLE && inst->clock.mode == FW_MODE_STEP_COMPLETE)
        inst->clock.tuning_dirty = 1;
    if (var->kind == FW_INPUT && var->type == FW_REAL) {
        double x = inst->v.r[var->slot];
        if (x < inst->in.lo[var->slot] || x > inst->in.hi[var->slot])
            inst->in.in_range = 0;
    }
}

void fw_input_path_init(FwInputPath *p)
{
    const FwVar *t = fw_var_table();
    unsigned vr, cur_vr = 0, cur_slot = 0, cur_n = 0;
    memset(p, 0, sizeof *p);
    for (vr = 0; vr < FW_NVARS; vr++) {
        const FwVar *var = &t[vr];
        p->slot[vr] = -1;
        if (var->type != FW_REAL || var->kind != FW_INPUT) {
            cur_n = 0;                      /* a run is of consecutive value references */
            continue;
        }
        p->slot[vr] = (int)var->slot;
        p->lo[var->slot] = var->has_min ? var->min : -HUGE_VAL;
        p->hi[var->slot] = var->has_max ? var->max : HUGE_VAL;
        if (cur_n > 0 && var->slot == cur_slot + cur_n) {
            cur_n++;
        } else {
            cur_vr = vr;
            cur_slot = var->slot;
            cur_n = 1;
        }
        if (cur_n > p->run_n) {             /* the longest run, the first of equal ones */
            p->run_vr = cur_vr;
            p->run_slot = cur_slot;
            p->run_n = cur_n;
        }
    }
}

/* A set call's run of Real inputs from slot s: the values copied as they come, 1 if every
 * one lies within its range, else 0. NaN does (it is not checked, as at the step); an
 * infinity beyond a finite bound does not (the step then checks, and lets it pass). Two
 * values at a time with SSE2 (x86-64), the same test. */
static int store_run(FwInstance *inst, unsigned s, size_t nvr, const FwReal x[])
{
    const double *lo = inst->in.lo + s, *hi = inst->in.hi + s;
    double *r = &inst->v.r[s];
    size_t i = 0;
    int out = 0;
#if defined(__SSE2__)
    __m128d bad = _mm_setzero_pd();
    for (; i + 2 <= nvr; i += 2) {
        __m128d v = _mm_loadu_pd(x + i);
        _mm_storeu_pd(r + i, v);
        bad = _mm_or_pd(bad, _mm_or_pd(_mm_cmplt_pd(v, _mm_loadu_pd(lo + i)),
                                       _mm_cmpgt_pd(v, _mm_loadu_pd(hi + i))));
    }
    out = _mm_movemask_pd(bad) != 0;
#endif
    for (; i < nvr; i++) {
        r[i] = x[i];
        out |= (x[i] < lo[i]) | (x[i] > hi[i]);
    }
    return !out;
}

/* 1 if vr[0..nvr) are vr[0], vr[0] + 1, ... (four at a time with SSE2) */
static int consecutive(const unsigned vr[], size_t nvr)
{
    unsigned d = 0;
    size_t i = 0;
#if defined(__SSE2__)
    __m128i want = _mm_setr_epi32((int)vr[0], (int)(vr[0] + 1u), (int)(vr[0] + 2u),
                                  (int)(vr[0] + 3u));
    __m128i diff = _mm_setzero_si128(), four = _mm_set1_epi32(4);
    for (; i + 4 <= nvr; i += 4) {
        diff = _mm_or_si128(diff, _mm_xor_si128(
            _mm_loadu_si128((const __m128i *)(const void *)(vr + i)), want));
        want = _mm_add_epi32(want, four);
    }
    d = _mm_movemask_epi8(_mm_cmpeq_epi32(diff, _mm_setzero_si128())) != 0xFFFF;
#endif
    for (; i < nvr; i++)
        d |= vr[i] ^ (vr[0] + (unsigned)i);
    return d == 0;
}

int fw_set_real_inputs(FwInstance *inst, const unsigned vr[], size_t nvr, const FwReal x[])
{
    const FwInputPath *p = &inst->in;
    size_t i;
    int out = 0;
    if (nvr == 0)
        return 1;
    if (vr[0] >= p->run_vr && vr[0] - p->run_vr < p->run_n
        && nvr <= p->run_n - (vr[0] - p->run_vr) && consecutive(vr, nvr)) {
        if (!store_run(inst, p->run_slot + (vr[0] - p->run_vr), nvr, x))
            inst->in.in_range = 0;          /* consecutive inputs in consecutive slots */
        return 1;
    }
    for (i = 0; i < nvr; i++)               /* every reference first: a Real input? */
        if (vr[i] >= FW_NVARS || p->slot[vr[i]] < 0)
            return 0;
    for (i = 0; i < nvr; i++) {
        unsigned s = (unsigned)p->slot[vr[i]];
        inst->v.r[s] = x[i];
        out |= (x[i] < p->lo[s]) | (x[i] > p->hi[s]);
    }
    if (out)
        inst->in.in_range = 0;
    return 1;
}
