/* The native plant FMU's state for the framework (fmu_src/framework): the plant core's
 * parameters, derived model and state (bp_plant.h). POD, no pointers. The derived model is
 * in the state (it also holds the ZOH cache a step updates), so a state restores without a
 * rebuild; that makes an FMU state about 3.7 MB. */
#ifndef BP_MODEL_CONFIG_H
#define BP_MODEL_CONFIG_H

#include "bp_plant.h"

/* delta beyond its declared +-1.5 rad: the steering saturates (as PlantSlave.OUT_OF_RANGE) */
#define FW_INPUT_POLICY FW_INPUT_CLAMP

/* continuous between the sample instants: model_advance integrates a part of an interval */
#define MODEL_HAS_ADVANCE 1

typedef struct {
    bp_params p;
    bp_model m;
    bp_state st;
} ModelState;

/* Work space for reading the CSV tables at initialisation, not part of an FMU state. */
#define MODEL_HAS_SCRATCH 1
typedef struct {
    double rows[BP_TABLE_MAX * 3];      /* as read: row-major */
    double cols[3][BP_TABLE_MAX];       /* the same by column */
} ModelScratch;

#endif
