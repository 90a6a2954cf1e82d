/*
 * fmi2_state.c - the FMU-state functions of FMI 2.0 (fmi2_internal.h): the instance's state
 * checked here, the snapshot, its checks and its bytes in the core (fw_state.c).
 */
#include "fmi2_internal.h"

FMI2_Export
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    FW_OPEN_AND(c, "fmi2GetFMUstate", ALL_MODES,
                fw_state_get(inst, "fmi2GetFMUstate", FMUstate));
}

FMI2_Export
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    FW_OPEN_AND(c, "fmi2SetFMUstate", ALL_MODES,
                fw_state_set(inst, "fmi2SetFMUstate", FMUstate));
}

FMI2_Export
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    FW_OPEN_AND(c, "fmi2FreeFMUstate", ALL_MODES,
                fw_state_free(inst, "fmi2FreeFMUstate", FMUstate));
}

FMI2_Export
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    FW_OPEN_AND(c, "fmi2SerializedFMUstateSize", ALL_MODES,
                fw_state_size(inst, "fmi2SerializedFMUstateSize", FMUstate, size));
}

FMI2_Export
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    FW_OPEN_AND(c, "fmi2SerializeFMUstate", ALL_MODES,
                fw_state_serialize(inst, "fmi2SerializeFMUstate", FMUstate,
                                   (unsigned char *)serializedState, size));
}

FMI2_Export
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    FW_OPEN_AND(c, "fmi2DeSerializeFMUstate", ALL_MODES,
                fw_state_deserialize(inst, "fmi2DeSerializeFMUstate",
                                     (const unsigned char *)serializedState, size,
                                     FMUstate));
}
