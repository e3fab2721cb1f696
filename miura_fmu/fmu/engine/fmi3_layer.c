/*
 * The FMI 3.0 layer: every fmi3 function, over the same model as the FMI 2.0 layer (model.h) and the
 * same core (fmu_core.c: logging, time, the refusal of a call in the wrong state, FMU states).
 *
 * What it adds to the core, for any model:
 * - the FMI 3.0 variables (model_config.h, MODEL3_VARS, generated from the variable table by
 *   miura_fmu.fmu.fmi3_description): an array's value reference names its elements, which are the
 *   model's scalar value references vr .. vr + size - 1; the event indicators (Model Exchange's
 *   <EventIndicator>s) and the independent variable time are the layer's;
 * - fmi3Get/Set{Float64, Int32} over the model's Real and Integer access with nValues checked against
 *   the variables' sizes; the types this FMU has no variables of are refused naming the variable's type;
 * - the state machines of FMI 3.0.2 for Model Exchange (section 3.2: Instantiated, Initialization Mode,
 *   Event Mode, Continuous-Time Mode, Terminated) and co-simulation without Event Mode (section 4.2:
 *   Instantiated, Initialization Mode, Step Mode, Terminated): a call in a state that does not allow it
 *   is fmi3Error with a message, and nothing changes;
 * - directional and adjoint derivatives (the model's, over the arrays' elements);
 * - what the FMU does not provide (clocks, configuration mode, scheduled execution, Event Mode in
 *   co-simulation, output derivatives, per-element dependencies): fmi3Error with a message.
 *
 * No call returns fmi3Fatal.
 */
#ifdef _WIN32
#define __USE_MINGW_ANSI_STDIO 1 /* C99 printf (%zu, two-digit exponents) */
#endif
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h" /* the standard's types and prototypes (FMPy ships them: fmpy/c-code) */
#include "fmu_core.h"

enum { ME = 0, CS = 1 }; /* fmi3ModelExchange, fmi3CoSimulation */

static void emit(const fmu_t *f, int status, const char *category, const char *msg) {
  ((fmi3LogMessageCallback)f->logger)(f->env, (fmi3Status)status, category, msg);
}

/* the host's intermediate update at an internal step's end t: the values there may be read (Intermediate
 * Update Mode, FMI 3.0.2 section 4.2.2); nothing may be set, and the step cannot return early there
 * (canReturnEarlyAfterIntermediateUpdate is false) */
static void update(fmu_t *f, double t) {
  fmi3Boolean early = fmi3False;
  fmi3Float64 early_time = t;
  ((fmi3IntermediateUpdateCallback)f->intermediate_update)(f->env, t, fmi3False, fmi3True, fmi3True, fmi3False, &early,
                                                           &early_time);
}

/* inside the host's intermediate-update callback only getters are allowed */
#define NOT_IN_UPDATE() do { if (f->in_update) REPORT("%s: not allowed in Intermediate Update Mode (inside the "\
  "intermediate-update callback the values can be read, nothing can be set or stepped); nothing was done", f->call); \
  } while (0)

#define INSTANCE(c, name) fmu_t *f = (fmu_t *)(c); if (!f) return fmi3Error; f->call = name
#define GUARD(mask) do { if (fmu_core_refused(f, mask)) return fmi3Error; } while (0)
#define ONLY(want) do { if (f->type != (want)) return (fmi3Status)fmu_report(f, fmi2Error, "%s: not allowed in a %s " \
  "instance: it is a %s function; nothing was done", f->call, f->type == ME ? "Model Exchange" : "co-simulation", \
  (want) == ME ? "Model Exchange" : "co-simulation"); } while (0)
#define REPORT(...) return (fmi3Status)fmu_report(f, fmi2Error, __VA_ARGS__)

const char *fmi3GetVersion(void) { return fmi3Version; }

