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

#include "fmi2_common.h"
#include "model.h"

#define STATE_MAGIC MODEL_STATE_MAGIC /* 8 characters: the model's serialized states */
#define ALL_STATES (FMU_B(FMU_INSTANTIATED) | FMU_B(FMU_INIT) | FMU_B(FMU_STEP) | FMU_B(FMU_TERMINATED) | \
                    FMU_B(FMU_EVENT) | FMU_B(FMU_CONTINUOUS))
#define RUNNING (FMU_B(FMU_STEP) | FMU_B(FMU_EVENT) | FMU_B(FMU_CONTINUOUS))
#define INSPECTABLE (ALL_STATES & ~FMU_B(FMU_INSTANTIATED))
#define SETTABLE (FMU_B(FMU_INSTANTIATED) | FMU_B(FMU_INIT) | RUNNING)
#define SETTABLE_DISCRETE (FMU_B(FMU_INSTANTIATED) | FMU_B(FMU_INIT) | FMU_B(FMU_STEP) | FMU_B(FMU_EVENT))
#define ME_STATES (FMU_B(FMU_EVENT) | FMU_B(FMU_CONTINUOUS))

/* what the layer saves with an FMU state beside the model's snapshot: time and the FMI state */
typedef struct {
  double t, t0, t_stop;
  int32_t fmi_state, type;
} layer_state_t;
#define MODEL_BYTES model_snapshot_bytes()
#define SNAPSHOT_BYTES (model_snapshot_bytes() + sizeof(layer_state_t))

struct fmu {
  fmi2CallbackFunctions cb;
  char name[256];
  fmi2Type type;
  int state;
  unsigned categories; /* the LogCategories switched on (bit i: category i of MODEL_CATEGORY_NAMES) */
  int quiet;           /* the master switched the error messages off */
  double t, t0, t_stop, t_tol, snap_lo, snap_hi;
  fmu_handle_t *states;
  model_t *m;
};

/* -- services to the model ---------------------------------------------------------------------------- */
static int category_index(const char *name) {
  for (int i = 0; i < MODEL_N_CATEGORIES; ++i)
    if (!strcmp(MODEL_CATEGORY_NAMES[i], name)) return i;
  return -1;
}

static void say(const fmu_t *f, fmi2Status status, const char *category, const char *fmt, va_list ap) {
  char raw[2048], msg[2048];
  vsnprintf(raw, sizeof raw, fmt, ap);
  fmu_no_percent(msg, sizeof msg, raw);
  if (f->cb.logger) f->cb.logger(f->cb.componentEnvironment, f->name, status, category, msg);
}

fmi2Status fmu_report(const fmu_t *f, fmi2Status status, const char *fmt, ...) {
  if (!f || f->quiet) return status;
  va_list ap;
  va_start(ap, fmt);
  say(f, status, status == fmi2Discard ? "logStatusDiscard" : status == fmi2Warning ? "logStatusWarning" : "logStatusError",
      fmt, ap);
  va_end(ap);
  return status;
}

int fmu_logs(const fmu_t *f, const char *category) {
  int i = category_index(category);
  return i >= 0 && (f->categories & (1u << i));
}

void fmu_note(const fmu_t *f, const char *category, const char *fmt, ...) {
  if (!fmu_logs(f, category)) return;
  va_list ap;
  va_start(ap, fmt);
  say(f, fmi2OK, category, fmt, ap);
  va_end(ap);
}

void *fmu_alloc(const fmu_t *f, size_t n) {
  void *p = f && f->cb.allocateMemory ? f->cb.allocateMemory(1, n) : calloc(1, n);
  if (p) memset(p, 0, n);
  return p;
}

void fmu_release(const fmu_t *f, void *p) {
  if (!p) return;
  if (f && f->cb.allocateMemory && f->cb.freeMemory) f->cb.freeMemory(p);
  else free(p);
}

fmi2Type fmu_type(const fmu_t *f) { return f->type; }
int fmu_state(const fmu_t *f) { return f->state; }
double fmu_time(const fmu_t *f) { return f->t; }
double fmu_stop_time(const fmu_t *f) { return f->t_stop; }

/* -- time ------------------------------------------------------------------------------------------------ */
static void set_time(fmu_t *f, double t) {
  f->t = t;
  f->t_tol = 1e-9 * fmax(1.0, fabs(t));
}

