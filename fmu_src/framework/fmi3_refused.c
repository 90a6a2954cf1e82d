/*
 * fmi3_refused.c - the fmi3 functions of the interfaces this FMU does not implement (Model
 * Exchange, Scheduled Execution, Event Mode, clocks, Configuration Mode, partial derivatives,
 * per-element dependencies): each checks its instance and is refused with the capability that
 * says so (fw3_unsupported, fmi3_internal.h).
 */
#include "fmi3_internal.h"

#define NO_CLOCKS "this FMU has no clocks"

FMI3_Export fmi3Status fmi3GetClock(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    return fw3_unsupported(instance, "fmi3GetClock", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetClock(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    return fw3_unsupported(instance, "fmi3SetClock", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                                           fmi3ValueReference valueReference,
                                                           size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return fw3_unsupported(instance, "fmi3GetNumberOfVariableDependencies", "this FMU declares "
                           "its dependencies in modelDescription.xml only "
                           "(providesPerElementDependencies=false)");
}

FMI3_Export fmi3Status fmi3GetVariableDependencies(fmi3Instance instance,
                                                   fmi3ValueReference dependent,
                                                   size_t elementIndicesOfDependent[],
                                                   fmi3ValueReference independents[],
                                                   size_t elementIndicesOfIndependents[],
                                                   fmi3DependencyKind dependencyKinds[],
                                                   size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return fw3_unsupported(instance, "fmi3GetVariableDependencies", "this FMU declares its "
                           "dependencies in modelDescription.xml only "
                           "(providesPerElementDependencies=false)");
}

/* ================================================================== not provided */

#define NO_DERIVATIVES "this FMU provides no partial derivatives " \
                       "(providesDirectionalDerivatives=false, providesAdjointDerivatives=false)"

FMI3_Export fmi3Status fmi3GetDirectionalDerivative(
    fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return fw3_unsupported(instance, "fmi3GetDirectionalDerivative", NO_DERIVATIVES);
}

FMI3_Export fmi3Status fmi3GetAdjointDerivative(
    fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return fw3_unsupported(instance, "fmi3GetAdjointDerivative", NO_DERIVATIVES);
}

#define NO_CONFIGURATION "this FMU has no structural parameters (no Configuration Mode)"

FMI3_Export fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return fw3_unsupported(instance, "fmi3EnterConfigurationMode", NO_CONFIGURATION);
}

FMI3_Export fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return fw3_unsupported(instance, "fmi3ExitConfigurationMode", NO_CONFIGURATION);
}

FMI3_Export fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance,
                                              const fmi3ValueReference valueReferences[],
                                              size_t nValueReferences, fmi3Float64 intervals[],
                                              fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return fw3_unsupported(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                               const fmi3ValueReference valueReferences[],
                                               size_t nValueReferences, fmi3UInt64 counters[],
                                               fmi3UInt64 resolutions[],
                                               fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    (void)qualifiers;
    return fw3_unsupported(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetShiftDecimal(fmi3Instance instance,
                                           const fmi3ValueReference valueReferences[],
                                           size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return fw3_unsupported(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetShiftFraction(fmi3Instance instance,
                                            const fmi3ValueReference valueReferences[],
                                            size_t nValueReferences, fmi3UInt64 counters[],
                                            fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return fw3_unsupported(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance,
                                              const fmi3ValueReference valueReferences[],
                                              size_t nValueReferences,
                                              const fmi3Float64 intervals[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return fw3_unsupported(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                               const fmi3ValueReference valueReferences[],
                                               size_t nValueReferences,
                                               const fmi3UInt64 counters[],
                                               const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return fw3_unsupported(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetShiftDecimal(fmi3Instance instance,
                                           const fmi3ValueReference valueReferences[],
                                           size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return fw3_unsupported(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetShiftFraction(fmi3Instance instance,
                                            const fmi3ValueReference valueReferences[],
                                            size_t nValueReferences,
                                            const fmi3UInt64 counters[],
                                            const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return fw3_unsupported(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

#define NO_EVENTS "this FMU has no Event Mode (hasEventMode=false)"

FMI3_Export fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return fw3_unsupported(instance, "fmi3EvaluateDiscreteStates", "this FMU does not provide it "
                           "(providesEvaluateDiscreteStates=false)");
}

FMI3_Export fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance,
                                                fmi3Boolean *discreteStatesNeedUpdate,
                                                fmi3Boolean *terminateSimulation,
                                                fmi3Boolean *nominalsOfContinuousStatesChanged,
                                                fmi3Boolean *valuesOfContinuousStatesChanged,
                                                fmi3Boolean *nextEventTimeDefined,
                                                fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined; (void)nextEventTime;
    return fw3_unsupported(instance, "fmi3UpdateDiscreteStates", NO_EVENTS);
}

/* Model Exchange: never instantiated, so no instance reaches these; refused all the same. */
#define NO_ME "this FMU implements co-simulation only (no Model Exchange)"

FMI3_Export fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return fw3_unsupported(instance, "fmi3EnterContinuousTimeMode", NO_ME);
}

FMI3_Export fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                                   fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi3Boolean *enterEventMode,
                                                   fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return fw3_unsupported(instance, "fmi3CompletedIntegratorStep", NO_ME);
}

FMI3_Export fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return fw3_unsupported(instance, "fmi3SetTime", NO_ME);
}

FMI3_Export fmi3Status fmi3SetContinuousStates(fmi3Instance instance,
                                               const fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return fw3_unsupported(instance, "fmi3SetContinuousStates", NO_ME);
}

FMI3_Export fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance,
                                                         fmi3Float64 derivatives[],
                                                         size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    return fw3_unsupported(instance, "fmi3GetContinuousStateDerivatives", NO_ME);
}

FMI3_Export fmi3Status fmi3GetEventIndicators(fmi3Instance instance,
                                              fmi3Float64 eventIndicators[],
                                              size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    return fw3_unsupported(instance, "fmi3GetEventIndicators", NO_ME);
}

FMI3_Export fmi3Status fmi3GetContinuousStates(fmi3Instance instance,
                                               fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return fw3_unsupported(instance, "fmi3GetContinuousStates", NO_ME);
}

FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance,
                                                         fmi3Float64 nominals[],
                                                         size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    return fw3_unsupported(instance, "fmi3GetNominalsOfContinuousStates", NO_ME);
}

FMI3_Export fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance,
                                                      size_t *nEventIndicators)
{
    (void)nEventIndicators;
    return fw3_unsupported(instance, "fmi3GetNumberOfEventIndicators", NO_ME);
}

FMI3_Export fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance,
                                                       size_t *nContinuousStates)
{
    (void)nContinuousStates;
    return fw3_unsupported(instance, "fmi3GetNumberOfContinuousStates", NO_ME);
}

FMI3_Export fmi3Status fmi3ActivateModelPartition(fmi3Instance instance,
                                                  fmi3ValueReference clockReference,
                                                  fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return fw3_unsupported(instance, "fmi3ActivateModelPartition", "this FMU implements "
                           "co-simulation only (no Scheduled Execution)");
}
