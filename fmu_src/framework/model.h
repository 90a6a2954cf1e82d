/*
 * The interface a model implements for the lanekeep FMI 2.0 framework (fmi2_*.c).
 *
 * The model lives in one or more C files compiled together with the framework and the
 * generated variable table (fw_vars.h, fw_vars.c), plus a model_config.h that defines
 *
 *     typedef struct { ... } ModelState;   POD, fixed size, no pointers
 *
 * The framework saves, restores and serialises ModelState with memcpy, so everything the model
 * keeps between calls must be inside it. Values (parameters, inputs, outputs) live in
 * inst->v, addressed by the generated slot macros (FW_R_<name>, FW_I_<name>, FW_B_<name>,
 * FW_S_<name>). A hook that refuses writes the reason (naming the parameter, its range and
 * value, values printed as Python prints them: LK_REPR of lk_repr.h) into why[0..n-1]; the
 * framework logs it.
 *
 * Status convention of the hooks returning fmi2Status: fmi2OK / fmi2Warning go on;
 * fmi2Discard refuses (doStep: the step failed, stepFailed state); fmi2Error puts the
 * instance in the error state (only get, state restore, reset and free are then possible).
 */
#ifndef LK_MODEL_H
#define LK_MODEL_H

#include "fmi2_framework.h"

/* The hooks' external names carry the model identifier (fmi2_framework.h, FW_NAME): two
 * models' sources link into one binary. */
#define model_dt FW_NAME(model_dt)
#define model_reset FW_NAME(model_reset)
#define model_setup FW_NAME(model_setup)
#define model_tunables_changed FW_NAME(model_tunables_changed)
#define model_step FW_NAME(model_step)
#define model_check_write FW_NAME(model_check_write)
#define model_check_state FW_NAME(model_check_state)
#define model_advance FW_NAME(model_advance)

/* The model's sample time in seconds (from its fixed parameters; finite and > 0). */
double model_dt(const FwInstance *inst);

/* Put inst->state at rest, every byte of it as a zeroed state would have it (the framework
 * does not clear it: a model with a large state may know which parts a run wrote); called at
 * fmi2Instantiate (on a zeroed instance) and fmi2Reset after every value is set to its
 * start. Must not fail. */
void model_reset(FwInstance *inst);

/* fmi2ExitInitializationMode: check the parameter combination, design, compute the initial
 * outputs. fmi2OK/fmi2Warning to go on, fmi2Error with the reason otherwise. */
fmi2Status model_setup(FwInstance *inst, char *why, size_t n);

/* Called before the next model step when tunable parameters were written (in step mode). */
fmi2Status model_tunables_changed(FwInstance *inst, char *why, size_t n);

/* One whole sample interval from the sample instant fw_time(inst) = t0 + k dt (phase 0) to
 * the next. No allocation. A sampled model (one without MODEL_HAS_ADVANCE) takes its sample
 * at t0 + k dt here, from the inputs as they are, and its outputs hold until the next one.
 *
 * Timing (issue 20): fmi2DoStep(t, h) cuts [t, t + h] at the sample instants t0 + j dt inside
 * it. A piece that is a whole interval is model_step. Any other piece lies inside interval k:
 * a sampled model takes its sample k (model_step) when the piece starts at t0 + k dt and does
 * nothing otherwise (the outputs hold); a model that defines MODEL_HAS_ADVANCE in its
 * model_config.h (a continuous one, the plant) gets model_advance for it. */
fmi2Status model_step(FwInstance *inst, char *why, size_t n);

#ifdef MODEL_HAS_ADVANCE
/* A piece of sample interval k (started at t0 + k dt): from the offset inst->clock.phase to
 * the offset `to` (0 <= phase < to <= dt; to == dt exactly when the piece ends at the next
 * sample instant t0 + (k+1) dt), `len` long (to - phase, or the host's step h itself when
 * the piece is the whole communication step: the same h gives the same len). The framework
 * sets k and phase after the call. Never a whole interval (that is model_step). No
 * allocation. */
fmi2Status model_advance(FwInstance *inst, double to, double len, char *why, size_t n);
#endif

/* A model's own check of one write that passed the table's checks (type, causality,
 * range, finiteness): return 0 to accept, nonzero to refuse with fmi2Discard and the reason.
 * `value` points to a fmi2Real, fmi2Integer, fmi2Boolean or a NUL-terminated string
 * (the type of the variable of vr). Not asked about a write of Real inputs only: those are
 * never refused at set time (their range and finiteness are the model's, at the step). */
int model_check_write(const FwInstance *inst, fmi2ValueReference vr, const void *value,
                      char *why, size_t n);

/* Is `state` (from a saved or deserialised FMU state, restored with `clock` and `values`) a
 * state this model can continue from? 0 yes, nonzero no with the reason. Nothing has been
 * changed yet; the framework has checked the clock and every value against the table. The
 * check may use the instance's scratch (MODEL_HAS_SCRATCH) as work space, never its state or
 * values. */
int model_check_state(FwInstance *inst, const FwClock *clock, const FwValues *values,
                      const ModelState *state, char *why, size_t n);

#endif
