/*
 * fw_internal.h - the model-free core the FMI 2.0 and FMI 3.0 layers share (not for models:
 * a model sees its version's header and model.h). One concern a file:
 *
 *   fw_core.c    logging (categories, the gate, fw_log), the instance's life (start values,
 *                initialisation, debug logging), fw_time;
 *   fw_values.c  the value arrays: start values, the table's range checks, a write's checks
 *                and its store;
 *   fw_state.c   FMU states: snapshot, checks, restore, get/set/free, serialisation;
 *   fw_step.c    doStep: inputs outside their declared range, the tunables, the cut into
 *                pieces at the sample instants.
 *
 * A layer (fmi2_*.c, fmi3_*.c) checks each FMI function's instance and state, converts its
 * version's types and calls in here with the function's name: the core's messages name it
 * (and FW_API_* of the version's header), so each version says what it always said. Every
 * external name here carries the model identifier (FW_NAME, fw_core.h).
 */
#ifndef FW_INTERNAL_H
#define FW_INTERNAL_H

#include "model.h"
#include "lk_repr.h"

#define ALL_MODES (FW_MODE_INSTANTIATED | FW_MODE_INIT | FW_MODE_STEP_COMPLETE | \
                   FW_MODE_STEP_FAILED | FW_MODE_TERMINATED | FW_MODE_ERROR)
#define GET_MODES (FW_MODE_INIT | FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED | \
                   FW_MODE_TERMINATED | FW_MODE_ERROR)
#define SET_MODES (FW_MODE_INSTANTIATED | FW_MODE_INIT | FW_MODE_STEP_COMPLETE)

/* The log categories of both versions (bit per category in FwInstance.log_mask). */
enum { FW_CAT_WARNING = 0, FW_CAT_DISCARD, FW_CAT_ERROR, FW_CAT_FATAL, FW_CAT_ALL,
       FW_N_CATEGORIES };

#define fw_emit FW_NAME(fw_emit)
#define fw_category_name FW_NAME(fw_category_name)
#define fw_logmsg FW_NAME(fw_logmsg)
#define fw_alive FW_NAME(fw_alive)
#define fw_open FW_NAME(fw_open)
#define fw_refuse FW_NAME(fw_refuse)
#define fw_open_values FW_NAME(fw_open_values)
#define fw_refused_whole FW_NAME(fw_refused_whole)
#define fw_set_debug_logging FW_NAME(fw_set_debug_logging)
#define fw_init_instance FW_NAME(fw_init_instance)
#define fw_to_start FW_NAME(fw_to_start)
#define fw_set_mode FW_NAME(fw_set_mode)
#define fw_free_instance FW_NAME(fw_free_instance)
#define fw_check_experiment FW_NAME(fw_check_experiment)
#define fw_exit_init FW_NAME(fw_exit_init)
#define fw_bounded_len FW_NAME(fw_bounded_len)
#define fw_values_to_start FW_NAME(fw_values_to_start)
#define fw_check_range FW_NAME(fw_check_range)
#define fw_check_write FW_NAME(fw_check_write)
#define fw_store FW_NAME(fw_store)
#define fw_input_path_init FW_NAME(fw_input_path_init)
#define fw_set_real_inputs FW_NAME(fw_set_real_inputs)
#define fw_state_get FW_NAME(fw_state_get)
#define fw_state_set FW_NAME(fw_state_set)
#define fw_state_free FW_NAME(fw_state_free)
#define fw_state_size FW_NAME(fw_state_size)
#define fw_state_serialize FW_NAME(fw_state_serialize)
#define fw_state_deserialize FW_NAME(fw_state_deserialize)
#define fw_do_step FW_NAME(fw_do_step)

/* ------------------------------------------------------------------ the layer's */

/* Hand the formatted `text` to the host's logger (nothing when there is none). The
 * version's layer. */
void fw_emit(const FwInstance *inst, FwStatus st, const char *category, const char *text);

/* ------------------------------------------------------------------ fw_core.c */

/* logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal, logAll. */
const char *fw_category_name(int cat);

/* Log through the host's logger: warnings, discards and errors always, the rest only with
 * loggingOn and the logAll category enabled. */
void fw_logmsg(FwInstance *inst, FwStatus st, const char *fmt, ...);

/* The instance behind c if it is alive, else NULL. */
FwInstance *fw_alive(void *c);

/* The instance behind c if it is alive and in one of the allowed modes, else NULL (the
 * refusal is logged, naming the modes that would do in the version's words: FW_API_MODE_NAMES,
 * FW_API_NOT_ALLOWED of its header). Every FMI function of both layers starts with it. */
FwInstance *fw_open(void *c, const char *fname, int allowed);

/* A function this FMU does not provide, called on c: refused ("fname refused: why", logged
 * when c is alive and in one of the allowed modes, as fw_open). Always FW_ERROR. */
FwStatus fw_refuse(void *c, const char *fname, int allowed, const char *why);

/* The instance of a get (set 0: GET_MODES) or set call (set 1: SET_MODES, its
 * last_set_refused flag cleared) of nvr values, or NULL (refused and logged: fw_open, a NULL
 * value reference or value array; a set call's flag then set). */
FwInstance *fw_open_values(void *c, const char *fname, int set, size_t nvr, const void *vr,
                           const void *values);

/* A set call of n values some of which were refused (the worst status `worst`, each value's
 * reason logged): nothing written, "refused as a whole" logged when n > 1, the
 * last_set_refused flag set; returns worst. */
