/*
 * The FMI 2.0 layer: every fmi2 function, over one model (model.h: the tube's tube_model.c or the
 * bus's bus_model.c, with its model_config.h).
 *
 * What the layer holds, for any model:
 * - instances: the host's callbacks and memory functions, the instance name, the interface type
 *   (co-simulation always; Model Exchange where MODEL_MODEL_EXCHANGE), the GUID check;
 * - logging: the model's LogCategories; errors are logged whatever loggingOn is, until the master
 *   switches them off (fmi2SetDebugLogging with loggingOn = false for all categories, logStatusError
 *   or logAll); the other categories as the master switches them;
 * - the state machines: co-simulation (FMI 2.0.4 section 4.2.4: Instantiated, Initialization Mode,
 *   stepComplete, Terminated) and Model Exchange (section 3.2.3: Instantiated, Initialization Mode,
 *   Event Mode, Continuous-Time Mode, Terminated); a call made in a state that does not allow it is
 *   fmi2Error with a message naming the state, where the call is allowed and what to do, and nothing
 *   changes (fmi2_common.h, fmu_refusal);
 * - time: fmi2SetupExperiment's start and stop time; in co-simulation the communication points
 *   (currentCommunicationPoint must be the FMU's time to 1e-9 relative, the step size finite and > 0,
 *   a step ending within 1e-9 of stopTime ends at stopTime); in Model Exchange fmi2SetTime;
 * - argument checks: NULL arrays, state vectors of the wrong length, non-finite states;
 * - FMU states: handles registered per instance, and the serialized envelope (fmi2_common.h);
 * - status inquiries, and what the FMU does not provide.
 *
 * No call returns fmi2Fatal.
 */
#ifdef _WIN32
#define __USE_MINGW_ANSI_STDIO 1 /* C99 printf (%zu, %llu, two-digit exponents) */
#endif
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_core.h"


/* the host's logger: FMI 2.0's callback names the instance */
static void emit(const fmu_t *f, int status, const char *category, const char *msg) {
  ((fmi2CallbackLogger)f->logger)(f->env, f->name, (fmi2Status)status, category, msg);
}

#define INSTANCE(c, name) fmu_t *f = (fmu_t *)(c); if (!f) return fmi2Error; f->call = name
#define GUARD(mask) do { if (fmu_core_refused(f, mask)) return fmi2Error; } while (0)
#define ARRAYS(n, vr, v) do { if ((n) && (!(vr) || !(v))) return fmu_report(f, fmi2Error, FMU_ARRAYS_MESSAGE, f->call, \
  (size_t)(n)); } while (0)
#define READABLE() do { if (f->state == FMU_INSTANTIATED) return fmu_report(f, fmi2Error, FMU_READABLE_MESSAGE, f->call); \
  } while (0)
/* an interface type's own call in an instance of the other type */
#define ONLY(want) do { if (f->type != (want)) return fmu_report(f, fmi2Error, "%s: not allowed in a %s instance: it " \
  "is a %s function (fmi2Instantiate's fmuType); nothing was done", f->call, f->type == fmi2ModelExchange ? "Model Exchange" : \
  "co-simulation", (want) == fmi2ModelExchange ? "Model Exchange" : "co-simulation"); } while (0)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
  (void)resources; (void)visible; /* the model is compiled in: the FMU needs no resources */
  fmu_t probe;
  memset(&probe, 0, sizeof probe);
  probe.version = 2;
  probe.call = "fmi2Instantiate";
  probe.emit = emit;
  if (cb) {
    probe.logger = (const void *)cb->logger;
    probe.env = cb->componentEnvironment;
    probe.allocate = cb->allocateMemory;
    probe.deallocate = cb->freeMemory;
  }
  snprintf(probe.name, sizeof probe.name, "%s", name ? name : "");
  if (type != fmi2CoSimulation && !(MODEL_MODEL_EXCHANGE && type == fmi2ModelExchange)) {
    if (MODEL_MODEL_EXCHANGE)
      fmu_report(&probe, fmi2Error, "fmi2Instantiate: fmuType = %d is invalid: it must be fmi2ModelExchange (0) or "
                 "fmi2CoSimulation (1)", (int)type);
    else
      fmu_report(&probe, fmi2Error, "fmi2Instantiate: fmuType = %d is invalid: this FMU is a co-simulation FMU "
                 "(fmi2CoSimulation = 1)", (int)type);
    return NULL;
  }
  if (!guid || strcmp(guid, MODEL_GUID) != 0) {
    fmu_report(&probe, fmi2Error, "fmi2Instantiate: fmuGUID = %s is not this FMU's (%s): the modelDescription.xml the host "
               "read belongs to another build", guid ? guid : "(null)", MODEL_GUID);
    return NULL;
  }
  probe.type = type;
  probe.categories = loggingOn ? (1u << MODEL_N_CATEGORIES) - 1 : 0;
  return fmu_core_new(&probe);
}

