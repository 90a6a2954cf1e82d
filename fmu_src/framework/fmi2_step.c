/*
 * fmi2_step.c - co-simulation (fmi2_internal.h): fmi2DoStep, its state checked here and its
 * step in the core (fw_step.c: the pieces at the sample instants, the inputs' declared
 * ranges, the tunables); the refused derivative and cancel functions.
 */
#include "fmi2_internal.h"


/* ------------------------------------------------------------------ co-simulation */

FMI2_Export
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return (fmi2Status)fw_refuse(c, "fmi2SetRealInputDerivatives", SET_MODES, "this FMU does "
                                 "not interpolate inputs (canInterpolateInputs=false)");
}

FMI2_Export
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return (fmi2Status)fw_refuse(c, "fmi2GetRealOutputDerivatives", GET_MODES, "this FMU "
                                 "provides no output derivatives (maxOutputDerivativeOrder=0)");
}

FMI2_Export
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    int model_failed;
    (void)noSetFMUStatePriorToCurrentPoint;
    FW_OPEN_AND(c, "fmi2DoStep", FW_MODE_STEP_COMPLETE,
                fw_do_step(inst, "fmi2DoStep", currentCommunicationPoint,
                           communicationStepSize, &model_failed));
}

FMI2_Export
fmi2Status fmi2CancelStep(fmi2Component c)
{
    return (fmi2Status)fw_refuse(c, "fmi2CancelStep", ALL_MODES, "no step is in progress "
                                 "(fmi2DoStep is synchronous)");
}

FMI2_Export
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    return (fmi2Status)fw_refuse(c, "fmi2GetDirectionalDerivative", GET_MODES, "this FMU does "
                                 "not provide directional derivatives "
                                 "(providesDirectionalDerivative=false)");
}
