/*
 * The bicycle plant FMU's maths in C99, equal to the lanekeep library (issue 11):
 * model 0 (error dynamics of Eq. 6 by the exact ZOH of Eq. 8, lanekeep.world.plant.LinearErrorPlant),
 * model 1 (dynamic single-track vehicle in the global frame by fixed-step RK4,
 * lanekeep.world.plant.BicyclePlant), the camera with noise, latency, dropout and outages
 * (lanekeep.world.camera.Camera), the curvature preview and every output of the plant FMU
 * (lanekeep.fmi.plant_slave.PlantSlave.publish / model_step).
 *
 * Memory: the caller owns three POD structs without pointers, all fixed size:
 *   bp_params  the FMU's parameters with their tables (bp_params_default, bp_params_set,
 *              bp_params_set_table), checked by bp_check_params;
 *   bp_model   what bp_setup derives from them (road grid, speed table, keys); constant
 *              afterwards except a cache of the ZOH matrices (a pure function of vx);
 *   bp_state   everything that changes in a step (save/restore it with memcpy; bp_check_state
 *              tells whether a restored one is usable).
 * Nothing allocates, no globals, no I/O (tables come parsed, see bp_csv.h).
 */
#ifndef BP_PLANT_H
#define BP_PLANT_H

#include <stddef.h>
#include <stdint.h>

#include "bp_road.h"

#define BP_N_MAX 100
#define BP_PREVIEW (BP_N_MAX + 1)
#define BP_LATENCY_MAX 256          /* camera latency, whole samples */
#define BP_CAM_MAX 420              /* camera sample points per side (camera_range <= 200 m) */
/* below this speed (m/s) model 0's state does not move (lanekeep.world.plant.V_MOVING) */
#define BP_V_MOVING 1e-3
#define BP_RK4_MAX_SUBSTEPS 100000  /* model 1 sub-steps per dt, at the slowest vx > 0.5 m/s */
#define BP_ZOH_CACHE 8              /* model 0's ZOH maps kept (speed and span) */

/* Message sink, the same signature as the controller core's lk_log_fn:
 * level 0 info, 1 warning, 2 error. */
typedef void (*bp_log_fn)(void *env, int level, const char *msg);

/* Tables of bp_params_set_table. */
#define BP_TABLE_ROAD 0       /* s [m], curvature [1/m] (road_type 2, before curvature_scale) */
#define BP_TABLE_SPEED 1      /* t [s] or s [m], vx [m/s] */
#define BP_TABLE_OUTAGES 2    /* s_start, s_end, quality */

typedef struct {
    double m, Iz, lf, lr, Caf, Car, steering_ratio;     /* VehicleParams, Table 2 */
    int model;                                          /* 0 or 1 */
    double dt;
    double vx0, speed_scale;
    int speed_n, speed_over_distance;                   /* speed_n 0: constant vx0 */
    double speed_x[BP_TABLE_MAX], speed_v[BP_TABLE_MAX];
    int road_type;                                      /* 0, 1, 2 */
    double road_s0, road_radius;
    int road_direction;
    double clothoid_length;
    int road_n;
    double road_s[BP_TABLE_MAX], road_kappa[BP_TABLE_MAX];
    double curvature_scale, road_length;
    double lane_width, ey0, ephi0, lateral_force, d_s, camera_range;
    double noise_ey, noise_ephi, noise_c, latency, dropout;
    int outage_n;
    double outage_start[BP_TABLE_MAX], outage_end[BP_TABLE_MAX], outage_quality[BP_TABLE_MAX];
    int64_t seed;
} bp_params;

/* One marker as the camera reports it (lanekeep.control.lane.MarkerObservation); valid 0 = None. */
typedef struct {
    int valid;
    double ey, ephi, c, dc, quality, range;
} bp_marker;

/* lanekeep.world.plant.PlantOutputs (the ground truth). */
typedef struct {
    double t, s, e_y, e_phi, vx, vy, yaw_rate, X, Y, psi, curvature, a_y;
} bp_truth;

/* model 0's ZOH maps over a span h at a speed vx (Eq. 8; vx NaN: an empty entry) */
typedef struct {
    double vx, h;
    double A[4][4], B[4], D[4], E[4];
} bp_zoh;

typedef struct {
    bp_params p;
    bp_road road;
    bp_speed speed;
    uint64_t noise_key, drop_key;
    int latency_n;                      /* round(latency / dt), half to even */
    double fov_tan;                     /* tan(25 deg) */
    /* cache of model 0's ZOH maps, filled in turn: dt itself and the few spans of a host
     * step that is not a multiple of it */
    bp_zoh zoh[BP_ZOH_CACHE];
    int zoh_next;
} bp_model;