/* -- instances ----------------------------------------------------------------------------------------- */
static fmi3Instance instantiate(const char *call, int type, fmi3String name, fmi3String token, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback logger) {
  fmu_t probe;
  memset(&probe, 0, sizeof probe);
  probe.version = 3;
  probe.call = call;
  probe.emit = emit;
  probe.logger = (const void *)logger;
  probe.env = env;
  snprintf(probe.name, sizeof probe.name, "%s", name ? name : "");
  if (!token || strcmp(token, MODEL_GUID) != 0) {
    fmu_report(&probe, fmi2Error, "%s: instantiationToken = %s is not this FMU's (%s): the modelDescription.xml the host "
               "read belongs to another build", call, token ? token : "(null)", MODEL_GUID);
    return NULL;
  }
  probe.type = type;
  probe.categories = loggingOn ? (1u << MODEL_N_CATEGORIES) - 1 : 0;
  return fmu_core_new(&probe);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logger) {
  (void)resources; (void)visible; /* the model is compiled in: the FMU needs no resources */
  if (!MODEL_MODEL_EXCHANGE) {
    fmu_t probe = {.version = 3, .emit = emit, .logger = (const void *)logger, .env = env};
    fmu_report(&probe, fmi2Error, "fmi3InstantiateModelExchange: this FMU is a co-simulation FMU only (no <ModelExchange> in "
               "its modelDescription.xml): use fmi3InstantiateCoSimulation");
    return NULL;
  }
  return instantiate("fmi3InstantiateModelExchange", ME, name, token, loggingOn, env, logger);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference required[], size_t nRequired,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback logger,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
  (void)resources; (void)visible; (void)required; (void)nRequired;
  if (eventModeUsed) {
    fmu_t probe = {.version = 3, .emit = emit, .logger = (const void *)logger, .env = env};
    fmu_report(&probe, fmi2Error, "fmi3InstantiateCoSimulation: eventModeUsed = true is invalid: this FMU's co-simulation "
               "has no Event Mode (hasEventMode is false); instantiate with eventModeUsed = false");
    return NULL;
  }
  fmu_t *f = (fmu_t *)instantiate("fmi3InstantiateCoSimulation", CS, name, token, loggingOn, env, logger);
  if (f) {
    f->early_return = earlyReturnAllowed;
    f->intermediate_update = (const void *)intermediateUpdate;
    f->update = update;
  }
  return f;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                               fmi3LogMessageCallback logger, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lock, fmi3UnlockPreemptionCallback unlock) {
  (void)name; (void)token; (void)resources; (void)visible; (void)loggingOn; (void)clockUpdate; (void)lock; (void)unlock;
  fmu_t probe = {.version = 3, .emit = emit, .logger = (const void *)logger, .env = env};
  fmu_report(&probe, fmi2Error, "fmi3InstantiateScheduledExecution: not provided by this FMU (no <ScheduledExecution> in its "
             "modelDescription.xml): use fmi3InstantiateCoSimulation or fmi3InstantiateModelExchange");
  return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
  fmu_t *f = (fmu_t *)c;
  if (f) fmu_core_free(f);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[]) {
  INSTANCE(c, "fmi3SetDebugLogging");
  return (fmi3Status)fmu_core_logging(f, on, n, cats);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean stopDef, fmi3Float64 t1) {
  (void)tolDef; (void)tol; /* the tolerance is the model's parameter `tolerance` (co-simulation) or the host's (Model Exchange) */
  INSTANCE(c, "fmi3EnterInitializationMode");
  NOT_IN_UPDATE();
  GUARD(FMU_B(FMU_INSTANTIATED));
  if (fmu_core_experiment(f, t0, stopDef, t1)) return fmi3Error;
  f->state = FMU_INIT;
  return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
  INSTANCE(c, "fmi3ExitInitializationMode");
  NOT_IN_UPDATE();
  GUARD(FMU_B(FMU_INIT));
  fmu_set_time(f, f->t0);
  fmi2Status st = model_exit_initialization(f, f->m);
  if (st > fmi2Warning) return (fmi3Status)st;
  f->state = f->type == ME ? FMU_EVENT : FMU_STEP;
  return (fmi3Status)st;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
  INSTANCE(c, "fmi3EnterEventMode");
  if (f->type == CS)
    REPORT("fmi3EnterEventMode: not allowed in this co-simulation instance: this FMU's co-simulation has no Event Mode "
           "(hasEventMode is false); nothing was done");
  GUARD(ME_STATES);
  f->state = FMU_EVENT;
  return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
  INSTANCE(c, "fmi3Terminate");
  NOT_IN_UPDATE();
  GUARD(RUNNING);
  f->state = FMU_TERMINATED;
  return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
  INSTANCE(c, "fmi3Reset");
  NOT_IN_UPDATE();
  fmu_core_reset(f);
  return fmi3OK;
}