void fmi2FreeInstance(fmi2Component c) {
  fmu_t *f = (fmu_t *)c;
  if (f) fmu_core_free(f);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
  INSTANCE(c, "fmi2SetDebugLogging");
  return (fmi2Status)fmu_core_logging(f, on, n, cats);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0, fmi2Boolean stopDef,
                               fmi2Real t1) {
  (void)tolDef; (void)tol; /* the tolerance is the model's parameter `tolerance` (co-simulation) or the host's (Model Exchange) */
  INSTANCE(c, "fmi2SetupExperiment");
  GUARD(FMU_B(FMU_INSTANTIATED));
  return (fmi2Status)fmu_core_experiment(f, t0, stopDef, t1);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  INSTANCE(c, "fmi2EnterInitializationMode");
  GUARD(FMU_B(FMU_INSTANTIATED));
  f->state = FMU_INIT;
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  INSTANCE(c, "fmi2ExitInitializationMode");
  GUARD(FMU_B(FMU_INIT));
  fmu_set_time(f, f->t0);
  fmi2Status st = model_exit_initialization(f, f->m);
  if (st > fmi2Warning) return st;
  f->state = f->type == fmi2ModelExchange ? FMU_EVENT : FMU_STEP;
  return st;
}

fmi2Status fmi2Terminate(fmi2Component c) {
  INSTANCE(c, "fmi2Terminate");
  GUARD(RUNNING);
  f->state = FMU_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  INSTANCE(c, "fmi2Reset");
  fmu_core_reset(f);
  return fmi2OK;
}

