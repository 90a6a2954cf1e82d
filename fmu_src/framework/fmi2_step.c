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
    FwInstance *inst = fw_enter(c, "fmi2SetRealInputDerivatives", SET_MODES);
    (void)vr; (void)nvr; (void)order; (void)value;
    if (inst != NULL)
        fw_logmsg(inst, FW_ERROR, "fmi2SetRealInputDerivatives refused: this FMU does not "
                  "interpolate inputs (canInterpolateInputs=false)");
    return fmi2Error;
}

FMI2_Export
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    FwInstance *inst = fw_enter(c, "fmi2GetRealOutputDerivatives", GET_MODES);
    (void)vr; (void)nvr; (void)order; (void)value;
    if (inst != NULL)
        fw_logmsg(inst, FW_ERROR, "fmi2GetRealOutputDerivatives refused: this FMU provides no "
                  "output derivatives (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

FMI2_Export
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    FwInstance *inst = fw_enter(c, "fmi2DoStep", FW_MODE_STEP_COMPLETE);
    int model_failed;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL)
        return fmi2Error;
    return (fmi2Status)fw_do_step(inst, "fmi2DoStep", currentCommunicationPoint,
                                  communicationStepSize, &model_failed);
}

FMI2_Export
fmi2Status fmi2CancelStep(fmi2Component c)
{
    FwInstance *inst = fw_enter(c, "fmi2CancelStep", ALL_MODES);
    if (inst != NULL)
        fw_logmsg(inst, FW_ERROR, "fmi2CancelStep refused: no step is in progress (fmi2DoStep "
                  "is synchronous)");
    return fmi2Error;
}

FMI2_Export
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    FwInstance *inst = fw_enter(c, "fmi2GetDirectionalDerivative", GET_MODES);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    if (inst != NULL)
        fw_logmsg(inst, FW_ERROR, "fmi2GetDirectionalDerivative refused: this FMU does not "
                  "provide directional derivatives (providesDirectionalDerivative=false)");
    return fmi2Error;
}