static void set_stop(fmu_t *f, double t_stop) {
  f->t_stop = t_stop;
  double tol = isfinite(t_stop) ? 1e-9 * fmax(1.0, fabs(t_stop)) : 0.0;
  f->snap_lo = t_stop - tol;
  f->snap_hi = t_stop + tol;
}

/* -- the state machines ------------------------------------------------------------------------------ */
/* the states of the instance's interface type */
#define CS_STATES (FMU_B(FMU_INSTANTIATED) | FMU_B(FMU_INIT) | FMU_B(FMU_STEP) | FMU_B(FMU_TERMINATED))
#define ME_ALL (FMU_B(FMU_INSTANTIATED) | FMU_B(FMU_INIT) | FMU_B(FMU_EVENT) | FMU_B(FMU_CONTINUOUS) | FMU_B(FMU_TERMINATED))

static int refused(fmu_t *f, const char *call, int mask) {
  char msg[1024];
  mask &= f->type == fmi2ModelExchange ? ME_ALL : CS_STATES;
  if (!fmu_refusal(msg, sizeof msg, call, f->state, mask)) return 0;
  fmu_report(f, fmi2Error, "%s", msg);
  return 1;
}

#define INSTANCE(c) fmu_t *f = (fmu_t *)(c); if (!f) return fmi2Error
#define GUARD(call, mask) do { if (refused(f, call, mask)) return fmi2Error; } while (0)
#define ARRAYS(call, n, vr, v) do { if ((n) && (!(vr) || !(v))) return fmu_report(f, fmi2Error, FMU_ARRAYS_MESSAGE, call, \
  (size_t)(n)); } while (0)
#define READABLE(call) do { if (f->state == FMU_INSTANTIATED) return fmu_report(f, fmi2Error, FMU_READABLE_MESSAGE, call); \
  } while (0)
/* an interface type's own call in an instance of the other type */
#define ONLY(call, want) do { if (f->type != (want)) return fmu_report(f, fmi2Error, "%s: not allowed in a %s instance: it " \
  "is a %s function (fmi2Instantiate's fmuType); nothing was done", call, f->type == fmi2ModelExchange ? "Model Exchange" : \
  "co-simulation", (want) == fmi2ModelExchange ? "Model Exchange" : "co-simulation"); } while (0)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
  (void)resources; (void)visible; /* the model is compiled in: the FMU needs no resources */
  fmu_t probe;
  memset(&probe, 0, sizeof probe);
  if (cb) probe.cb = *cb;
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
  fmu_t *f = (fmu_t *)fmu_alloc(&probe, sizeof(fmu_t));
  if (!f) {
    fmu_report(&probe, fmi2Error, "fmi2Instantiate: out of memory");
    return NULL;
  }
  *f = probe;
  f->type = type;
  f->state = FMU_INSTANTIATED;
  f->categories = loggingOn ? (1u << MODEL_N_CATEGORIES) - 1 : 0;
  set_time(f, 0.0);
  set_stop(f, INFINITY);
  f->m = model_new(f);
  if (!f->m) {
    fmu_report(&probe, fmi2Error, "fmi2Instantiate: the model's start state cannot be evaluated, or memory ran out; no "
               "instance was made");
    fmu_release(&probe, f);
    return NULL;
  }
  return f;
}

static void free_states(fmu_t *f) {
  for (fmu_handle_t *h = f->states, *next; h; h = next) {
    next = h->next;
    fmu_release(f, h->data);
    fmu_release(f, h);
  }
  f->states = NULL;
}

