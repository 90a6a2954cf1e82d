/*
 * Glue of the native plant FMU: the framework's model hooks (fmu_src/framework/model.h) on
 * the plant core (bp_plant.h, bp_csv.h), as lanekeep.fmi.plant_slave.PlantSlave binds the library:
 *
 * - a String parameter names a CSV inside the FMU's resources folder: relative, no "..",
 *   no drive or backslash, an existing file (refused otherwise, naming only the path);
 *   road_direction 0 is refused (+1 or -1);
 * - fmi2ExitInitializationMode: every scalar parameter by its name (bp_params_set), the
 *   tables read with bp_csv_read (a speed table over distance when its header starts
 *   with "s"), bp_setup (checks, road, camera, the outputs at t0), published;
 * - each model step: bp_do_step with the input delta (one plant sample, the camera ticks),
 *   the outputs published; the core's messages go to the FMI logger;
 * - a part of a sample interval (a host step that is not a multiple of dt, issue 20):
 *   bp_advance (model 0's exact ZOH over the part, model 1's RK4 in sub-steps no longer than
 *   a whole dt's), the camera only at the sample instants;
 * - an FMU state is (params, model, state): checked with bp_check_params, bp_check_state.
 */
#include "model.h"

#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "bp_csv.h"
#include "lk_repr.h"

/* the outputs are contiguous Real slots in the core's order (checked in model_setup) */
typedef char bp_outputs_fit[(FW_R_a_y - FW_R_left_ey + 1 == BP_NOUT) ? 1 : -1];

double model_dt(const FwInstance *inst)
{
    return inst->v.r[FW_R_dt];
}

/* The state zeroed, but of the road grid (3.2 MB, most of the state) only the points the last
 * road used: the points past grid_n are zero from calloc and are never written (bp_road_init
 * writes 0 .. grid_n) nor read, so this is the whole memset's result in a fraction of its
 * time (a sweep resets an instance for every run). */
typedef char bp_grid_is_contiguous[offsetof(bp_road, Y) == offsetof(bp_road, X)
                                   + BP_GRID_MAX * sizeof(double) ? 1 : -1];

void model_reset(FwInstance *inst)
{
    ModelState *s = &inst->state;
    bp_road *road = &s->m.road;
    char *base = (char *)s;
    char *grid = (char *)road->X, *grid_end = (char *)(road->Y + BP_GRID_MAX);
    size_t used = road->grid_n >= 0 && road->grid_n < BP_GRID_MAX
                  ? (size_t)road->grid_n + 1 : (size_t)BP_GRID_MAX;
    memset(road->X, 0, used * sizeof road->X[0]);
    memset(road->Y, 0, used * sizeof road->Y[0]);
    memset(base, 0, (size_t)(grid - base));
    memset(grid_end, 0, (size_t)(base + sizeof *s - grid_end));
}

/* resources/<name>, refusing what could leave the folder. 0 ok, else the reason. */
static int resource_file(const FwInstance *inst, const char *name, char *path, size_t size,
                         char *why, size_t n)
{
    const char *p;
    if (name[0] == '/' || name[0] == '\\' || (name[0] != '\0' && name[1] == ':')) {
        snprintf(why, n, "'%.300s' refused: a table must be a relative path inside the FMU's "
                 "resources folder", name);
        return 1;
    }
    for (p = name; *p; p++) {
        if (*p == '\\') {
            snprintf(why, n, "'%.300s' refused: use '/' as the path separator", name);
            return 1;
        }
        if (p[0] == '.' && p[1] == '.' && (p == name || p[-1] == '/')
            && (p[2] == '/' || p[2] == '\0')) {
            snprintf(why, n, "'%.300s' refused: a path may not contain '..'", name);
            return 1;
        }
    }
    if ((size_t)snprintf(path, size, "%s/%s", inst->resources, name) >= size) {
        snprintf(why, n, "'%.300s' refused: the path is too long", name);
        return 1;
    }
    switch (bp_csv_check_file(path, NULL, 0)) {
    case BP_CSV_OK:
        return 0;
    case BP_CSV_ENOTREG:
        snprintf(why, n, "'%.300s' refused: not a regular file inside the FMU's resources",
                 name);
        return 1;
    default:
        snprintf(why, n, "'%.300s' refused: no such file in the FMU's resources", name);
        return 1;
    }
}

int model_check_write(const FwInstance *inst, fmi2ValueReference vr, const void *value,
                      char *why, size_t n)
{
    if (vr == FW_VR_road_direction && *(const fmi2Integer *)value == 0) {
        snprintf(why, n, "road_direction = 0 refused: must be +1 or -1");
        return 1;
    }
    if (vr == FW_VR_road_table || vr == FW_VR_speed_table || vr == FW_VR_outage_table) {
        char path[FW_PATH_MAX + FW_STRING_MAX + 2];
        const char *name = (const char *)value;
        if (name[0] == '\0')
            return 0;
        if (resource_file(inst, name, path, sizeof path, why, n)) {
            char reason[FW_MSG_MAX];
            snprintf(reason, sizeof reason, "%s", why);
            snprintf(why, n, "%s = %s", fw_var_table()[vr].name, reason);
            return 1;
        }
    }
    return 0;
}

