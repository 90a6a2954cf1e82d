/*
 * fw_state.c - the core's FMU states (fw_internal.h), for both FMI versions: a snapshot of the
 * clock, the values and the model's state with a header (tag, format version, GUID or
 * instantiation token, sizes, checksum), validated completely, values and model state
 * included, before anything is changed; get, set, free, serialise and deserialise (a
 * serialised state is exactly the snapshot's bytes). The tags, the format version and the
 * words of the messages are the version's (FW_STATE_*, FW_TOKEN_NAME, FW_API_STATE).
 */
#include "fw_internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define FW_GUID_MAX 64

/* compile-time check of the generated table */
typedef char fw_guid_fits[(sizeof(FW_GUID) <= FW_GUID_MAX) ? 1 : -1];

/* ------------------------------------------------------------------ the snapshot */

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

/* The header: ours (tag, format version, GUID, sizes) and intact (checksum). */
static int check_header(const FwSnapshot *s, char *why, size_t n)
{
    if (s->h.magic != FW_STATE_MAGIC) {
        snprintf(why, n, "not an FMU state of the " FW_STATE_OWNER "%s",
                 s->h.magic == FW_STATE_FREED ? " (it was freed)" : "");
        return 1;
    }
    if (s->h.version != FW_STATE_VERSION) {
        snprintf(why, n, "state format version %u, this FMU reads version %u", s->h.version,
                 FW_STATE_VERSION);
        return 1;
    }
    if (memchr(s->h.guid, '\0', sizeof s->h.guid) == NULL || strcmp(s->h.guid, FW_GUID)) {
        snprintf(why, n, "a state of another FMU (" FW_TOKEN_NAME " %.64s, this FMU is %s)",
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
    return 0;
}

/* The clock: a known FMI state, a counted time that can continue. */
static int check_clock(const FwClock *c, char *why, size_t n)
{
    int mode = c->mode;
    if (mode != FW_MODE_INSTANTIATED && mode != FW_MODE_INIT && mode != FW_MODE_STEP_COMPLETE
        && mode != FW_MODE_STEP_FAILED && mode != FW_MODE_TERMINATED && mode != FW_MODE_ERROR) {
        snprintf(why, n, "unknown FMI state %d", mode);
        return 1;
    }
    if ((c->tuning_dirty != 0 && c->tuning_dirty != 1) || c->k < 0
        || !isfinite(c->t0) || !isfinite(c->dt) || c->dt < 0.0
        || !(c->phase >= 0.0) || (c->phase > 0.0 && !(c->phase < c->dt))
        || ((mode & (FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED | FW_MODE_TERMINATED))
            && !(c->dt > 0.0))) {
        snprintf(why, n, "inconsistent clock (k = %lld, t0 = %s, dt = %s, phase = %s)",
                 c->k, LK_REPR(c->t0), LK_REPR(c->dt), LK_REPR(c->phase));
        return 1;
    }
    return 0;
}

/* Every value against the table: Booleans, terminated strings, constants, ranges. */
static int check_values(const FwValues *v, char *why, size_t n)
{
    const FwVar *t = fw_var_table();
    unsigned vr;
    for (vr = 0; vr < FW_NVARS; vr++) {
        const FwVar *var = &t[vr];
        char reason[FW_MSG_MAX];
        const void *p = NULL;
        switch (var->type) {
        case FW_REAL: p = &v->r[var->slot]; break;
        case FW_INTEGER: p = &v->i[var->slot]; break;
        case FW_BOOLEAN:
            if (v->b[var->slot] != 1 && v->b[var->slot] != 0) {
                snprintf(why, n, "%s = %d is not a Boolean", var->name, (int)v->b[var->slot]);
                return 1;
            }
            break;
        case FW_STRING:
            if (memchr(v->s[var->slot], '\0', sizeof v->s[var->slot]) == NULL) {
                snprintf(why, n, "%s is not a terminated string", var->name);
                return 1;
            }
            p = v->s[var->slot];
            break;
        }
        if (var->kind == FW_CONSTANT && var->type == FW_INTEGER
            && v->i[var->slot] != (FwInteger)var->start) {
            snprintf(why, n, "constant %s = %d differs from %d", var->name,
                     (int)v->i[var->slot], (int)var->start);
            return 1;
        }
        if (p != NULL && fw_check_range(var, p, reason, sizeof reason)) {
            snprintf(why, n, "%s", reason);
            return 1;
        }
    }
    return 0;
}

/* Is s a complete, consistent state of this FMU? 0 yes, else the reason. Reads only s. */
static int check_snapshot(FwInstance *inst, const FwSnapshot *s, char *why, size_t n)
{
    return check_header(s, why, n) || check_clock(&s->clock, why, n)
        || check_values(&s->v, why, n)
        || model_check_state(inst, &s->clock, &s->v, &s->state, why, n);
}

static void restore_snapshot(FwInstance *inst, const FwSnapshot *s)
{
    inst->clock = s->clock;
    memcpy(&inst->v, &s->v, sizeof inst->v);
    memcpy(&inst->state, &s->state, sizeof inst->state);
    inst->in.in_range = 0;                  /* the next step checks the restored inputs */
}

/* ------------------------------------------------------------------ the state functions */

FwStatus fw_state_get(FwInstance *inst, const char *fname, void **state)
{
    FwSnapshot *s;
    if (state == NULL) {
        fw_logmsg(inst, FW_ERROR, "%s refused: NULL " FW_API_STATE " pointer", fname);
        return FW_ERROR;
    }
    s = (FwSnapshot *)*state;
    if (s != NULL && s->h.magic != FW_STATE_MAGIC) {
        fw_logmsg(inst, FW_ERROR, "%s refused: *" FW_API_STATE " is neither NULL nor a state "
                  "of this FMU", fname);
        return FW_ERROR;
    }
    if (s == NULL) {
        s = (FwSnapshot *)calloc(1, sizeof *s);
        if (s == NULL) {
            fw_logmsg(inst, FW_ERROR, "%s: out of memory", fname);
            return FW_ERROR;
        }
    }
    fill_snapshot(s, inst);
    *state = s;
    return FW_OK;
}

FwStatus fw_state_set(FwInstance *inst, const char *fname, const void *state)
{
    char why[FW_MSG_MAX];
    if (state == NULL) {
        fw_logmsg(inst, FW_ERROR, "%s refused: NULL state; the instance is unchanged", fname);
        return FW_ERROR;
    }
    if (check_snapshot(inst, (const FwSnapshot *)state, why, sizeof why)) {
        fw_logmsg(inst, FW_ERROR, "%s refused: %s; the instance is unchanged", fname, why);
        return FW_ERROR;
    }
    restore_snapshot(inst, (const FwSnapshot *)state);
    return FW_OK;
}

FwStatus fw_state_free(FwInstance *inst, const char *fname, void **state)
{
    FwSnapshot *s;
    if (state == NULL) {
        fw_logmsg(inst, FW_ERROR, "%s refused: NULL " FW_API_STATE " pointer", fname);
        return FW_ERROR;
    }
    s = (FwSnapshot *)*state;
    if (s == NULL)
        return FW_OK;
    if (s->h.magic != FW_STATE_MAGIC) {
        fw_logmsg(inst, FW_ERROR, "%s refused: not a state of this FMU%s", fname,
                  s->h.magic == FW_STATE_FREED ? " (already freed)" : "");
        return FW_ERROR;
    }
    s->h.magic = FW_STATE_FREED;
    free(s);
    *state = NULL;
    return FW_OK;
}

FwStatus fw_state_size(FwInstance *inst, const char *fname, const void *state, size_t *size)
{
    if (state == NULL || size == NULL) {
        fw_logmsg(inst, FW_ERROR, "%s refused: NULL %s", fname,
                  state == NULL ? "state" : "size pointer");
        return FW_ERROR;
    }
    if (((const FwSnapshot *)state)->h.magic != FW_STATE_MAGIC) {
        fw_logmsg(inst, FW_ERROR, "%s refused: not a state of this FMU", fname);
        return FW_ERROR;
    }
    *size = sizeof(FwSnapshot);
    return FW_OK;
}

FwStatus fw_state_serialize(FwInstance *inst, const char *fname, const void *state,
                            unsigned char *buf, size_t size)
{
    char why[FW_MSG_MAX];
    if (state == NULL || buf == NULL) {
        fw_logmsg(inst, FW_ERROR, "%s refused: NULL %s", fname,
                  state == NULL ? "state" : "buffer");
        return FW_ERROR;
    }
    if (size < sizeof(FwSnapshot)) {
        fw_logmsg(inst, FW_ERROR, "%s refused: buffer of %lu bytes, the state needs %lu ("
                  FW_API_PREFIX "Serialized" FW_API_STATE "Size)", fname, (unsigned long)size,
                  (unsigned long)sizeof(FwSnapshot));
        return FW_ERROR;
    }
    if (check_snapshot(inst, (const FwSnapshot *)state, why, sizeof why)) {
        fw_logmsg(inst, FW_ERROR, "%s refused: %s", fname, why);
        return FW_ERROR;
    }
    memcpy(buf, state, sizeof(FwSnapshot));   /* exactly the state's bytes */
    return FW_OK;
}

FwStatus fw_state_deserialize(FwInstance *inst, const char *fname, const unsigned char *buf,
                              size_t size, void **state)
{
    char why[FW_MSG_MAX];
    FwSnapshot *s;
    if (buf == NULL || state == NULL) {
        fw_logmsg(inst, FW_ERROR, "%s refused: NULL %s", fname,
                  buf == NULL ? "buffer" : FW_API_STATE " pointer");
        return FW_ERROR;
    }
    if (size != sizeof(FwSnapshot)) {
        fw_logmsg(inst, FW_ERROR, "%s refused: %lu bytes, a state of this FMU has %lu%s", fname,
                  (unsigned long)size, (unsigned long)sizeof(FwSnapshot),
                  size < sizeof(FwSnapshot) ? " (truncated)" : "");
        return FW_ERROR;
    }
    s = (FwSnapshot *)calloc(1, sizeof *s);
    if (s == NULL) {
        fw_logmsg(inst, FW_ERROR, "%s: out of memory", fname);
        return FW_ERROR;
    }
    memcpy(s, buf, sizeof *s);
    if (check_snapshot(inst, s, why, sizeof why)) {
        free(s);
        fw_logmsg(inst, FW_ERROR, "%s refused: %s", fname, why);
        return FW_ERROR;
    }
    if (*state != NULL && ((FwSnapshot *)*state)->h.magic == FW_STATE_MAGIC) {
        memcpy(*state, s, sizeof *s);       /* update the host's state in place */
        free(s);
    } else {
        *state = s;
    }
    return FW_OK;
}
