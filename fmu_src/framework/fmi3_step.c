/*
 * fmi3_step.c - co-simulation (fmi3_internal.h): fmi3DoStep, its state and its output
 * pointers checked here and its step in the core (fw_step.c: the pieces at the sample
 * instants, the inputs' declared ranges, the tunables: the FMI 2.0 build's cut, piece for
 * piece); the co-simulation functions this FMU does not provide.
 */
#include "fmi3_internal.h"

FMI3_Export fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    return fw3_unsupported(instance, "fmi3EnterStepMode", "without Event Mode the FMU is in "
                           "Step Mode after fmi3ExitInitializationMode (hasEventMode=false)");
}

FMI3_Export fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                                const fmi3ValueReference valueReferences[],
                                                size_t nValueReferences,
                                                const fmi3Int32 orders[], fmi3Float64 values[],
                                                size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return fw3_unsupported(instance, "fmi3GetOutputDerivatives", "this FMU provides no output "
                           "derivatives (maxOutputDerivativeOrder=0)");
}

/* A model's refusal leaves the instance in Step Mode after a discarded step (Discard) or in
 * the error state (Error), and asks the host to terminate; the time reached is reported. */
FMI3_Export fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                                  fmi3Float64 communicationStepSize,
                                  fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                  fmi3Boolean *eventHandlingNeeded,
                                  fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                                  fmi3Float64 *lastSuccessfulTime)
{
    FwInstance *inst = fw_open(instance, "fmi3DoStep", FW_MODE_STEP_COMPLETE);
    FwStatus st;
    int model_failed;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL)
        return fmi3Error;
    fw_set_refused(inst, 0);
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL
        || lastSuccessfulTime == NULL) {
        fw_logmsg(inst, FW_ERROR, "fmi3DoStep refused: NULL eventHandlingNeeded, "
                  "terminateSimulation, earlyReturn or lastSuccessfulTime pointer");
        fw_set_refused(inst, 1);
        return fmi3Error;
    }
    *eventHandlingNeeded = *terminateSimulation = *earlyReturn = fmi3False;
    st = fw_do_step(inst, "fmi3DoStep", currentCommunicationPoint, communicationStepSize,
                    &model_failed);
    if (model_failed)
        *terminateSimulation = fmi3True;
    *lastSuccessfulTime = fw_time(inst);
    return (fmi3Status)st;
}
