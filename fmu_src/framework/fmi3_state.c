/*
 * fmi3_state.c - the FMU-state functions of FMI 3.0 (fmi3_internal.h): the instance's state
 * checked here, the snapshot, its checks and its bytes in the core (fw_state.c).
 */
#include "fmi3_internal.h"

FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    FW_OPEN_AND(instance, "fmi3GetFMUState", ALL_MODES,
                fw_state_get(inst, "fmi3GetFMUState", FMUState));
}

FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    FW_OPEN_AND(instance, "fmi3SetFMUState", ALL_MODES,
                fw_state_set(inst, "fmi3SetFMUState", FMUState));
}

FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    FW_OPEN_AND(instance, "fmi3FreeFMUState", ALL_MODES,
                fw_state_free(inst, "fmi3FreeFMUState", FMUState));
}

FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                                  size_t *size)
{
    FW_OPEN_AND(instance, "fmi3SerializedFMUStateSize", ALL_MODES,
                fw_state_size(inst, "fmi3SerializedFMUStateSize", FMUState, size));
}

FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                             fmi3Byte serializedState[], size_t size)
{
    FW_OPEN_AND(instance, "fmi3SerializeFMUState", ALL_MODES,
                fw_state_serialize(inst, "fmi3SerializeFMUState", FMUState,
                                   (unsigned char *)serializedState, size));
}

FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance instance,
                                               const fmi3Byte serializedState[], size_t size,
                                               fmi3FMUState *FMUState)
{
    FW_OPEN_AND(instance, "fmi3DeserializeFMUState", ALL_MODES,
                fw_state_deserialize(inst, "fmi3DeserializeFMUState",
                                     (const unsigned char *)serializedState, size,
                                     FMUState));
}
