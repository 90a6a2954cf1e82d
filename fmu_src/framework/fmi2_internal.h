/*
 * fmi2_internal.h - what the framework's files share (not for models: a model sees
 * fmi2_framework.h and model.h). The framework is one concern a file:
 *
 *   fmi2_framework.c  logging, the instance and its FMI state machine (instantiate, setup,
 *                     initialisation, terminate, reset, free), the resource folder, statuses;
 *   fmi2_values.c     the value arrays: start values, range checks, fmi2Get* / fmi2Set*;
 *   fmi2_state.c      FMU states: snapshot, checks, get/set/free, serialisation;
 *   fmi2_step.c       fmi2DoStep's timing (the pieces at the sample instants), the inputs'
 *                     declared ranges, the refused derivative and cancel functions.
 *
 * Every external name here carries the model identifier (FW_NAME, fmi2_framework.h), as
 * every other external name of the framework does: two models' sources link into one binary.
 */
#ifndef FMI2_INTERNAL_H
#define FMI2_INTERNAL_H

#include "model.h"
#include "lk_repr.h"

#define FW_INSTANCE_MAGIC 0x4C4B4657u   /* "LKFW" */

#define ALL_MODES (FW_MODE_INSTANTIATED | FW_MODE_INIT | FW_MODE_STEP_COMPLETE | \
                   FW_MODE_STEP_FAILED | FW_MODE_TERMINATED | FW_MODE_ERROR)
#define GET_MODES (FW_MODE_INIT | FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED | \
                   FW_MODE_TERMINATED | FW_MODE_ERROR)
#define SET_MODES (FW_MODE_INSTANTIATED | FW_MODE_INIT | FW_MODE_STEP_COMPLETE)

#define fw_enter FW_NAME(fw_enter)
#define fw_logmsg FW_NAME(fw_logmsg)
#define fw_bounded_len FW_NAME(fw_bounded_len)
#define fw_values_to_start FW_NAME(fw_values_to_start)
#define fw_check_range FW_NAME(fw_check_range)

/* The instance behind c if it is alive and in one of the allowed modes, else NULL (the
 * refusal is logged when the instance is alive). fmi2_framework.c */
FwInstance *fw_enter(fmi2Component c, const char *fname, int allowed);

/* Log through the host's logger: warnings, discards and errors always, the rest only with
 * loggingOn and the logAll category enabled. fmi2_framework.c */
void fw_logmsg(FwInstance *inst, fmi2Status st, const char *fmt, ...);

/* strlen of s, or max + 1 when s is longer than max. fmi2_values.c */
size_t fw_bounded_len(const char *s, size_t max);

/* Every value at its start (the table's). fmi2_values.c */
void fw_values_to_start(FwValues *v);

/* Is the value acceptable for the variable by the table (range, finiteness)? 0 yes, else the
 * reason is written to why. Used for writes and for restored states. fmi2_values.c */
int fw_check_range(const FwVar *var, const void *value, char *why, size_t n);

/* The last_set_refused flag of a model that has one (fmi2Set*, fmi2DoStep). */
static inline void fw_set_refused(FwInstance *inst, int flag)
{
#ifdef FW_I_last_set_refused
    inst->v.i[FW_I_last_set_refused] = flag;
#else
    (void)inst;
    (void)flag;
#endif
}

#endif
