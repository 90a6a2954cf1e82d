/*
 * lanekeep native FMI 3.0 co-simulation framework: the FMI 3.0 layer over the model-free core
 * (issue 24). Co-simulation is implemented; Model Exchange, Scheduled Execution, Event Mode,
 * clocks, Configuration Mode, derivatives and dependencies are refused, each with its reason
 * logged. See fmi3_framework.h for what the layer gives the core, fmi3_internal.h for its
 * files, model.h for the hooks: this one holds the host's logger, the instance's life (its
 * states) and the resources folder.
 *
 * The contract is the FMI 2.0 build's (fmu_src/framework/README.md), in FMI 3.0 terms:
 * - every function checks the instance, its state and its arguments; a refusal returns
 *   fmi3Error (wrong state, NULL pointer, unknown value reference or one inside an array, a
 *   value reference of another type, nValues not the number of elements, a write to an
 *   output, local or constant, a bad step) or fmi3Discard (a value out of its declared range
 *   or not finite, a fixed parameter in Step Mode, the model's own check) and logs the reason
 *   whatever loggingOn says; a refused call changes nothing (a set call is refused whole);
 * - fmi3DoStep takes any step h > 0, cut at the sample instants t0 + k dt it crosses (model.h);
 *   the time is counted (t0 + k dt + phase); the same core as the FMI 2.0 build, so the same
 *   numbers;
 * - FMU states are validated completely (header, checksum, clock, every value, the model's
 *   check) before anything changes.
 */
#include "fmi3_internal.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

/* ================================================================== logging */

/* fw_internal.h. FMI 3.0 hands the message over as it is (no format string, section 2.3.1):
 * no escaping. */
void fw_emit(const FwInstance *inst, FwStatus st, const char *category, const char *text)
{
    if (inst->log_message != NULL)
        inst->log_message(inst->env, (fmi3Status)st, category, text);
}

/* ================================================================== resource folder */

/* FMI 3.0 passes the resources folder as a native path ending in a separator (section
 * 2.3.1): it must be an existing folder named resources, no longer than FW_PATH_MAX. */
static int resource_path(const char *given, char *out, size_t size, char *why, size_t n)
{
    struct stat st;
    size_t len;
    const char *base;
    if (given == NULL) {
        snprintf(why, n, "no resource path (NULL): the FMU's resources folder is needed");
        return 1;
    }
    len = fw_bounded_len(given, size - 1);
    if (len > size - 1) {
        snprintf(why, n, "resource path refused: longer than %d bytes", FW_PATH_MAX);
        return 1;
    }
    memcpy(out, given, len);
    while (len > 1 && (out[len - 1] == '/' || out[len - 1] == '\\'))
        len--;
    out[len] = '\0';
    if (len == 0 || stat(out, &st) != 0 || !S_ISDIR(st.st_mode)) {
        snprintf(why, n, "resource path '%.300s' refused: not a folder", given);
        return 1;
    }
    for (base = out + len; base > out && base[-1] != '/' && base[-1] != '\\'; base--)
        ;
    if (strcmp(base, "resources") != 0) {
        snprintf(why, n, "resource path '%.300s' refused: not an FMU's resources folder (a "
                 "folder named resources)", given);
        return 1;
    }
    return 0;
}

/* ================================================================== common functions */

FMI3_Export const char *fmi3GetVersion(void)
{
    return fmi3Version;
}

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                                           size_t nCategories, const fmi3String categories[])
{
    FW_OPEN_AND(instance, "fmi3SetDebugLogging", ALL_MODES,
                fw_set_debug_logging(inst, "fmi3SetDebugLogging", loggingOn, nCategories,
                                     categories));
}

/* The refusal of an instantiation, told to the host's logger when there is one. */
static void refuse_new(fmi3InstanceEnvironment env, fmi3LogMessageCallback log_message,
                       const char *fmt, ...)
{
    char text[FW_MSG_MAX + 64];
    va_list args;
    if (log_message == NULL)
        return;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    log_message(env, fmi3Error, fw_category_name(FW_CAT_ERROR), text);
}

/* An instantiation of an interface other than co-simulation: refused (NULL). */
static fmi3Instance co_simulation_only(fmi3InstanceEnvironment env,
                                       fmi3LogMessageCallback log_message, const char *fname)
{
    refuse_new(env, log_message, "%s refused: %s implements co-simulation only", fname,
               FW_MODEL_IDENTIFIER);
    return NULL;
}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn;
    return co_simulation_only(instanceEnvironment, logMessage, "fmi3InstantiateModelExchange");
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    return co_simulation_only(instanceEnvironment, logMessage,
                              "fmi3InstantiateScheduledExecution");
}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    char why[FW_MSG_MAX];
    char path[FW_PATH_MAX + 1];
    FwInstance *inst;
    (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;               /* never called: no intermediate update */
    if (instanceName == NULL) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: "
                   "NULL instance name");
        return NULL;
    }
    if (instantiationToken == NULL || strcmp(instantiationToken, FW_GUID) != 0) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: "
                   "instantiation token '%.100s' is not this FMU's (%s)",
                   instantiationToken ? instantiationToken : "(NULL)", FW_GUID);
        return NULL;
    }
    if (eventModeUsed) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: "
                   "eventModeUsed, but %s has no Event Mode (hasEventMode=false)",
                   FW_MODEL_IDENTIFIER);
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: %lu "
                   "required intermediate variables, but %s provides no intermediate update "
                   "(providesIntermediateUpdate=false)",
                   (unsigned long)nRequiredIntermediateVariables, FW_MODEL_IDENTIFIER);
        return NULL;
    }
    if (resource_path(resourcePath, path, sizeof path, why, sizeof why) != 0) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: %s",
                   why);
        return NULL;
    }
    inst = (FwInstance *)calloc(1, sizeof *inst);
    if (inst == NULL) {
        refuse_new(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation refused: out "
                   "of memory (%lu bytes)", (unsigned long)sizeof(FwInstance));
        return NULL;
    }
    inst->env = instanceEnvironment;
    inst->log_message = logMessage;
    fw_init_instance(inst, instanceName, path, loggingOn);
    return inst;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance instance)
{
    fw_free_instance(instance);
}

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance instance,
                                                   fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined,
                                                   fmi3Float64 stopTime)
{
    static const char fname[] = "fmi3EnterInitializationMode";
    FwInstance *inst = fw_open(instance, fname, FW_MODE_INSTANTIATED);
    if (inst == NULL)
        return fmi3Error;
    if (fw_check_experiment(inst, fname, toleranceDefined, tolerance, startTime,
                            stopTimeDefined, stopTime) != FW_OK)
        return fmi3Error;
    inst->clock.mode = FW_MODE_INIT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    /* co-simulation without event mode: Step Mode */
    FW_OPEN_AND(instance, "fmi3ExitInitializationMode", FW_MODE_INIT,
                fw_exit_init(inst, "fmi3ExitInitializationMode"));
}

FMI3_Export fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    return fw3_unsupported(instance, "fmi3EnterEventMode", "this FMU has no Event Mode "
                           "(hasEventMode=false)");
}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance instance)
{
    FW_OPEN_AND(instance, "fmi3Terminate", FW_MODE_STEP_COMPLETE | FW_MODE_STEP_FAILED,
                fw_set_mode(inst, FW_MODE_TERMINATED));
}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance instance)
{
    FW_OPEN_AND(instance, "fmi3Reset", ALL_MODES, fw_to_start(inst));
}