/* -- variables ------------------------------------------------------------------------------------------ */
/* the FMI 3.0 variable of value reference vr, or NULL */
static const model3_var_t *var3(fmi3ValueReference vr) {
  int lo = 0, hi = MODEL3_N_VARS - 1;
  while (lo <= hi) {
    int mid = (lo + hi) / 2;
    if (MODEL3_VARS[mid].vr == vr) return &MODEL3_VARS[mid];
    if (MODEL3_VARS[mid].vr < vr) lo = mid + 1;
    else hi = mid - 1;
  }
  return NULL;
}

static const char *type3(char t) { return t == 'R' ? "Float64" : t == 'I' ? "Int32" : "?"; }

/* the variables of value references vr[] exist and are of type `want` ('R', 'I', or 0: a type this FMU has none of),
 * and have nValues values in all: 0, or 3 and reported */
static int variables(fmu_t *f, const fmi3ValueReference vr[], size_t n, char want, const char *want_name, size_t nValues,
                     int set) {
  size_t total = 0;
  if (n && !vr) REPORT("%s: nValueReferences = %zu but valueReferences is NULL; nothing was done", f->call, n);
  for (size_t i = 0; i < n; ++i) {
    const model3_var_t *v = var3(vr[i]);
    if (!v)
      REPORT("%s: value reference %u is unknown: this FMU's value references are those of its modelDescription.xml "
             "(ModelVariables); nothing was done", f->call, vr[i]);
    if (v->type != want)
      REPORT("%s: variable `%s` (value reference %u) is of type %s, not %s: use fmi3%s%s; nothing was done", f->call, v->name,
             vr[i], type3(v->type), want_name, set ? "Set" : "Get", type3(v->type));
    if (set && v->kind != 'v')
      REPORT("%s: variable `%s` (value reference %u) is %s: it cannot be set; nothing was done", f->call, v->name, vr[i],
             v->kind == 't'   ? "the independent variable time (the host sets it with fmi3SetTime, or it is the step's)"
             : v->kind == 'z' ? "an event indicator (computed from the state)"
             : v->kind == 'o' ? "an output"
                              : "a derivative of the state (set the state with fmi3SetContinuousStates)");
    total += v->size;
  }
  if (nValues != total)
    REPORT("%s: nValues = %zu is invalid: the %zu value reference(s) name %zu value(s) (an array has as many as its "
           "Dimension); nothing was done", f->call, nValues, n, total);
  return 0;
}

/* the elements' scalar value references of variable v, into out[] (the model's, for a model variable) */
static void elements(const model3_var_t *v, fmi2ValueReference out[]) {
  for (unsigned k = 0; k < v->size; ++k) out[k] = v->first + k;
}

/* `call` (the model's access, over `scalars`, w->size values at v + at) for each requested variable w in turn; the
 * worst status */
#define OVER_ELEMENTS(call) \
  fmi2Status st = fmi2OK, s; \
  size_t at = 0; \
  fmi2ValueReference scalars[MODEL3_MAX_SIZE]; \
  for (size_t i = 0; i < n; ++i) { \
    const model3_var_t *w = var3(vr[i]); \
    elements(w, scalars); \
    s = (call); \
    if (s > st) st = s; \
    at += w->size; \
  } \
  return (fmi3Status)st

