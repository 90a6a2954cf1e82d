/*
 * fmi2_internal.h - what the FMI 2.0 layer's files share (not for models: a model sees
 * fmi2_framework.h and model.h). The layer is thin: each fmi2 function checks its instance,
 * state and arguments in the FMI 2.0 terms and calls the model-free core (fw_internal.h):
 *
 *   fmi2_framework.c  the host's logger (fw_emit), the instance and its FMI state machine
 *                     (instantiate, setup, initialisation, terminate, reset, free), the
 *                     resource URI, the status functions;
 *   fmi2_values.c     fmi2Get* / fmi2Set*: value references and types;
 *   fmi2_state.c      the FMU-state functions;
 *   fmi2_step.c       fmi2DoStep, the refused derivative and cancel functions.
 *
 * Together they export the 34 fmi2 functions (25 common + 9 co-simulation; no Model
 * Exchange). Every external name besides those carries the model identifier (FW_NAME).
 */
#ifndef FMI2_INTERNAL_H
#define FMI2_INTERNAL_H

#include "fw_internal.h"

/* The status of the layer's functions (FW_OPEN_AND). */
#define FW_LAYER_STATUS fmi2Status

#endif
