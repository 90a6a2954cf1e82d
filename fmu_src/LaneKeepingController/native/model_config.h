/* The native controller FMU's state for the framework (fmu_src/framework): the whole
 * controller core instance (setup, tuning, gain table, memory) plus what the FMU binding
 * remembers between steps (lanekeep.fmi.controller_slave.ControllerSlave). POD, no pointers. */
#ifndef LK_MODEL_CONFIG_H
#define LK_MODEL_CONFIG_H

#include "lk_controller.h"

typedef struct {
    lk_controller ctrl;
    int last_status;        /* status of the last step (a change is logged) */
    int last_active;        /* barrier_active of the last step */
} ModelState;

/* Work space of a redesign (lk_controller_retune), the robust safeguard's rows (derived
 * from fixed parameters) and the gain table of the last initialisation with the setup and
 * tuning it was designed for (reused by the next initialisation of the same design, after
 * fmi2Reset), not part of an FMU state. */
#define MODEL_HAS_SCRATCH 1
typedef struct {
    lk_gain_table work;
    lk_robust_rows robust;  /* the robust safeguard's prediction rows (safeguard_mode 1) */
    lk_gain_table designed; /* valid when designed_for_valid */
    lk_setup designed_setup;
    lk_tuning designed_tuning;
    int designed_valid;
} ModelScratch;

#endif