void fmi2FreeInstance(fmi2Component c) {
  fmu_t *f = (fmu_t *)c;
  if (!f) return;
  free_states(f);
  model_free(f, f->m);
  fmu_t owner;
  owner.cb = f->cb;
  fmu_release(&owner, f);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
  INSTANCE(c);
  if (n && !cats) return fmu_report(f, fmi2Error, "fmi2SetDebugLogging: nCategories = %zu but categories is NULL; nothing was done", n);
  unsigned mask = 0;
  int errors = n == 0;
  for (size_t i = 0; i < n; ++i) {
    int k = cats[i] ? category_index(cats[i]) : -1;
    if (k < 0)
      return fmu_report(f, fmi2Error, "fmi2SetDebugLogging: category %s is not one of this FMU's LogCategories (%s); nothing "
                        "was done", cats[i] ? cats[i] : "(null)", MODEL_LOG_CATEGORIES);
    mask |= 1u << k;
    if (!strcmp(cats[i], "logStatusError") || !strcmp(cats[i], "logAll")) errors = 1;
  }
  if (n == 0) mask = (1u << MODEL_N_CATEGORIES) - 1;
  int all = category_index("logAll");
  if (all >= 0 && (mask & (1u << all))) mask = (1u << MODEL_N_CATEGORIES) - 1;
  unsigned before = f->categories;
  f->categories = on ? (f->categories | mask) : (f->categories & ~mask);
  if (errors) f->quiet = !on;
  if (f->categories != before) model_logging_changed(f, f->m);
  return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0, fmi2Boolean stopDef,
                               fmi2Real t1) {
  (void)tolDef; (void)tol; /* the tolerance is the model's parameter `tolerance` (co-simulation) or the host's (Model Exchange) */
  INSTANCE(c);
  GUARD("fmi2SetupExperiment", FMU_B(FMU_INSTANTIATED));
  char b[40];
  if (!isfinite(t0))
    return fmu_report(f, fmi2Error, "fmi2SetupExperiment: startTime = %s is invalid: it must be a finite number of seconds; "
                      "nothing was done", fmu_repr(b, t0));
  double t_stop = stopDef ? t1 : INFINITY;
  if (!(t_stop > t0)) t_stop = INFINITY; /* NaN, or not after the start: no limit (the master's own business) */
  f->t0 = t0;
  set_time(f, t0);
  set_stop(f, t_stop);
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  INSTANCE(c);
  GUARD("fmi2EnterInitializationMode", FMU_B(FMU_INSTANTIATED));
  f->state = FMU_INIT;
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  INSTANCE(c);
  GUARD("fmi2ExitInitializationMode", FMU_B(FMU_INIT));
  set_time(f, f->t0);
  fmi2Status st = model_exit_initialization(f, f->m);
  if (st > fmi2Warning) return st;
  f->state = f->type == fmi2ModelExchange ? FMU_EVENT : FMU_STEP;
  return st;
}

fmi2Status fmi2Terminate(fmi2Component c) {
  INSTANCE(c);
  GUARD("fmi2Terminate", RUNNING);
  f->state = FMU_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  INSTANCE(c);
  f->state = FMU_INSTANTIATED;
  f->t0 = 0.0;
  set_time(f, 0.0);
  set_stop(f, INFINITY);
  model_reset(f, f->m); /* the start values, as a new instance (the FMU states stay live) */
  return fmi2OK;
}

/* -- variables ------------------------------------------------------------------------------------------ */
#define GETTER(T, name, fn) \
  fmi2Status fmi2Get##name(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) { \
    INSTANCE(c); READABLE("fmi2Get" #name); ARRAYS("fmi2Get" #name, n, vr, v); return fn(f, f->m, vr, n, v); }
GETTER(fmi2Real, Real, model_get_real)
GETTER(fmi2Integer, Integer, model_get_integer)
GETTER(fmi2Boolean, Boolean, model_get_boolean)
GETTER(fmi2String, String, model_get_string)

/* Model Exchange sets discrete variables in Event Mode only (3.2.3); the model decides which Reals may be
 * set in Continuous-Time Mode (continuous inputs) */
#define SETTER(T, name, fn, mask) \
  fmi2Status fmi2Set##name(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T v[]) { \
    INSTANCE(c); ARRAYS("fmi2Set" #name, n, vr, v); GUARD("fmi2Set" #name, mask); return fn(f, f->m, vr, n, v); }
SETTER(fmi2Real, Real, model_set_real, SETTABLE)
SETTER(fmi2Integer, Integer, model_set_integer, SETTABLE_DISCRETE)
SETTER(fmi2Boolean, Boolean, model_set_boolean, SETTABLE_DISCRETE)
SETTER(fmi2String, String, model_set_string, SETTABLE_DISCRETE)

/* -- co-simulation ---------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real tc, fmi2Real h, fmi2Boolean noSetPrior) {
  (void)noSetPrior;
  INSTANCE(c);
  double t = f->t;
  if (!(f->state == FMU_STEP && h > 0.0 && h < INFINITY && fabs(tc - t) <= f->t_tol)) { /* say what is wrong */
    char b[40], b2[40];
    ONLY("fmi2DoStep", fmi2CoSimulation);
    GUARD("fmi2DoStep", FMU_B(FMU_STEP));
    if (!(isfinite(h) && h > 0.0))
      return fmu_report(f, fmi2Error, "fmi2DoStep: communicationStepSize = %s is invalid: FMI 2.0 requires a finite number of "
                        "seconds > 0; nothing was done (the FMU stays at t = %s s)", fmu_repr(b, h), fmu_repr(b2, t));
    return fmu_report(f, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %s s does not match the FMU's time t = %s s "
                      "(the end of the last step, or the time of a state set with fmi2SetFMUstate): the FMU cannot jump in "
                      "time; call fmi2DoStep from the FMU's time (to 1e-9 relative), or restore an FMU state; nothing was "
                      "done", fmu_repr(b, tc), fmu_repr(b2, t));
  }
  double t1 = tc + h;
  if (f->snap_lo <= t1 && t1 <= f->snap_hi && t < f->t_stop) t1 = f->t_stop; /* the last step ends at stopTime */
  fmi2Status st = model_do_step(f, f->m, tc, h, t1);
  if (st <= fmi2Warning) set_time(f, t1);
  return st;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
  INSTANCE(c);
  return fmu_report(f, fmi2Error, FMU_CANCEL_MESSAGE, FMU_STATE_NAME[f->state]);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                       const fmi2Real v[]) {
  (void)vr; (void)n; (void)order; (void)v;
  INSTANCE(c);
  return fmu_report(f, fmi2Error, FMU_INPUT_DERIVATIVES_MESSAGE, FMU_STATE_NAME[f->state]);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                        fmi2Real v[]) {
  (void)vr; (void)n; (void)order; (void)v;
  INSTANCE(c);
  return fmu_report(f, fmi2Error, FMU_OUTPUT_DERIVATIVES_MESSAGE, FMU_STATE_NAME[f->state]);
}