static fmi2Status indicators(fmu_t *f, double z[]) {
#if MODEL_MODEL_EXCHANGE
  return model_event_indicators(f, f->m, z);
#else
  (void)f; (void)z;
  return fmi2OK;
#endif
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nValues) {
  INSTANCE(c, "fmi3GetFloat64");
  if (f->state == FMU_INSTANTIATED) REPORT(FMU_READABLE_MESSAGE, f->call);
  if (variables(f, vr, n, 'R', "Float64", nValues, 0)) return fmi3Error;
  if (nValues && !v) REPORT("%s: nValues = %zu but values is NULL; nothing was done", f->call, nValues);
  fmi2Status st = fmi2OK, s;
  size_t at = 0;
  fmi2ValueReference scalars[MODEL3_MAX_SIZE];
  for (size_t i = 0; i < n; ++i) {
    const model3_var_t *w = var3(vr[i]);
    if (w->kind == 't') {
      v[at] = f->t;
    } else if (w->kind == 'z') {
      double z[MODEL_NZ + 1];
      s = indicators(f, z);
      if (s > st) st = s;
      memcpy(v + at, z + w->first, sizeof(double) * w->size);
    } else { /* a model variable: v, o or d */
      elements(w, scalars);
      s = model_get_real(f, f->m, scalars, w->size, v + at);
      if (s > st) st = s;
    }
    at += w->size;
  }
  return (fmi3Status)st;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nValues) {
  INSTANCE(c, "fmi3SetFloat64");
  NOT_IN_UPDATE();
  GUARD(SETTABLE);
  if (variables(f, vr, n, 'R', "Float64", nValues, 1)) return fmi3Error;
  if (nValues && !v) REPORT("%s: nValues = %zu but values is NULL; nothing was done", f->call, nValues);
  OVER_ELEMENTS(model_set_real(f, f->m, scalars, w->size, v + at));
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nValues) {
  INSTANCE(c, "fmi3GetInt32");
  if (f->state == FMU_INSTANTIATED) REPORT(FMU_READABLE_MESSAGE, f->call);
  if (variables(f, vr, n, 'I', "Int32", nValues, 0)) return fmi3Error;
  if (nValues && !v) REPORT("%s: nValues = %zu but values is NULL; nothing was done", f->call, nValues);
  OVER_ELEMENTS(model_get_integer(f, f->m, scalars, w->size, (fmi2Integer *)(v + at)));
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nValues) {
  INSTANCE(c, "fmi3SetInt32");
  NOT_IN_UPDATE();
  GUARD(SETTABLE_DISCRETE);
  if (variables(f, vr, n, 'I', "Int32", nValues, 1)) return fmi3Error;
  if (nValues && !v) REPORT("%s: nValues = %zu but values is NULL; nothing was done", f->call, nValues);
  OVER_ELEMENTS(model_set_integer(f, f->m, scalars, w->size, (const fmi2Integer *)(v + at)));
}

