/*
 * lanekeep native FMI 2.0 co-simulation framework: the FMI 2.0 layer's header.
 *
 * The model-free core (fw_core.h, fw_*.c) is shared with the FMI 3.0 framework; this header
 * gives it the FMI 2.0 standard's header, the sources-that-combine prefix of the fmi2
 * functions and what the core takes from the version (fw_core.h says what), then includes
 * fw_core.h: the instance, value arrays, clock, variable-table types, fw_log, fw_time.
 */
#ifndef FMI2_FRAMEWORK_H
#define FMI2_FRAMEWORK_H

#include <stddef.h>

#include "fmi2Functions.h"

/* Sources that combine (FMI 2.0 section 2.1.1): a tool that compiles several source FMUs
 * into one binary defines FMI2_FUNCTION_PREFIX=<modelIdentifier>_ for each, and every fmi2
 * function is then named <modelIdentifier>_fmi2... . The standard fmi2Functions.h builds the
 * names with fmi2FullName; FMPy's copy (what this project compiles against) ignores the macro,
 * so it is applied here: fmi2FullName is expanded where a name is used, so redefining it
 * after the header prefixes every fmi2 function the framework defines (each definition is
 * FMI2_Export itself: the header's declarations may carry the plain names).
 *
 * Every other external name carries the model identifier (FW_NAME, fw_core.h). */
#ifdef FMI2_FUNCTION_PREFIX
#undef fmi2FullName
#define FW_PASTE_PREFIX_(a, b) a##b
#define FW_PASTE_PREFIX(a, b) FW_PASTE_PREFIX_(a, b)
#define fmi2FullName(name) FW_PASTE_PREFIX(FMI2_FUNCTION_PREFIX, name)
#endif

/* What the core takes from FMI 2.0 (fw_core.h) */
#define FW_HOST_FIELDS fmi2CallbackFunctions cb;    /* copied */
#define FW_INSTANCE_MAGIC 0x4C4B4657u               /* "LKFW" */
#define FW_API_PREFIX "fmi2"
#define FW_API_STEP_MODE "step mode"
#define FW_API_MODE_NAMES "instantiated", "initializationMode", "stepComplete", "stepFailed", \
    "terminated", "error", "unknown"
#define FW_API_NOT_ALLOWED "%s refused: not allowed in state %s (allowed: %s)"
#define FW_API_STATE "FMUstate"
#define FW_STATE_MAGIC 0x4C4B5354u                  /* "LKST" */
#define FW_STATE_FREED 0x46524545u                  /* "FREE" */
#define FW_STATE_VERSION 2u                         /* 2: the clock's phase (issue 20) */
#define FW_STATE_OWNER "lanekeep framework"
#define FW_TOKEN_NAME "GUID"

#include "fw_core.h"

#endif