static fmi2Status inquiry(fmu_t *f, const char *call, int kind, const void *value) {
  char msg[512];
  int st = fmu_status_inquiry(msg, sizeof msg, call, f->state, kind, value);
  return fmu_report(f, (fmi2Status)st, "%s", msg);
}
#define INQUIRY(name, type) \
  fmi2Status fmi2##name(fmi2Component c, const fmi2StatusKind k, type *v) { INSTANCE(c); return inquiry(f, "fmi2" #name, (int)k, v); }
INQUIRY(GetStatus, fmi2Status)
INQUIRY(GetRealStatus, fmi2Real)
INQUIRY(GetIntegerStatus, fmi2Integer)
INQUIRY(GetBooleanStatus, fmi2Boolean)
INQUIRY(GetStringStatus, fmi2String)

/* -- directional derivatives -------------------------------------------------------------------------------- */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference z[], size_t nz,
                                        const fmi2ValueReference u[], size_t nu, const fmi2Real du[], fmi2Real dz[]) {
  INSTANCE(c);
#if MODEL_DIRECTIONAL
  if (f->type == fmi2ModelExchange) {
  GUARD("fmi2GetDirectionalDerivative", INSPECTABLE);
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
#define ME(call, mask) INSTANCE(c); ONLY(call, fmi2ModelExchange); GUARD(call, mask)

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
  set_time(f, time);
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
#define NO_ME(call) INSTANCE(c); return fmu_report(f, fmi2Error, call ": not provided by this FMU (it is a co-simulation FMU " \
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
#define LIVE(call, s) fmu_handle_t *h_ = fmu_find(f->states, s); \
  if (!h_) return fmu_report(f, fmi2Error, FMU_LIVE_MESSAGE, call, (const void *)(s))

static void save(fmu_t *f, void *buf) {
  model_save(f, f->m, buf);
  layer_state_t ls = {f->t, f->t0, f->t_stop, f->state, (int32_t)f->type};
  memcpy((char *)buf + MODEL_BYTES, &ls, sizeof ls);
}

static fmu_handle_t *new_handle(fmu_t *f) {
  fmu_handle_t *h = (fmu_handle_t *)fmu_alloc(f, sizeof(fmu_handle_t));
  void *data = h ? fmu_alloc(f, SNAPSHOT_BYTES) : NULL;
  if (!data) {
    fmu_release(f, h);
    return NULL;
  }
  h->data = data;
  h->id = fmu_next_id();
  h->next = f->states;
  f->states = h;
  return h;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
  INSTANCE(c);
  if (!s) return fmu_report(f, fmi2Error, "fmi2GetFMUstate: the FMUstate argument is NULL: pass the address of an fmi2FMUstate");
  fmu_handle_t *h = NULL;
  if (*s) {
    h = fmu_find(f->states, *s);
    if (!h) return fmu_report(f, fmi2Error, "fmi2GetFMUstate: *FMUstate = %p is neither NULL nor a live FMU state of this "
                              "instance (to update a state in place pass one of its own); nothing was done", *s);
  } else if (!(h = new_handle(f))) {
    return fmu_report(f, fmi2Error, "fmi2GetFMUstate: out of memory");
  }
  save(f, h->data);
  h->fmi_state = f->state;
  *s = (fmi2FMUstate)h->id;
  return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
  INSTANCE(c);
  LIVE("fmi2SetFMUstate", s);
  layer_state_t ls;
  memcpy(&ls, (const char *)h_->data + MODEL_BYTES, sizeof ls);
  if (ls.type != (int32_t)f->type)
    return fmu_report(f, fmi2Error, "fmi2SetFMUstate: the state was saved by a %s instance and this is a %s instance; "
                      "nothing was done", ls.type == fmi2ModelExchange ? "Model Exchange" : "co-simulation",
                      f->type == fmi2ModelExchange ? "Model Exchange" : "co-simulation");
  f->state = ls.fmi_state;
  f->t0 = ls.t0;
  set_time(f, ls.t);
  set_stop(f, ls.t_stop);
  model_restore(f, f->m, h_->data);
  return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
  INSTANCE(c);
  if (!s) return fmu_report(f, fmi2Error, "fmi2FreeFMUstate: the FMUstate argument is NULL: pass the address of an fmi2FMUstate");
  if (!*s) return fmi2OK; /* a NULL state: the call is ignored (FMI 2.0.4, 2.1.8) */
  LIVE("fmi2FreeFMUstate", *s);
  fmu_unlink(&f->states, h_);
  fmu_release(f, h_->data);
  fmu_release(f, h_);
  *s = NULL;
  return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
  INSTANCE(c);
  LIVE("fmi2SerializedFMUstateSize", s);
  if (!size) return fmu_report(f, fmi2Error, "fmi2SerializedFMUstateSize: the size argument is NULL");
  *size = FMU_HEADER + SNAPSHOT_BYTES;
  return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size) {
  INSTANCE(c);
  LIVE("fmi2SerializeFMUstate", s);
  if (!b || size < FMU_HEADER + SNAPSHOT_BYTES)
    return fmu_report(f, fmi2Error, "fmi2SerializeFMUstate: the buffer of %zu bytes is too small: this state takes %zu bytes "
                      "(fmi2SerializedFMUstateSize); nothing was written", b ? size : (size_t)0,
                      (size_t)(FMU_HEADER + SNAPSHOT_BYTES));
  memcpy(b + FMU_HEADER, h_->data, SNAPSHOT_BYTES);
  fmu_seal(b, STATE_MAGIC, MODEL_GUID, (uint32_t)h_->fmi_state, SNAPSHOT_BYTES);
  return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s) {
  INSTANCE(c);
  if (!s) return fmu_report(f, fmi2Error, "fmi2DeSerializeFMUstate: the FMUstate argument is NULL: pass the address of an "
                            "fmi2FMUstate");
  char msg[512];
  uint32_t fs;
  size_t n;
  if (fmu_unseal(b, size, STATE_MAGIC, MODEL_GUID, SNAPSHOT_BYTES, MODEL_MODEL_EXCHANGE ? FMU_LAST_STATE : FMU_TERMINATED, &fs,
                 &n, msg, sizeof msg))
    return fmu_report(f, fmi2Error, "%s", msg);
  layer_state_t ls;
  memcpy(&ls, b + FMU_HEADER + MODEL_BYTES, sizeof ls);
  if ((uint32_t)ls.fmi_state != fs || !model_snapshot_valid(b + FMU_HEADER) ||
      !(ls.type == fmi2CoSimulation || (MODEL_MODEL_EXCHANGE && ls.type == fmi2ModelExchange)))
    return fmu_report(f, fmi2Error, "fmi2DeSerializeFMUstate: the state's bytes are corrupted (checksum mismatch); nothing was done");
  fmu_handle_t *h = new_handle(f);
  if (!h) return fmu_report(f, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
  memcpy(h->data, b + FMU_HEADER, SNAPSHOT_BYTES);
  h->fmi_state = (int)fs;
  *s = (fmi2FMUstate)h->id;
  return fmi2OK;
}