/* the types this FMU has no variables of: every value reference is refused naming its variable's type */
#define NONE_GET(T, name) \
  fmi3Status fmi3Get##name(fmi3Instance c, const fmi3ValueReference vr[], size_t n, T v[], size_t nValues) { \
    INSTANCE(c, "fmi3Get" #name); (void)v; \
    if (f->state == FMU_INSTANTIATED) REPORT(FMU_READABLE_MESSAGE, f->call); \
    return (fmi3Status)variables(f, vr, n, 0, #name, nValues, 0); }
#define NONE_SET(T, name) \
  fmi3Status fmi3Set##name(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const T v[], size_t nValues) { \
    INSTANCE(c, "fmi3Set" #name); (void)v; GUARD(SETTABLE); return (fmi3Status)variables(f, vr, n, 0, #name, nValues, 1); }
#define NONE(T, name) NONE_GET(T, name) NONE_SET(T, name)
NONE(fmi3Float32, Float32)
NONE(fmi3Int8, Int8)
NONE(fmi3UInt8, UInt8)
NONE(fmi3Int16, Int16)
NONE(fmi3UInt16, UInt16)
NONE(fmi3UInt32, UInt32)
NONE(fmi3Int64, Int64)
NONE(fmi3UInt64, UInt64)
NONE(fmi3Boolean, Boolean)
NONE(fmi3String, String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, size_t sizes[], fmi3Binary v[],
                         size_t nValues) {
  INSTANCE(c, "fmi3GetBinary");
  (void)sizes; (void)v;
  if (f->state == FMU_INSTANTIATED) REPORT(FMU_READABLE_MESSAGE, f->call);
  return (fmi3Status)variables(f, vr, n, 0, "Binary", nValues, 0);
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const size_t sizes[], const fmi3Binary v[],
                         size_t nValues) {
  INSTANCE(c, "fmi3SetBinary");
  (void)sizes; (void)v;
  GUARD(SETTABLE);
  return (fmi3Status)variables(f, vr, n, 0, "Binary", nValues, 1);
}

/* -- what this FMU does not provide ------------------------------------------------------------------------ */
#define NOT_PROVIDED(name_, why) INSTANCE(c, name_); REPORT("%s: not provided by this FMU (%s); nothing was done", f->call, why)
#define NO_CLOCKS "it has no clocks"

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Clock v[]) {
  (void)vr; (void)n; (void)v; NOT_PROVIDED("fmi3GetClock", NO_CLOCKS);
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Clock v[]) {
  (void)vr; (void)n; (void)v; NOT_PROVIDED("fmi3SetClock", NO_CLOCKS);
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 iv[],
                                  fmi3IntervalQualifier q[]) {
  (void)vr; (void)n; (void)iv; (void)q; NOT_PROVIDED("fmi3GetIntervalDecimal", NO_CLOCKS);
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 cn[], fmi3UInt64 r[],
                                   fmi3IntervalQualifier q[]) {
  (void)vr; (void)n; (void)cn; (void)r; (void)q; NOT_PROVIDED("fmi3GetIntervalFraction", NO_CLOCKS);
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 s[]) {
  (void)vr; (void)n; (void)s; NOT_PROVIDED("fmi3GetShiftDecimal", NO_CLOCKS);
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 cn[], fmi3UInt64 r[]) {
  (void)vr; (void)n; (void)cn; (void)r; NOT_PROVIDED("fmi3GetShiftFraction", NO_CLOCKS);
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 iv[]) {
  (void)vr; (void)n; (void)iv; NOT_PROVIDED("fmi3SetIntervalDecimal", NO_CLOCKS);
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 cn[],
                                   const fmi3UInt64 r[]) {
  (void)vr; (void)n; (void)cn; (void)r; NOT_PROVIDED("fmi3SetIntervalFraction", NO_CLOCKS);
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 s[]) {
  (void)vr; (void)n; (void)s; NOT_PROVIDED("fmi3SetShiftDecimal", NO_CLOCKS);
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 cn[],
                                const fmi3UInt64 r[]) {
  (void)vr; (void)n; (void)cn; (void)r; NOT_PROVIDED("fmi3SetShiftFraction", NO_CLOCKS);
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { NOT_PROVIDED("fmi3EvaluateDiscreteStates", NO_CLOCKS); }
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t) {
  (void)clock; (void)t; NOT_PROVIDED("fmi3ActivateModelPartition", "it has no scheduled execution");
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
  NOT_PROVIDED("fmi3EnterConfigurationMode", "it has no structural parameters: N is fixed when the FMU is built");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
  NOT_PROVIDED("fmi3ExitConfigurationMode", "it has no structural parameters: N is fixed when the FMU is built");
}
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) {
  (void)vr; (void)n;
  NOT_PROVIDED("fmi3GetNumberOfVariableDependencies", "providesPerElementDependencies is false: the dependencies are in "
               "modelDescription.xml, ModelStructure");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dep, size_t ed[], fmi3ValueReference ind[],
                                       size_t ei[], fmi3DependencyKind kinds[], size_t n) {
  (void)dep; (void)ed; (void)ind; (void)ei; (void)kinds; (void)n;
  NOT_PROVIDED("fmi3GetVariableDependencies", "providesPerElementDependencies is false: the dependencies are in "
               "modelDescription.xml, ModelStructure");
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 orders[],
                                    fmi3Float64 v[], size_t nValues) {
  (void)vr; (void)n; (void)orders; (void)v; (void)nValues;
  NOT_PROVIDED("fmi3GetOutputDerivatives", "maxOutputDerivativeOrder is 0");
}
fmi3Status fmi3EnterStepMode(fmi3Instance c) {
  NOT_PROVIDED("fmi3EnterStepMode", "its co-simulation has no Event Mode (hasEventMode is false): fmi3ExitInitializationMode "
               "enters Step Mode");
}

/* -- co-simulation ---------------------------------------------------------------------------------------- */
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 tc, fmi3Float64 h, fmi3Boolean noSetPrior, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
  (void)noSetPrior;
  INSTANCE(c, "fmi3DoStep");
  NOT_IN_UPDATE();
  ONLY(CS);
  GUARD(FMU_B(FMU_STEP));
  if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
    REPORT("fmi3DoStep: eventHandlingNeeded, terminateSimulation, earlyReturn or lastSuccessfulTime is NULL; nothing was done");
  *eventHandlingNeeded = fmi3False;
  *terminateSimulation = fmi3False;
  *earlyReturn = fmi3False;
  *lastSuccessfulTime = f->t;
  double t1;
  if (fmu_core_step_check(f, tc, h, &t1)) return fmi3Error;
  f->returned_at = NAN;
  fmi2Status st = model_do_step(f, f->m, tc, h, t1);
  if (st <= fmi2Warning) {
    int early = f->early_return && isfinite(f->returned_at) && f->returned_at < t1;
    double t_end = early ? f->returned_at : t1;
    fmu_set_time(f, t_end);
    *lastSuccessfulTime = t_end;
    *earlyReturn = early;
    if (early)
      fmu_note(f, "logEvents", "fmi3DoStep from t = %.9g s returned early at t = %.17g s (an event), before the step's end "
               "%.9g s", tc, t_end, t1);
  }
  return (fmi3Status)st;
}

