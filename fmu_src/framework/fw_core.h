/*
 * fw_core.h - the version-neutral part of the lanekeep native co-simulation frameworks: what a
 * model (model.h, its glue) and the model-free core (fw_*.c) see whichever FMI version
 * serves them. The version's header (fmi2_framework.h, fmi3_framework.h) includes it after
 * defining what the core takes from the version:
 *
 *   FW_HOST_FIELDS      the instance's fields of the host's logger (FwInstance, below);
 *   FW_INSTANCE_MAGIC   the live instance's tag;
 *   FW_API_PREFIX       "fmi2" or "fmi3": the functions the core's messages name;
 *   FW_API_STEP_MODE    the name of step mode in its messages;
 *   FW_API_MODE_NAMES   the names of the FwModes in its messages, in their order, and that of
 *                       an unknown mode last;
 *   FW_API_NOT_ALLOWED  the message of a call refused in the wrong mode (fname, the mode,
 *                       the allowed modes);
 *   FW_API_STATE        the FMU-state word of the version's function names (FMUstate);
 *   FW_STATE_MAGIC, FW_STATE_FREED, FW_STATE_VERSION, FW_STATE_OWNER, FW_TOKEN_NAME
 *                       an FMU state's tags, format version and the words of its checks;
 *
 * and the version's files define fw_emit (fw_internal.h), the hand-over to the host's logger.
 *
 * The framework owns the instance (logger, instance name, resource folder, the FMI state
 * machine), the value arrays (Real/Integer/Boolean/String by slot, as the generated variable
 * table fw_vars.h/.c lays them out) and the model's POD state (ModelState of the model's
 * model_config.h; a model that needs work space outside its state defines MODEL_HAS_SCRATCH
 * and a ModelScratch type there too). A model implements the hooks of model.h; it reads and
 * writes its variables as inst->v.r[FW_R_name] and so on.
 *
 * Rules: C99, no globals (the variable table is a read-only constant), no allocation in the
 * step, every exported function checks its state and arguments.
 */
#ifndef FW_CORE_H
#define FW_CORE_H

#include <stddef.h>

#include "fw_vars.h"        /* generated from the Python VarSpec table */
#include "model_config.h"   /* the model's ModelState (POD, fixed size, no pointers) */

/* Every external name of the framework besides the fmi2/fmi3 functions, of the generated
 * table and of the model's hooks (model.h) carries the model identifier FW_MODEL_ID of
 * fw_vars.h: fw_log is <modelIdentifier>_fw_log, and so on. Everything else in the framework
 * is static, so the sources of several models link into one binary. */
#define FW_PASTE_NAME_(a, b) a##_##b
#define FW_PASTE_NAME(a, b) FW_PASTE_NAME_(a, b)
/* FW_NAME(fw_log) is <modelIdentifier>_fw_log */
#define FW_NAME(name) FW_PASTE_NAME(FW_MODEL_ID, name)
#define fw_var_table FW_NAME(fw_var_table)
#define fw_log FW_NAME(fw_log)
#define fw_time FW_NAME(fw_time)

#ifndef FW_STRING_MAX
#define FW_STRING_MAX 255         /* longest String value in bytes (longer is refused) */
#endif
#ifndef FW_PATH_MAX
#define FW_PATH_MAX 4096          /* longest resource folder path in bytes */
#endif
#ifndef FW_NAME_MAX
#define FW_NAME_MAX 255           /* longest instance name kept (longer is cut) */
#endif
#ifndef FW_MAX_SUBSTEPS
#define FW_MAX_SUBSTEPS 1000000L  /* most sample intervals one doStep may cross */
#endif
/* Two times closer than FW_TIME_TOL * dt are the same instant: a communication point that
 * close to a sample instant is that sample instant (doStep). */
#define FW_TIME_TOL 1e-9
#define FW_MSG_MAX 1024           /* longest log message */

#define FW_DIM(n) ((n) > 0 ? (n) : 1)

/* The store's value types: those of the FMI 2.0 standard's fmi2TypesPlatform.h, so a value
 * has the same representation whichever framework runs the model. */
typedef double FwReal;
typedef int FwInteger;
typedef int FwBoolean;            /* 1 or 0 */

/* What a framework function returns, the FMI statuses in their order (both versions). */
typedef enum { FW_OK = 0, FW_WARNING, FW_DISCARD, FW_ERROR, FW_FATAL } FwStatus;

typedef enum { FW_REAL = 0, FW_INTEGER = 1, FW_BOOLEAN = 2, FW_STRING = 3 } FwType;