/* -- variables ------------------------------------------------------------------------------------------ */
#define GETTER(T, name, fn) \
  fmi2Status fmi2Get##name(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) { \
    INSTANCE(c, "fmi2Get" #name); READABLE(); ARRAYS(n, vr, v); return fn(f, f->m, vr, n, v); }
GETTER(fmi2Real, Real, model_get_real)
GETTER(fmi2Integer, Integer, model_get_integer)
GETTER(fmi2Boolean, Boolean, model_get_boolean)
GETTER(fmi2String, String, model_get_string)

/* Model Exchange sets discrete variables in Event Mode only (3.2.3); the model decides which Reals may be
 * set in Continuous-Time Mode (continuous inputs) */
#define SETTER(T, name, fn, mask) \
  fmi2Status fmi2Set##name(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T v[]) { \
    INSTANCE(c, "fmi2Set" #name); ARRAYS(n, vr, v); GUARD(mask); return fn(f, f->m, vr, n, v); }
SETTER(fmi2Real, Real, model_set_real, SETTABLE)
SETTER(fmi2Integer, Integer, model_set_integer, SETTABLE_DISCRETE)
SETTER(fmi2Boolean, Boolean, model_set_boolean, SETTABLE_DISCRETE)
SETTER(fmi2String, String, model_set_string, SETTABLE_DISCRETE)

/* -- co-simulation ---------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real tc, fmi2Real h, fmi2Boolean noSetPrior) {
  (void)noSetPrior;
  INSTANCE(c, "fmi2DoStep");
  ONLY(fmi2CoSimulation);
  GUARD(FMU_B(FMU_STEP));
  double t1;
  if (fmu_core_step_check(f, tc, h, &t1)) return fmi2Error;
  fmi2Status st = model_do_step(f, f->m, tc, h, t1);
  if (st <= fmi2Warning) fmu_set_time(f, t1);
  return st;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
  INSTANCE(c, "fmi2CancelStep");
  return fmu_report(f, fmi2Error, FMU_CANCEL_MESSAGE, FMU_STATE_NAME[f->state]);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                       const fmi2Real v[]) {
  (void)vr; (void)n; (void)order; (void)v;
  INSTANCE(c, "fmi2SetRealInputDerivatives");
  return fmu_report(f, fmi2Error, FMU_INPUT_DERIVATIVES_MESSAGE, FMU_STATE_NAME[f->state]);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                        fmi2Real v[]) {
  (void)vr; (void)n; (void)order; (void)v;
  INSTANCE(c, "fmi2GetRealOutputDerivatives");
  return fmu_report(f, fmi2Error, FMU_OUTPUT_DERIVATIVES_MESSAGE, FMU_STATE_NAME[f->state]);
}

static fmi2Status inquiry(fmu_t *f, const char *call, int kind, const void *value) {
  char msg[512];
  int st = fmu_status_inquiry(msg, sizeof msg, call, f->state, kind, value);
  return fmu_report(f, (fmi2Status)st, "%s", msg);
}
#define INQUIRY(name, type) \
  fmi2Status fmi2##name(fmi2Component c, const fmi2StatusKind k, type *v) { INSTANCE(c, "fmi2" #name); return inquiry(f, f->call, (int)k, v); }
INQUIRY(GetStatus, fmi2Status)
INQUIRY(GetRealStatus, fmi2Real)
INQUIRY(GetIntegerStatus, fmi2Integer)
INQUIRY(GetBooleanStatus, fmi2Boolean)
INQUIRY(GetStringStatus, fmi2String)

/* -- directional derivatives -------------------------------------------------------------------------------- */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference z[], size_t nz,
                                        const fmi2ValueReference u[], size_t nu, const fmi2Real du[], fmi2Real dz[]) {
  INSTANCE(c, "fmi2GetDirectionalDerivative");
#if MODEL_DIRECTIONAL
  if (f->type == fmi2ModelExchange) {
  GUARD(INSPECTABLE);
  if ((nz && (!z || !dz)) || (nu && (!u || !du)))
    return fmu_report(f, fmi2Error, "fmi2GetDirectionalDerivative: nUnknown = %zu, nKnown = %zu but an array of value "
                      "references or values is NULL; nothing was done", nz, nu);
  for (size_t j = 0; j < nu; ++j)
    if (!isfinite(du[j])) {
      char b[40];
      return fmu_report(f, fmi2Error, "fmi2GetDirectionalDerivative: dvKnown[%zu] = %s is invalid: the seed must be finite; "
                        "nothing was done", j, fmu_repr(b, du[j]));
    }
  return model_directional_derivative(f, f->m, z, nz, u, nu, du, dz);
  }
#endif
  /* co-simulation (and an FMU without them): providesDirectionalDerivative is false in <CoSimulation> */
  (void)z; (void)nz; (void)u; (void)nu; (void)du; (void)dz;
  return fmu_report(f, fmi2Error, f->state != FMU_INSTANTIATED
                    ? "fmi2GetDirectionalDerivative: not provided by this FMU (providesDirectionalDerivative is false); nothing was done"
                    : "fmi2GetDirectionalDerivative: not allowed in state Instantiated; and not provided by this FMU "
                      "(providesDirectionalDerivative is false); nothing was done");
}

/* -- Model Exchange ----------------------------------------------------------------------------------------- */
#if MODEL_MODEL_EXCHANGE
#define ME(call, mask) INSTANCE(c, call); ONLY(fmi2ModelExchange); GUARD(mask)

fmi2Status fmi2EnterEventMode(fmi2Component c) {
  ME("fmi2EnterEventMode", ME_STATES);
  f->state = FMU_EVENT;
  return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
  ME("fmi2NewDiscreteStates", FMU_B(FMU_EVENT));
  if (!info) return fmu_report(f, fmi2Error, "fmi2NewDiscreteStates: the fmi2EventInfo argument is NULL; nothing was done");
  memset(info, 0, sizeof *info);
  return model_event_update(f, f->m, info);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
  ME("fmi2EnterContinuousTimeMode", FMU_B(FMU_EVENT));
  f->state = FMU_CONTINUOUS;
  return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior, fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
  (void)noSetPrior;
  ME("fmi2CompletedIntegratorStep", FMU_B(FMU_CONTINUOUS));
  if (!enterEventMode || !terminateSimulation)
    return fmu_report(f, fmi2Error, "fmi2CompletedIntegratorStep: enterEventMode or terminateSimulation is NULL; nothing "
                      "was done");
  *enterEventMode = fmi2False;
  *terminateSimulation = fmi2False;
  return model_completed_step(f, f->m, enterEventMode);
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
  ME("fmi2SetTime", ME_STATES);
  if (!isfinite(time)) {
    char b[40], b2[40];
    return fmu_report(f, fmi2Error, "fmi2SetTime: time = %s is invalid: it must be a finite number of seconds; nothing was "
                      "done (the FMU stays at t = %s s)", fmu_repr(b, time), fmu_repr(b2, f->t));
  }
  fmu_set_time(f, time);
  model_time_changed(f, f->m);
  return fmi2OK;
}

static fmi2Status state_vector(fmu_t *f, const char *call, const void *x, size_t nx) {
  if (nx != MODEL_NX)
    return fmu_report(f, fmi2Error, "%s: nx = %zu is invalid: this FMU has %d continuous states (modelDescription.xml, "
                      "ModelStructure/Derivatives); nothing was done", call, nx, MODEL_NX);
  if (nx && !x) return fmu_report(f, fmi2Error, "%s: nx = %zu but the array is NULL; nothing was done", call, nx);
  return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
  ME("fmi2SetContinuousStates", FMU_B(FMU_CONTINUOUS));
  fmi2Status st = state_vector(f, "fmi2SetContinuousStates", x, nx);
  if (st) return st;
  for (size_t i = 0; i < nx; ++i)
    if (!isfinite(x[i])) {
      char b[40];
      return fmu_report(f, fmi2Error, "fmi2SetContinuousStates: x[%zu] = %s is invalid: the states must be finite; nothing "
                        "was done", i, fmu_repr(b, x[i]));
    }
  return model_set_states(f, f->m, x);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
  ME("fmi2GetContinuousStates", INSPECTABLE);
  fmi2Status st = state_vector(f, "fmi2GetContinuousStates", x, nx);
  if (st) return st;
  model_get_states(f, f->m, x);
  return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
  ME("fmi2GetNominalsOfContinuousStates", ALL_STATES & ~FMU_B(FMU_INIT));
  fmi2Status st = state_vector(f, "fmi2GetNominalsOfContinuousStates", x, nx);
  if (st) return st;
  model_nominals(f, f->m, x);
  return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
  ME("fmi2GetDerivatives", ME_STATES | FMU_B(FMU_TERMINATED));
  fmi2Status st = state_vector(f, "fmi2GetDerivatives", dx, nx);
  if (st) return st;
  return model_derivatives(f, f->m, dx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
  ME("fmi2GetEventIndicators", INSPECTABLE);
  if (nz != MODEL_NZ)
    return fmu_report(f, fmi2Error, "fmi2GetEventIndicators: ni = %zu is invalid: this FMU has %d event indicators "
                      "(numberOfEventIndicators); nothing was done", nz, MODEL_NZ);
  if (nz && !z) return fmu_report(f, fmi2Error, "fmi2GetEventIndicators: ni = %zu but the array is NULL; nothing was done", nz);
  return model_event_indicators(f, f->m, z);
}

#else
#define NO_ME(call) INSTANCE(c, call); return fmu_report(f, fmi2Error, call ": not provided by this FMU (it is a co-simulation FMU " \
  "only: no ModelExchange in its modelDescription.xml); nothing was done")
fmi2Status fmi2EnterEventMode(fmi2Component c) { NO_ME("fmi2EnterEventMode"); }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) { (void)info; NO_ME("fmi2NewDiscreteStates"); }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { NO_ME("fmi2EnterContinuousTimeMode"); }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior, fmi2Boolean *e, fmi2Boolean *t) {
  (void)noSetPrior; (void)e; (void)t; NO_ME("fmi2CompletedIntegratorStep");
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) { (void)time; NO_ME("fmi2SetTime"); }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) { (void)x; (void)nx; NO_ME("fmi2SetContinuousStates"); }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) { (void)x; (void)nx; NO_ME("fmi2GetContinuousStates"); }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
  (void)x; (void)nx; NO_ME("fmi2GetNominalsOfContinuousStates");
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) { (void)dx; (void)nx; NO_ME("fmi2GetDerivatives"); }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) { (void)z; (void)nz; NO_ME("fmi2GetEventIndicators"); }
#endif

/* -- FMU states ------------------------------------------------------------------------------------------ */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
  INSTANCE(c, "fmi2GetFMUstate");
  return (fmi2Status)fmu_core_get_state(f, s);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
  INSTANCE(c, "fmi2SetFMUstate");
  return (fmi2Status)fmu_core_set_state(f, s);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
  INSTANCE(c, "fmi2FreeFMUstate");
  return (fmi2Status)fmu_core_free_state(f, s);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
  INSTANCE(c, "fmi2SerializedFMUstateSize");
  return (fmi2Status)fmu_core_state_size(f, s, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size) {
  INSTANCE(c, "fmi2SerializeFMUstate");
  return (fmi2Status)fmu_core_serialize(f, s, b, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s) {
  INSTANCE(c, "fmi2DeSerializeFMUstate");
  return (fmi2Status)fmu_core_deserialize(f, b, size, s);
}
