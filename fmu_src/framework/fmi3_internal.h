/*
 * fmi3_internal.h - what the FMI 3.0 layer's files share (not for models: a model sees
 * fmi3_framework.h and model.h). The layer is thin: each fmi3 function checks its instance,
 * state and arguments in the FMI 3.0 terms and calls the model-free core (fw_internal.h):
 *
 *   fmi3_framework.c  the host's logger (fw_emit), the instance and its states (instantiate,
 *                     initialisation, terminate, reset, free), the resources folder;
 *   fmi3_values.c     fmi3Get* / fmi3Set*: value references, arrays, the FMI 3.0 types;
 *   fmi3_state.c      the FMU-state functions;
 *   fmi3_step.c       fmi3DoStep and the co-simulation functions it does not provide;
 *   fmi3_refused.c    the functions of the interfaces this FMU does not implement (Model
 *                     Exchange, Scheduled Execution, Event Mode, clocks, Configuration
 *                     Mode, derivatives, dependencies), each refused with its reason.
 *
 * Every external name besides the fmi3 functions carries the model identifier (FW_NAME).
 */
#ifndef FMI3_INTERNAL_H
#define FMI3_INTERNAL_H

#include "fw_internal.h"

/* The status of the layer's functions (FW_OPEN_AND). */
#define FW_LAYER_STATUS fmi3Status

/* A function of an interface this FMU does not implement: refused, with the reason, in
 * every state (fw_refuse). */
#define fw3_unsupported(instance, fname, why) \
    ((fmi3Status)fw_refuse(instance, fname, ALL_MODES, why))

#endif