/* VarSpec.kind of lanekeep.fmi.variables */
typedef enum {
    FW_PARAMETER = 0,   /* causality parameter, variability fixed */
    FW_TUNABLE = 1,     /* causality parameter, variability tunable */
    FW_INPUT = 2,
    FW_OUTPUT = 3,
    FW_LOCAL = 4,
    FW_CONSTANT = 5
} FwKind;

/* One row of the variable table; the value reference is the row's index. */
typedef struct {
    const char *name;
    const char *unit;       /* "" if none */
    FwType type;
    FwKind kind;
    unsigned slot;          /* index in the array of its type */
    double start;           /* Real, Integer or Boolean start (0 if none) */
    const char *start_str;  /* String start ("" if none) */
    int has_min, has_max;
    double min, max;        /* Real or Integer range (exact for 32-bit integers) */
} FwVar;

/* The table of the generated fw_vars.c: FW_NVARS rows. */
const FwVar *fw_var_table(void);

/* The FMI states (FMI 3.0: STEP_COMPLETE is Step Mode, STEP_FAILED Step Mode after a
 * discarded step, ERROR the state after an error). */
typedef enum {
    FW_MODE_INSTANTIATED = 1,
    FW_MODE_INIT = 2,
    FW_MODE_STEP_COMPLETE = 4,
    FW_MODE_STEP_FAILED = 8,
    FW_MODE_TERMINATED = 16,
    FW_MODE_ERROR = 32
} FwMode;

/* Every variable's current value, by type and slot (fixed size, no pointers). */
typedef struct {
    FwReal r[FW_DIM(FW_NR)];
    FwInteger i[FW_DIM(FW_NI)];
    FwBoolean b[FW_DIM(FW_NB)];
    char s[FW_DIM(FW_NS)][FW_STRING_MAX + 1];
} FwValues;

/* What an FMU state holds besides the values: it is restored as a whole. */
typedef struct {
    int mode;               /* FwMode */
    int tuning_dirty;       /* a tunable was written since the last step */
    long long k;            /* the sample interval of the current time: t0 + k dt <= t */
    double t0;              /* the start time */
    double dt;              /* the model's dt fixed at the end of initialisation */
    double phase;           /* t - (t0 + k dt), in [0, dt): 0 at a sample instant (issue 20;
                             * the current time is t0 + k dt + phase, never a sum of steps) */
} FwClock;

/* The Real inputs as the set path sees them (fw_values.c), from the table at instantiate:
 * each value reference's slot (-1: not a Real input), each slot's declared range (-inf /
 * +inf without a bound), the longest run of Real inputs whose value references and slots both
 * follow each other (run_n of them from run_vr, in slots from run_slot); and whether every
 * finite Real input in the store is known to lie within its range (in_range 0: the step
 * checks them all, fw_step.c). */
typedef struct {
    int slot[FW_DIM(FW_NVARS)];
    double lo[FW_DIM(FW_NR)], hi[FW_DIM(FW_NR)];
    unsigned run_vr, run_n, run_slot;
    int in_range;
} FwInputPath;

typedef struct FwInstance {
    unsigned magic;                         /* FW_INSTANCE_MAGIC while alive */
    FW_HOST_FIELDS                          /* the host's logger (the version's) */
    char name[FW_NAME_MAX + 1];
    char resources[FW_PATH_MAX + 1];        /* the resources folder, no trailing separator */
    int logging_on;
    unsigned log_mask;                      /* enabled categories (bit per category) */
    FwClock clock;
    FwValues v;
    /* the inputs outside their declared range at the last step (count, first value
     * references): the warning is logged when this changes, not at every step */
    unsigned range_bad_n, range_bad_vr[5];
    FwInputPath in;                         /* not in FMU states */
    ModelState state;                       /* the model's own state */
#ifdef MODEL_HAS_SCRATCH
    ModelScratch scratch;                   /* the model's work space, not in FMU states */
#endif
} FwInstance;

/* What a finite input outside its declared range becomes (FW_INPUT_POLICY in the model's
 * model_config.h): NaN (the default) or the nearest bound. */
enum { FW_INPUT_INVALID = 0, FW_INPUT_CLAMP = 1 };

/* Log levels of the model cores' lk_log_fn convention. */
enum { FW_LOG_INFO = 0, FW_LOG_WARNING = 1, FW_LOG_ERROR = 2 };

/* A message from the model (env is the FwInstance): level 0 is logged only with
 * loggingOn, warnings and errors always. Signature of the cores' lk_log_fn. */
void fw_log(void *env, int level, const char *msg);

/* Current model time t0 + k*dt + phase (t0 + k*dt at a sample instant). */
double fw_time(const FwInstance *inst);

#endif