typedef struct {
    int64_t k;                          /* plant samples since the start */
    double phase;                       /* time since the sample instant k dt, in [0, dt) */
    double s0;                          /* s at the sample instant k dt (vx, model 0's c) */
    double x[4];                        /* model 0: e_y, de_y, e_phi, de_phi */
    double z[5];                        /* model 1: X, Y, psi, vy, r */
    double s;                           /* distance along the road */
    double delta;                       /* the plant's last input (for a_y) */
    double e_y, e_phi;                  /* model 1: the projection of z */
    int64_t cam_count;                  /* measurements made (the generator's position) */
    int buf_len, buf_head;              /* latency ring: entries, index of the oldest */
    bp_marker buf[BP_LATENCY_MAX + 1][2];
    double delta_hold;                  /* the FMU's last finite delta input */
} bp_state;

/* Every output of the plant FMU, in this order (bp_output_name gives the FMU names):
 * left_{ey,ephi,c,dc,quality,range}, right_{...}, c_preview[0..100], vx, yaw_rate, vy,
 * true_e_y, true_e_phi, X, Y, psi, s, curvature, a_y. */
#define BP_OUT_LEFT 0
#define BP_OUT_RIGHT 6
#define BP_OUT_PREVIEW 12
#define BP_OUT_VX (BP_OUT_PREVIEW + BP_PREVIEW)
#define BP_NOUT (BP_OUT_VX + 11)
typedef struct {
    double v[BP_NOUT];
} bp_outputs;

const char *bp_output_name(int i);

/* Defaults of every parameter (the FMU's start values); no tables. */
void bp_params_default(bp_params *p);
/* Set a scalar parameter by its FMU name (integers as whole doubles). 0, or BP_EARG with
 * the reason for an unknown name or a non-integer value of an Integer. */
int bp_params_set(bp_params *p, const char *name, double value, char *why, size_t nwhy);
/* Copy a parsed table (columns c0, c1 and, for outages, c2; n rows <= BP_TABLE_MAX). For the
 * speed table over_distance says whether the abscissae are distance (header s) or time.
 * n = 0 removes the table. */
int bp_params_set_table(bp_params *p, int which, const double *c0, const double *c1,
                        const double *c2, int n, int over_distance, char *why, size_t nwhy);
/* The declared ranges of the FMU's variable table (bp_param_table.c, generated from
 * lanekeep.fmi.variables.PLANT_VARIABLES), then the tables and this build's sizes; 0 or an
 * error code with the reason (parameter, range, value) in why. */
int bp_check_params(const bp_params *p, char *why, size_t nwhy);

/* PlantSlave.build_model: check, derive the model, reset the state and compute the
 * initial outputs (the camera's first measurement). */
int bp_setup(bp_model *m, bp_state *st, bp_outputs *out, const bp_params *p, char *why,
             size_t nwhy);
/* The state at t = 0 (plant and camera reset). */
int bp_reset(const bp_model *m, bp_state *st);
/* PlantSlave.model_step(n) + publish: n plant samples with delta held (a non-finite delta
 * keeps the last finite one, with the library's warning through log), the camera ticking
 * every sample; the outputs at the end. */
int bp_do_step(bp_model *m, bp_state *st, double delta, int n, bp_outputs *out, bp_log_fn log,
               void *env);
/* A part of the current sample interval (issue 20): from st->phase to the offset `to`
 * (phase < to <= dt; to == dt exactly: the interval ends at the next sample instant), over a
 * span len (to - phase as the caller measures it), delta held (as bp_do_step), vx and model
 * 0's curvature held at their values of the sample instant k dt (the ZOH of Eq. 8). The
 * camera measures only at a sample instant (ends != 0: to == dt); in between its outputs are
 * the last measurement's. Then the outputs at the end. */
int bp_advance(bp_model *m, bp_state *st, double delta, double to, double len, int ends,
               bp_outputs *out, bp_log_fn log, void *env);
/* Is a restored state usable with this model? 0 or BP_ETABLE with the reason. */
int bp_check_state(const bp_model *m, const bp_state *st, char *why, size_t nwhy);

/* The library's pieces one by one. */
int bp_plant_step(bp_model *m, bp_state *st, double delta);
/* bp_advance without the camera and the outputs */
int bp_plant_advance(bp_model *m, bp_state *st, double delta, double to, double len, int ends);
int bp_plant_outputs(const bp_model *m, const bp_state *st, bp_truth *po);
int bp_camera_measure(const bp_model *m, bp_state *st, const bp_truth *po,
                      bp_marker *left, bp_marker *right);
int bp_curvature_preview(const bp_model *m, const bp_truth *po, int n, double *c);
/* BicyclePlant.substeps: RK4 sub-steps per dt at vx. */
int bp_rk4_substeps(const bp_params *p, double vx);
/* the sub-steps per dt the step-size rule asks for at vx, before the build's caps */
double bp_rk4_substeps_needed(const bp_params *p, double vx);
/* the message msg into why (n bytes; nothing when why is NULL) */
void bp_say(char *why, size_t n, const char *msg);

/* Sizes for bindings that allocate the structs themselves. */
size_t bp_sizeof_params(void);
size_t bp_sizeof_model(void);
size_t bp_sizeof_state(void);
size_t bp_sizeof_outputs(void);

#endif
