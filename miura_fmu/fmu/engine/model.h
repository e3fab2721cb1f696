/*
 * What a model implements for the FMI layers (fmi2_layer.c, fmi3_layer.c over fmu_core.c), and what
 * they offer it. A model is written once for both: its types are FMI 2.0's (the same C types as FMI
 * 3.0's Float64, Int32 and String; statuses have the same numbers), its value references are the
 * scalar ones of the FMI 2.0 description (the FMI 3.0 layer maps an array to its elements), and its
 * messages name the call being served (fmu_call) and other calls by fmu_api's prefix.
 *
 * A model is a configuration header (model_config.h: its GUID, LogCategories, capabilities, the
 * numbers of continuous states and event indicators) and one C file with the functions below; the
 * tube (tube_model.c, over the generated model library) and the spacecraft bus (bus_model.c) are the
 * two. The layer holds every rule that names no model: logging, the state machines of both interface
 * types, argument checks, time and the communication points, FMU-state handles and their serialized
 * envelope, status inquiries, and what an FMU does not provide. A model holds its variables, their
 * values and rules, and its physics.
 *
 * Every model function that can fail returns an fmi2Status and has logged why (fmu_report); a refused
 * call leaves the model as it was.
 */
#ifndef MIURA_MODEL_H
#define MIURA_MODEL_H

#include <stddef.h>

#include "fmi2Functions.h" /* the standard's types and prototypes (FMPy ships them: fmpy/c-code) */
#include "model_config.h"  /* MODEL_GUID, MODEL_N_CATEGORIES, MODEL_CATEGORY_NAMES, MODEL_LOG_CATEGORIES,
                              MODEL_MODEL_EXCHANGE, MODEL_NX, MODEL_NZ, MODEL_DIRECTIONAL,
                              MODEL_STATE_MAGIC */

typedef struct fmu fmu_t;     /* the layer's instance */
typedef struct model model_t; /* the model's instance */

/* -- the layer's services ------------------------------------------------------------------------------ */
/* log `fmt` with `status` (fmi2Warning, fmi2Discard or fmi2Error) whatever loggingOn is, unless the master
 * switched errors off; returns status */
fmi2Status fmu_report(const fmu_t *f, fmi2Status status, const char *fmt, ...);
/* log under `category` if the master switched it on */
void fmu_note(const fmu_t *f, const char *category, const char *fmt, ...);
int fmu_logs(const fmu_t *f, const char *category);
void *fmu_alloc(const fmu_t *f, size_t n); /* zeroed; the host's allocateMemory if it gave one */
void fmu_release(const fmu_t *f, void *p);
int fmu_type(const fmu_t *f); /* 0 Model Exchange, 1 co-simulation (the same in FMI 2.0 and 3.0) */
int fmu_state(const fmu_t *f); /* FMU_INSTANTIATED, ... (fmi2_common.h) */
double fmu_time(const fmu_t *f);
double fmu_stop_time(const fmu_t *f); /* INFINITY without one */
const char *fmu_call(const fmu_t *f); /* the FMI call being served ("fmi2SetReal", "fmi3SetFloat64", ...) */
const char *fmu_api(const fmu_t *f);  /* "fmi2" or "fmi3": the prefix of the calls a message names */
/* FMI 3.0 co-simulation with earlyReturnAllowed: model_do_step may end the step at an event before t1, and
 * says at which time with fmu_return_early (the layer then reports earlyReturn and lastSuccessfulTime) */
int fmu_early_return_allowed(const fmu_t *f);
void fmu_return_early(fmu_t *f, double t);
/* FMI 3.0 co-simulation with an intermediate-update callback: whether the host gave one, and the call of it
 * for the time t inside the step (the model shows its values at t meanwhile; the host may read them) */
int fmu_intermediate_wanted(const fmu_t *f);
void fmu_intermediate_update(fmu_t *f, double t);

/* -- the model's functions ----------------------------------------------------------------------------- */
model_t *model_new(fmu_t *f);  /* an instance with the start values; NULL when it cannot be made (reported) */
void model_free(fmu_t *f, model_t *m);
fmi2Status model_reset(fmu_t *f, model_t *m); /* the start values again (fmi2Reset, fmi2SetupExperiment's t0) */
fmi2Status model_exit_initialization(fmu_t *f, model_t *m);
void model_logging_changed(fmu_t *f, model_t *m);

/* typed access; the layer has checked the state and the arrays */
fmi2Status model_get_real(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2Real v[]);
fmi2Status model_get_integer(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]);
fmi2Status model_get_boolean(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]);
fmi2Status model_get_string(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2String v[]);
fmi2Status model_set_real(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]);
fmi2Status model_set_integer(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]);
fmi2Status model_set_boolean(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]);
fmi2Status model_set_string(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2String v[]);

/* co-simulation: one communication step of h from the communication point tc to t1 (checked by the layer:
 * tc is the FMU's time fmu_time to 1e-9 relative, h > 0 finite; t1 = tc + h, or stopTime within 1e-9 of it) */
fmi2Status model_do_step(fmu_t *f, model_t *m, double tc, double h, double t1);

#if MODEL_MODEL_EXCHANGE
/* Model Exchange (MODEL_NX continuous states, MODEL_NZ event indicators) */
void model_time_changed(fmu_t *f, model_t *m);
void model_get_states(fmu_t *f, model_t *m, fmi2Real x[]);
fmi2Status model_set_states(fmu_t *f, model_t *m, const fmi2Real x[]); /* finite, checked by the layer */
void model_nominals(fmu_t *f, model_t *m, fmi2Real x[]);
fmi2Status model_derivatives(fmu_t *f, model_t *m, fmi2Real dx[]);
fmi2Status model_event_indicators(fmu_t *f, model_t *m, fmi2Real z[]);
fmi2Status model_completed_step(fmu_t *f, model_t *m, fmi2Boolean *enter_event_mode);
fmi2Status model_event_update(fmu_t *f, model_t *m, fmi2EventInfo *info);
#endif

#if MODEL_DIRECTIONAL
/* dz = (dz/du) du (the directional derivative), and du = w' dz/du (the adjoint derivative: its transpose, seeded
 * over the unknowns z) */
fmi2Status model_directional_derivative(fmu_t *f, model_t *m, const fmi2ValueReference z[], size_t nz,
                                        const fmi2ValueReference u[], size_t nu, const fmi2Real du[], fmi2Real dz[]);
fmi2Status model_adjoint_derivative(fmu_t *f, model_t *m, const fmi2ValueReference z[], size_t nz,
                                    const fmi2ValueReference u[], size_t nu, const fmi2Real w[], fmi2Real du[]);
#endif

/* the FMU state: model_snapshot_bytes() bytes, everything needed to go on bit for bit */
size_t model_snapshot_bytes(void);
void model_save(fmu_t *f, model_t *m, void *snapshot);
int model_snapshot_valid(const void *snapshot); /* 1 if these bytes are a snapshot of this build */
void model_restore(fmu_t *f, model_t *m, const void *snapshot);

#endif
