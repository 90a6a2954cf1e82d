/*
 * The C types the model hooks (model.h) and the model glue name, for a framework that is not
 * the FMI 2.0 one (fmi3_framework.h).
 *
 * model.h and the glue of each model (controller_model.c, plant_model.c) are written with the
 * FMI 2.0 names: a hook returns fmi2Status, takes an fmi2ValueReference, and the values are
 * fmi2Real, fmi2Integer and fmi2Boolean (fmi2True, fmi2False). The FMI 3.0 framework serves
 * the same hooks to the same glue unchanged, so it needs those names too, and nothing else of
 * FMI 2.0. They are defined here with the underlying C types of the FMI 2.0 standard
 * (fmi2TypesPlatform.h, fmi2FunctionTypes.h), so a value has the same representation whichever
 * framework runs the model; no FMI 2.0 header is needed to build an FMI 3.0 FMU. Where the FMI
 * 2.0 headers are included already, theirs are used.
 */
#ifndef FW_HOOK_TYPES_H
#define FW_HOOK_TYPES_H

#ifndef fmi2TypesPlatform_h
typedef double fmi2Real;                /* a Real value (FMI 3.0: Float64) */
typedef int fmi2Integer;                /* an Integer or Enumeration value, 32 bits */
typedef int fmi2Boolean;                /* fmi2True or fmi2False (FMI 3.0: bool) */
typedef unsigned int fmi2ValueReference;/* a row of the variable table (fw_vars.c) */
#define fmi2True 1
#define fmi2False 0
#endif

#ifndef fmi2FunctionTypes_h
/* What a hook returns (model.h): OK and Warning go on, Discard refuses, Error stops. */
typedef enum {
    fmi2OK,
    fmi2Warning,
    fmi2Discard,
    fmi2Error,
    fmi2Fatal,
    fmi2Pending
} fmi2Status;
#endif

#endif