FwStatus fw_refused_whole(FwInstance *inst, const char *fname, FwStatus worst, size_t n);

/* The whole body of a layer's function that opens the instance (fw_open) and returns what
 * `expr`, a core call on it (`inst`), returns, as the version's status (FW_LAYER_STATUS of
 * the layer's internal header); a refused open is FW_ERROR. */
#define FW_OPEN_AND(c, fname, allowed, expr)                                             \
    FwInstance *inst = fw_open(c, fname, allowed);                                       \
    if (inst == NULL)                                                                     \
        return (FW_LAYER_STATUS)FW_ERROR;                                                 \
    return (FW_LAYER_STATUS)(expr)

/* The debug logging setting of fname (SetDebugLogging): FW_OK, or FW_ERROR (logged). */
FwStatus fw_set_debug_logging(FwInstance *inst, const char *fname, int on, size_t ncat,
                              const char *const categories[]);

/* A new instance's name, resources folder and logging (its host fields are set), at its
 * start; logs that it is instantiated. */
void fw_init_instance(FwInstance *inst, const char *name, const char *resources, int on);

/* Every value at its start, the clock at zero in the instantiated state, the model at rest;
 * FW_OK. */
FwStatus fw_to_start(FwInstance *inst);

/* The instance in the FwMode `mode` (a transition the layer has checked); FW_OK. */
FwStatus fw_set_mode(FwInstance *inst, int mode);

/* The instance's end (a dead or NULL one is left alone). */
void fw_free_instance(void *c);

/* The experiment's tolerance, start and stop time: t0 set and FW_OK, or FW_ERROR (logged,
 * nothing changed). */
FwStatus fw_check_experiment(FwInstance *inst, const char *fname, int tolerance_defined,
                             double tolerance, double start, int stop_defined, double stop);

/* The end of initialisation: the model's dt and its setup, then step mode; FW_OK or
 * FW_WARNING, else FW_ERROR in the error state (logged). */
FwStatus fw_exit_init(FwInstance *inst, const char *fname);

/* ------------------------------------------------------------------ fw_values.c */

/* strlen of s, or max + 1 when s is longer than max. */
size_t fw_bounded_len(const char *s, size_t max);

/* Every value at its start (the table's). */
void fw_values_to_start(FwValues *v);

/* Is the value acceptable for the variable by the table (range, finiteness)? 0 yes, else the
 * reason is written to why. Used for writes and for restored states. */
int fw_check_range(const FwVar *var, const void *value, char *why, size_t n);

/* A write of the value p (as the store holds it: FwReal, FwInteger, FwBoolean 0/1 or a
 * string, NULL for a NULL string) to the row: FW_OK, FW_ERROR (not settable, NULL string) or
 * FW_DISCARD (a fixed parameter in step mode, the range, the model's check), the reason in
 * why. */
FwStatus fw_check_write(const FwInstance *inst, unsigned row, const void *p, char *why,
                        size_t n);

/* Store the checked value p into the row (a tunable in step mode marks the tuning dirty; a
 * Real input outside its range, that the step checks the inputs). */
void fw_store(FwInstance *inst, unsigned row, const void *p);

/* The set path's view of the Real inputs (FwInputPath), from the table; in_range 0. */
void fw_input_path_init(FwInputPath *p);

/* A set call of Real values: if every value reference names a Real input, the values are
 * stored as they come and 1 is returned (such a write cannot be refused: an input's range is
 * the model's to apply at the step, fw_do_step, and model_check_write is not asked about
 * inputs); a value outside its input's range leaves the inputs for the step to check.
 * Otherwise 0, nothing stored (the call goes through fw_check_write and fw_store). */
int fw_set_real_inputs(FwInstance *inst, const unsigned vr[], size_t nvr, const FwReal x[]);

/* The last_set_refused flag of a model that has one (set calls, doStep). */
static inline void fw_set_refused(FwInstance *inst, int flag)
{
#ifdef FW_I_last_set_refused
    inst->v.i[FW_I_last_set_refused] = flag;
#else
    (void)inst;
    (void)flag;
#endif
}

/* ------------------------------------------------------------------ fw_state.c */

/* The FMU-state functions after the layer's state check, named fname in their messages:
 * FW_OK, else FW_ERROR (logged, nothing changed). */
FwStatus fw_state_get(FwInstance *inst, const char *fname, void **state);
FwStatus fw_state_set(FwInstance *inst, const char *fname, const void *state);
FwStatus fw_state_free(FwInstance *inst, const char *fname, void **state);
FwStatus fw_state_size(FwInstance *inst, const char *fname, const void *state, size_t *size);
FwStatus fw_state_serialize(FwInstance *inst, const char *fname, const void *state,
                            unsigned char *buf, size_t size);
FwStatus fw_state_deserialize(FwInstance *inst, const char *fname, const unsigned char *buf,
                              size_t size, void **state);

/* ------------------------------------------------------------------ fw_step.c */

/* doStep(t, h) in step mode: the step cut at the sample instants (model.h). *model_failed is
 * 1 when the model refused (the instance is then in stepFailed or the error state), 0
 * otherwise (an FW_ERROR with 0: the arguments were refused, nothing changed). */
FwStatus fw_do_step(FwInstance *inst, const char *fname, double t, double h,
                    int *model_failed);

#endif