static int read_table(FwInstance *inst, int which, const char *name, int ncols, char *why,
                      size_t n)
{
    char path[FW_PATH_MAX + FW_STRING_MAX + 2], err[FW_MSG_MAX];
    ModelScratch *w = &inst->scratch;
    bp_csv_info info;
    int over_distance = 0, r, c;
    if (name[0] == '\0')
        return 0;
    if (resource_file(inst, name, path, sizeof path, why, n))
        return 1;
    if (bp_csv_read(path, ncols, w->rows, BP_TABLE_MAX, &info, err, sizeof err) != BP_CSV_OK) {
        snprintf(why, n, "%s", err);
        return 1;
    }
    if (which == BP_TABLE_SPEED)
        over_distance = info.has_header && strcmp(info.header[0], "s") == 0;
    for (r = 0; r < info.nrows; r++)
        for (c = 0; c < ncols; c++)
            w->cols[c][r] = w->rows[r * ncols + c];
    return bp_params_set_table(&inst->state.p, which, w->cols[0], w->cols[1],
                               ncols > 2 ? w->cols[2] : NULL, info.nrows, over_distance, why,
                               n) != 0;
}

/* The file of a table: its String parameter, or when that is empty the built-in table of
 * `scenario` (variables.SCENARIO_TABLES, SCENARIO_FILES; empty for scenario 0). */
static const char *table_name(const FwInstance *inst, int slot, const char *kind, char *buf,
                              size_t n)
{
    static const char *const names[] = {"", "open_road", "test_track"};
    const char *given = inst->v.s[slot];
    fmi2Integer k = inst->v.i[FW_I_scenario];
    if (given[0] != '\0' || k < 1 || k > 2)
        return given;
    snprintf(buf, n, "scenarios/%s_%s.csv", names[k], kind);
    return buf;
}

static void publish(FwInstance *inst, const bp_outputs *out)
{
    memcpy(&inst->v.r[FW_R_left_ey], out->v, sizeof out->v);
}

fmi2Status model_setup(FwInstance *inst, char *why, size_t n)
{
    const FwVar *t = fw_var_table();
    ModelState *s = &inst->state;
    bp_outputs out;
    char file[64];
    unsigned vr;
    int i;
    for (i = 0; i < BP_NOUT; i++) {             /* the core's output order is the table's */
        if (strcmp(bp_output_name(i), t[FW_VR_left_ey + i].name) != 0) {
            snprintf(why, n, "build error: core output %d is %s, the variable table has %s", i,
                     bp_output_name(i), t[FW_VR_left_ey + i].name);
            return fmi2Error;
        }
    }
    bp_params_default(&s->p);
    for (vr = 0; vr < FW_NVARS; vr++) {
        double x;
        if (t[vr].kind != FW_PARAMETER || t[vr].type == FW_STRING || t[vr].type == FW_BOOLEAN
            || vr == FW_VR_scenario)          /* the glue's: it names the tables below */
            continue;
        x = t[vr].type == FW_REAL ? inst->v.r[t[vr].slot] : (double)inst->v.i[t[vr].slot];
        if (bp_params_set(&s->p, t[vr].name, x, why, n) != 0)
            return fmi2Error;
    }
    if (read_table(inst, BP_TABLE_ROAD,
                   table_name(inst, FW_S_road_table, "road", file, sizeof file), 2, why, n)
        || read_table(inst, BP_TABLE_SPEED,
                      table_name(inst, FW_S_speed_table, "speed", file, sizeof file), 2, why, n)
        || read_table(inst, BP_TABLE_OUTAGES,
                      table_name(inst, FW_S_outage_table, "outages", file, sizeof file), 3,
                      why, n))
        return fmi2Error;
    if (bp_setup(&s->m, &s->st, &out, &s->p, why, n) != 0)
        return fmi2Error;
    publish(inst, &out);
    return fmi2OK;
}

fmi2Status model_tunables_changed(FwInstance *inst, char *why, size_t n)
{
    (void)inst;
    (void)why;
    (void)n;
    return fmi2OK;                              /* the plant has no tunables */
}

fmi2Status model_step(FwInstance *inst, char *why, size_t n)
{
    bp_outputs out;
    ModelState *s = &inst->state;
    int rc = bp_do_step(&s->m, &s->st, inst->v.r[FW_R_delta], 1, &out, fw_log, inst);
    if (rc != 0) {
        snprintf(why, n, "plant step failed (code %d)", rc);
        return fmi2Error;
    }
    publish(inst, &out);
    return fmi2OK;
}

/* A part of a sample interval (model.h): bp_advance, the camera only at the sample instant. */
fmi2Status model_advance(FwInstance *inst, double to, double len, char *why, size_t n)
{
    bp_outputs out;
    ModelState *s = &inst->state;
    int rc = bp_advance(&s->m, &s->st, inst->v.r[FW_R_delta], to, len, to == inst->clock.dt,
                        &out, fw_log, inst);
    if (rc != 0) {
        snprintf(why, n, "plant step failed (code %d)", rc);
        return fmi2Error;
    }
    publish(inst, &out);
    return fmi2OK;
}

int model_check_state(FwInstance *inst, const FwClock *clock, const FwValues *values,
                      const ModelState *state, char *why, size_t n)
{
    (void)inst;
    (void)values;
    if (!(clock->mode & (FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED | FW_MODE_TERMINATED)))
        return 0;                               /* no plant yet (or its setup failed) */
    if (bp_check_params(&state->p, why, n) != 0)
        return 1;
    if (bp_check_state(&state->m, &state->st, why, n) != 0)
        return 1;
    if (state->st.k != clock->k || state->st.phase != clock->phase) {
        snprintf(why, n, "the plant counts %lld samples and %s s, the clock %lld and %s s",
                 (long long)state->st.k, LK_REPR(state->st.phase), clock->k,
                 LK_REPR(clock->phase));
        return 1;
    }
    return 0;
}