/* -- Model Exchange ----------------------------------------------------------------------------------------- */
#if MODEL_MODEL_EXCHANGE
#define MEX(call, mask) INSTANCE(c, call); ONLY(ME); GUARD(mask)

static int vector(fmu_t *f, const void *x, size_t n, size_t want, const char *what) {
  if (n != want)
    REPORT("%s: %s = %zu is invalid: this FMU has %zu (modelDescription.xml, ModelStructure); nothing was done", f->call, what,
           n, want);
  if (n && !x) REPORT("%s: %s = %zu but the array is NULL; nothing was done", f->call, what, n);
  return 0;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *needUpdate, fmi3Boolean *terminate,
                                    fmi3Boolean *nominalsChanged, fmi3Boolean *valuesChanged, fmi3Boolean *nextDefined,
                                    fmi3Float64 *next) {
  MEX("fmi3UpdateDiscreteStates", FMU_B(FMU_EVENT));
  if (!needUpdate || !terminate || !nominalsChanged || !valuesChanged || !nextDefined || !next)
    REPORT("fmi3UpdateDiscreteStates: an output argument is NULL; nothing was done");
  fmi2EventInfo info;
  memset(&info, 0, sizeof info);
  fmi2Status st = model_event_update(f, f->m, &info);
  *needUpdate = info.newDiscreteStatesNeeded != 0;
  *terminate = info.terminateSimulation != 0;
  *nominalsChanged = info.nominalsOfContinuousStatesChanged != 0;
  *valuesChanged = info.valuesOfContinuousStatesChanged != 0;
  *nextDefined = info.nextEventTimeDefined != 0;
  *next = info.nextEventTime;
  return (fmi3Status)st;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
  MEX("fmi3EnterContinuousTimeMode", FMU_B(FMU_EVENT));
  f->state = FMU_CONTINUOUS;
  return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetPrior, fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
  (void)noSetPrior;
  MEX("fmi3CompletedIntegratorStep", FMU_B(FMU_CONTINUOUS));
  if (!enterEventMode || !terminateSimulation)
    REPORT("fmi3CompletedIntegratorStep: enterEventMode or terminateSimulation is NULL; nothing was done");
  fmi2Boolean enter = fmi2False;
  fmi2Status st = model_completed_step(f, f->m, &enter);
  *enterEventMode = enter != 0;
  *terminateSimulation = fmi3False;
  return (fmi3Status)st;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
  MEX("fmi3SetTime", ME_STATES);
  if (!isfinite(time)) {
    char b[40], b2[40];
    REPORT("fmi3SetTime: time = %s is invalid: it must be a finite number of seconds; nothing was done (the FMU stays at "
           "t = %s s)", fmu_repr(b, time), fmu_repr(b2, f->t));
  }
  fmu_set_time(f, time);
  model_time_changed(f, f->m);
  return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
  MEX("fmi3SetContinuousStates", FMU_B(FMU_CONTINUOUS));
  if (vector(f, x, nx, MODEL_NX, "nContinuousStates")) return fmi3Error;
  for (size_t i = 0; i < nx; ++i)
    if (!isfinite(x[i])) {
      char b[40];
      REPORT("fmi3SetContinuousStates: continuousStates[%zu] = %s is invalid: the states must be finite; nothing was done", i,
             fmu_repr(b, x[i]));
    }
  return (fmi3Status)model_set_states(f, f->m, x);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
  MEX("fmi3GetContinuousStates", INSPECTABLE);
  if (vector(f, x, nx, MODEL_NX, "nContinuousStates")) return fmi3Error;
  model_get_states(f, f->m, x);
  return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
  MEX("fmi3GetNominalsOfContinuousStates", INSPECTABLE);
  if (vector(f, x, nx, MODEL_NX, "nContinuousStates")) return fmi3Error;
  model_nominals(f, f->m, x);
  return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx) {
  MEX("fmi3GetContinuousStateDerivatives", INSPECTABLE);
  if (vector(f, dx, nx, MODEL_NX, "nContinuousStates")) return fmi3Error;
  return (fmi3Status)model_derivatives(f, f->m, dx);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz) {
  MEX("fmi3GetEventIndicators", INSPECTABLE);
  if (vector(f, z, nz, MODEL_NZ, "nEventIndicators")) return fmi3Error;
  return (fmi3Status)model_event_indicators(f, f->m, z);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
  MEX("fmi3GetNumberOfEventIndicators", ALL_STATES);
  if (!n) REPORT("fmi3GetNumberOfEventIndicators: nEventIndicators is NULL; nothing was done");
  *n = MODEL_NZ;
  return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
  MEX("fmi3GetNumberOfContinuousStates", ALL_STATES);
  if (!n) REPORT("fmi3GetNumberOfContinuousStates: nContinuousStates is NULL; nothing was done");
  *n = MODEL_NX;
  return fmi3OK;
}

#else
#define NO_ME(name_) INSTANCE(c, name_); REPORT("%s: not provided by this FMU (it is a co-simulation FMU only: no ModelExchange " \
  "in its modelDescription.xml); nothing was done", f->call)
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *d, fmi3Boolean *e,
                                    fmi3Boolean *g, fmi3Float64 *h) {
  (void)a; (void)b; (void)d; (void)e; (void)g; (void)h; NO_ME("fmi3UpdateDiscreteStates");
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { NO_ME("fmi3EnterContinuousTimeMode"); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean p, fmi3Boolean *e, fmi3Boolean *t) {
  (void)p; (void)e; (void)t; NO_ME("fmi3CompletedIntegratorStep");
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { (void)t; NO_ME("fmi3SetTime"); }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) { (void)x; (void)n; NO_ME("fmi3SetContinuousStates"); }
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) { (void)x; (void)n; NO_ME("fmi3GetContinuousStates"); }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
  (void)x; (void)n; NO_ME("fmi3GetNominalsOfContinuousStates");
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 x[], size_t n) {
  (void)x; (void)n; NO_ME("fmi3GetContinuousStateDerivatives");
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) { (void)z; (void)n; NO_ME("fmi3GetEventIndicators"); }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { (void)n; NO_ME("fmi3GetNumberOfEventIndicators"); }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { (void)n; NO_ME("fmi3GetNumberOfContinuousStates"); }
#endif

/* -- directional and adjoint derivatives -------------------------------------------------------------------- */
/* the scalar value references of vr[] (n FMI 3.0 variables, `count` elements in all) into out[], or 3 and reported */
static int expand(fmu_t *f, const fmi3ValueReference vr[], size_t n, size_t count, const char *what, const char *nwhat,
                  fmi2ValueReference *out) {
  size_t at = 0;
  if (n && !vr) REPORT("%s: %s = %zu but the array is NULL; nothing was done", f->call, what, n);
  for (size_t i = 0; i < n; ++i) {
    const model3_var_t *v = var3(vr[i]);
    if (!v || v->type != 'R' || v->kind == 't' || v->kind == 'z')
      REPORT("%s: %s[%zu] = %u is not a Float64 variable of the model (%s): directional and adjoint derivatives are those of "
             "the state derivatives and the Float64 outputs with respect to the states and the inputs; nothing was done",
             f->call, what, i, vr[i], v ? v->name : "no such variable");
    if (at + v->size > count)
      REPORT("%s: %s = %zu is invalid: the %s name more elements; nothing was done", f->call, nwhat, count, what);
    for (unsigned k = 0; k < v->size; ++k) out[at++] = v->first + k;
  }
  if (at != count)
    REPORT("%s: %s = %zu is invalid: the %s name %zu element(s) (an array has as many as its Dimension); nothing was done",
           f->call, nwhat, count, what, at);
  return 0;
}

static int derivative_args(fmu_t *f, const fmi3ValueReference z[], size_t nz, const fmi3ValueReference u[], size_t nu,
                           size_t nrows, size_t ncols, fmi2ValueReference *rows, fmi2ValueReference *cols) {
  if (f->type != ME)
    REPORT("%s: not provided in co-simulation (providesDirectionalDerivatives and providesAdjointDerivatives are false in "
           "<CoSimulation>; they are provided in Model Exchange); nothing was done", f->call);
  GUARD(INSPECTABLE);
  if (expand(f, z, nz, nrows, "unknowns", "the unknowns' element count", rows)) return 3;
  return expand(f, u, nu, ncols, "knowns", "the knowns' element count", cols);
}

static fmi3Status derivative(fmu_t *f, const fmi3ValueReference z[], size_t nz, const fmi3ValueReference u[], size_t nu,
                             const fmi3Float64 seed[], size_t nSeed, fmi3Float64 out[], size_t nOut, int adjoint) {
#if MODEL_DIRECTIONAL
  size_t nrows = adjoint ? nSeed : nOut, ncols = adjoint ? nOut : nSeed;
  if ((nSeed && !seed) || (nOut && !out))
    REPORT("%s: nSeed = %zu, nSensitivity = %zu but seed or sensitivity is NULL; nothing was done", f->call, nSeed, nOut);
  for (size_t j = 0; j < nSeed; ++j)
    if (!isfinite(seed[j])) {
      char b[40];
      REPORT("%s: seed[%zu] = %s is invalid: the seed must be finite; nothing was done", f->call, j, fmu_repr(b, seed[j]));
    }
  fmi2ValueReference *rows = (fmi2ValueReference *)fmu_alloc(f, sizeof(fmi2ValueReference) * (nrows + ncols + 1));
  if (!rows) REPORT("%s: out of memory", f->call);
  fmi2ValueReference *cols = rows + nrows;
  fmi2Status st = derivative_args(f, z, nz, u, nu, nrows, ncols, rows, cols) ? fmi2Error : fmi2OK;
  if (!st && !adjoint) {
    st = model_directional_derivative(f, f->m, rows, nrows, cols, ncols, seed, out);
  } else if (!st) {
    st = model_adjoint_derivative(f, f->m, rows, nrows, cols, ncols, seed, out);
  }
  fmu_release(f, rows);
  return (fmi3Status)st;
#else
  (void)z; (void)nz; (void)u; (void)nu; (void)seed; (void)nSeed; (void)out; (void)nOut; (void)adjoint;
  REPORT("%s: not provided by this FMU; nothing was done", f->call);
#endif
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference z[], size_t nz, const fmi3ValueReference u[],
                                        size_t nu, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sens[], size_t nSens) {
  INSTANCE(c, "fmi3GetDirectionalDerivative");
  return derivative(f, z, nz, u, nu, seed, nSeed, sens, nSens, 0);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference z[], size_t nz, const fmi3ValueReference u[],
                                    size_t nu, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sens[], size_t nSens) {
  INSTANCE(c, "fmi3GetAdjointDerivative");
  return derivative(f, z, nz, u, nu, seed, nSeed, sens, nSens, 1);
}

/* -- FMU states ------------------------------------------------------------------------------------------ */
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *s) {
  INSTANCE(c, "fmi3GetFMUState");
  NOT_IN_UPDATE();
  return (fmi3Status)fmu_core_get_state(f, s);
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState s) {
  INSTANCE(c, "fmi3SetFMUState");
  NOT_IN_UPDATE();
  return (fmi3Status)fmu_core_set_state(f, s);
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *s) {
  INSTANCE(c, "fmi3FreeFMUState");
  NOT_IN_UPDATE();
  return (fmi3Status)fmu_core_free_state(f, s);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState s, size_t *size) {
  INSTANCE(c, "fmi3SerializedFMUStateSize");
  return (fmi3Status)fmu_core_state_size(f, s, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState s, fmi3Byte b[], size_t size) {
  INSTANCE(c, "fmi3SerializeFMUState");
  return (fmi3Status)fmu_core_serialize(f, s, (char *)b, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte b[], size_t size, fmi3FMUState *s) {
  INSTANCE(c, "fmi3DeserializeFMUState");
  NOT_IN_UPDATE();
  return (fmi3Status)fmu_core_deserialize(f, (const char *)b, size, s);
}
