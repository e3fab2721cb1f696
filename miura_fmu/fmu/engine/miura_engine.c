/*
 * The Miura tube's FMU engine: FMI 2.0 co-simulation over the compiled model (miura_solvers.c).
 *
 * What it does, per instance (FMI 2.0.4 section 4.2.4 for the state machine; docs/fmu.md for the rules):
 *
 * - the value table R, indexed by value reference: the model's outputs y (R[0 .. NY)), its derived
 *   outputs d (R[NY .. NY+ND)), then the parameters, the inputs and the solver's Real settings; the
 *   Integers (fold_through, solver_method, max_steps) follow the Reals in value reference. Outputs are
 *   evaluated when read, in three levels: 1 kinematics (theta, omega, x[i], y[i]), 2 every model output,
 *   3 the derived outputs (energy accounts and balance, displacements against the start reference r);
 * - get/set by value reference with the checks and messages of docs/fmu.md: unknown value references,
 *   wrong types, outputs, fixed parameters after initialization, non-finite values, a parameter outside
 *   the range its modelDescription declares (min/max, with the rule in words), the rules between
 *   parameters (gamma_A < gamma_B; |theta_init| below contact_angle when contact is on);
 * - the state machine: a call made in a state the table does not allow is fmi2Error with a message that
 *   names the state, where the call is allowed and what to do, and nothing changes;
 * - continuous stepping (miura_cosim_step): without a change since the last step the adaptive methods go
 *   on from their lead point and may step past the communication point, up to stopTime; after a change
 *   (an input or a tunable value) the step restarts at the communication point and stops there;
 * - events: fold-through (|theta_i| passing pi/2) and snap-through (theta_i crossing 0) of each half-cell
 *   are logged under the category logEvents when it is on (the model library's monitors);
 * - the FMU state: everything needed to go on bit for bit (the value table, x, p, u, r, the options and
 *   the integrator's carry); handles are serial numbers registered per instance (a freed, foreign or
 *   made-up pointer is refused, never dereferenced); serialized bytes carry a magic, the build's GUID,
 *   the co-simulation state, the length and an FNV-1a checksum, and are refused when any does not match.
 *
 * Every refusal is fmi2Error with a message that names the call (logged whatever loggingOn is, until the
 * master switches errors off with fmi2SetDebugLogging); no call returns fmi2Fatal.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "miura_engine.h"
#include "mfe_model.h" /* generated: the variable table, the start values, the rules */

/* the model library (miura_solvers.c and the generated functions), linked into the same binary */
void *miura_new(void);
void miura_free(void *ws);
void miura_reset(void *ws);
int miura_carry_get(void *ws, double *buf);
int miura_carry_set(void *ws, const double *buf);
int miura_cosim_bind(void *ws, int method, double *x, const double *p, const double *u, const double *opts, double *y);
int miura_cosim_step(void *ws, double t, double t_target, double t_stop, int restart);
int miura_cosim_outputs(void *ws);
int miura_cosim_kinematics(void *ws);
int miura_start(void *ws, const double *s, const double *p, double *x);
int miura_reference(void *ws, const double *x, const double *p, double *r);
int miura_derived(void *ws, int n, const double *X, const double *p, const double *r, double *D);

enum { S_INSTANTIATED = 1, S_INIT = 2, S_STEP = 3, S_TERMINATED = 4 };
static const char *const STATE_NAME[] = {"?", "Instantiated", "Initialization Mode", "stepComplete", "Terminated"};
static const char *const STATE_LONG[] = {"?", "Instantiated (after fmi2Instantiate or fmi2Reset)", "Initialization Mode",
                                         "slaveInitialized (stepping)", "Terminated"};
enum { L_KIN = 1, L_OUT = 2, L_DER = 3, L_TOP = 3 };
#define B(s) (1 << (s))
#define SETTABLE (B(S_INSTANTIATED) | B(S_INIT) | B(S_STEP))
#define HALF_PI 1.5707963267948966

/* what the FMU state holds: everything needed to go on exactly. The serialized payload is this struct;
 * it opens with the sizes of carry and x, so a reader finds the work counts (the carry's leading fields)
 * and the state without knowing the rest (miura_fmu.fmu.state_bytes) */
typedef struct {
  uint32_t n_carry, n_x;
  double carry[MFE_NCARRY];
  double x[MFE_NX];
  double t, t0, t_stop, theta_init;
  double R[MFE_N_REAL];
  double p[MFE_NP + 1], u[MFE_NU + 1], r[MFE_NR], opts[MFE_NOPT];
  int32_t fmi_state, changed, method, pad;
} snapshot_t;

typedef struct handle_t {
  struct handle_t *next;
  uintptr_t id; /* what the master holds as its fmi2FMUstate: a serial number, never reused */
  snapshot_t snap;
} handle_t;

typedef struct {
  fmi2CallbackFunctions cb;
  char name[256];
  unsigned categories; /* the LogCategories switched on (bit i: category i of MFE_CATEGORY_NAMES) */
  int quiet;           /* the master switched the error messages off */
  void *ws;
  snapshot_t s;        /* the live values (s.carry is used only when saving) */
  int fresh;           /* the lazy outputs are current up to this level */
  double t_tol, snap_lo, snap_hi;
  double events[2 * MFE_NDOF]; /* fold and snap counts at the last look (logEvents) */
  handle_t *states;
} eng_t;

/* -- messages ----------------------------------------------------------------------------------- */
/* the shortest decimal that reads back as v (Python's repr): 0.02, 1e-14, 86.4, inf, nan */
static const char *repr(char *buf, double v) {
  if (isnan(v)) return "nan";
  if (isinf(v)) return v > 0 ? "inf" : "-inf";
  for (int prec = 1; prec <= 17; ++prec) {
    snprintf(buf, 32, "%.*g", prec, v);
    if (strtod(buf, NULL) == v) break;
  }
  if (!strpbrk(buf, ".en")) strcat(buf, ".0");
  return buf;
}

static int category_index(const char *name) {
  for (int i = 0; i < MFE_N_CATEGORIES; ++i)
    if (!strcmp(MFE_CATEGORY_NAMES[i], name)) return i;
  return -1;
}

static void say(const eng_t *e, fmi2Status status, const char *category, const char *fmt, va_list ap) {
  char raw[2048], msg[2048];
  vsnprintf(raw, sizeof raw, fmt, ap);
  /* the message is the logger's format string (many hosts format it): no '%' in it */
  size_t k = 0;
  for (const char *q = raw; *q && k + 1 < sizeof msg; ++q) msg[k++] = *q == '%' ? '#' : *q;
  msg[k] = '\0';
  if (e->cb.logger) e->cb.logger(e->cb.componentEnvironment, e->name, status, category, msg);
}

/* log an error (or `status`) whatever loggingOn is, unless the master switched errors off */
static fmi2Status report(const eng_t *e, fmi2Status status, const char *fmt, ...) {
  if (!e || e->quiet) return status;
  va_list ap;
  va_start(ap, fmt);
  say(e, status, status == 2 ? "logStatusDiscard" : status == 1 ? "logStatusWarning" : "logStatusError", fmt, ap);
  va_end(ap);
  return status;
}

/* log under `category` if the master switched it on */
static void note(const eng_t *e, const char *category, const char *fmt, ...) {
  int i = category_index(category);
  if (i < 0 || !(e->categories & (1u << i))) return;
  va_list ap;
  va_start(ap, fmt);
  say(e, 0, category, fmt, ap);
  va_end(ap);
}

static const char *status_message(int st) {
  return st >= 0 && st < MFE_N_STATUS ? MFE_STATUS_MESSAGES[st] : "unknown status";
}

/* -- memory --------------------------------------------------------------------------------------- */
static void *alloc(const eng_t *e, size_t n) {
  if (e && e->cb.allocateMemory) return e->cb.allocateMemory(1, n);
  return calloc(1, n);
}
static void release(const eng_t *e, void *p) {
  if (!p) return;
  if (e && e->cb.allocateMemory && e->cb.freeMemory) e->cb.freeMemory(p);
  else free(p);
}

/* -- the model's side ------------------------------------------------------------------------------ */
static void bind(eng_t *e) {
  miura_cosim_bind(e->ws, e->s.method, e->s.x, e->s.p, e->s.u, e->s.opts, e->s.R);
}

static void set_time(eng_t *e, double t) {
  e->s.t = t;
  e->t_tol = 1e-9 * fmax(1.0, fabs(t));
}

static void set_stop(eng_t *e, double t_stop) {
  e->s.t_stop = t_stop;
  double tol = isfinite(t_stop) ? 1e-9 * fmax(1.0, fabs(t_stop)) : 0.0;
  e->snap_lo = t_stop - tol;
  e->snap_hi = t_stop + tol;
}

static void count_events(eng_t *e, double *out) {
  static __thread double carry[MFE_NCARRY];
  miura_carry_get(e->ws, carry);
  for (int i = 0; i < MFE_NDOF; ++i) {
    out[2 * i] = carry[MFE_CARRY_HEAD + MFE_NMON * i + MFE_MON_FOLD_N];
    out[2 * i + 1] = carry[MFE_CARRY_HEAD + MFE_NMON * i + MFE_MON_ZERO_N];
  }
}

static int evaluate(eng_t *e, int level) {
  switch (level) {
    case L_KIN: return miura_cosim_kinematics(e->ws);
    case L_OUT: return miura_cosim_outputs(e->ws);
    default: return miura_derived(e->ws, 1, e->s.x, e->s.p, e->s.r, e->s.R + MFE_NY);
  }
}

/* make the value table current up to level `need`; 0 or the failed evaluation's status */
static int bring(eng_t *e, int need) {
  static const int base[] = {0, 0, 0, L_OUT};
  if (e->fresh >= need) return 0;
  if (e->fresh < base[need] && bring(e, base[need])) return 1;
  e->fresh = need;
  int st = evaluate(e, need);
  if (st) report(e, 3, "the outputs at t = %.9g s could not be evaluated: %s", e->s.t, status_message(st));
  return st;
}

/* the start state from the parameters; the values of the parameters and solver settings in R */
static int start(eng_t *e) {
  double s[MFE_NS];
  for (int i = 0; i < MFE_NS; ++i) s[i] = MFE_START_IS_THETA[i] ? e->s.theta_init : MFE_START_VALUES[i];
  int st = miura_start(e->ws, s, e->s.p, e->s.x);
  if (!st) st = miura_reference(e->ws, e->s.x, e->s.p, e->s.r);
  miura_reset(e->ws);
  for (int k = 0; k < MFE_N_PARAMS; ++k) {
    const mfe_param_t *q = &MFE_PARAMS[k];
    e->s.R[q->vr] = q->p_index >= 0 ? e->s.p[q->p_index] : e->s.theta_init;
  }
  for (int k = 0; k < MFE_N_VARS; ++k)
    if (MFE_VARS[k].kind == K_SOLVER) e->s.R[k] = e->s.opts[MFE_VARS[k].index];
  e->fresh = 0;
  e->s.changed = 0;
  if (!st) st = bring(e, L_TOP);
  else report(e, 3, "the initial state gives non-finite values (%s)", status_message(st));
  if (MFE_HAS_EVENTS) count_events(e, e->events);
  return st;
}

/* the values of a fresh instance: the scene's parameters, inputs and solver settings */
static void defaults(eng_t *e) {
  memset(&e->s, 0, sizeof e->s);
  memcpy(e->s.p, MFE_P_START, sizeof(double) * MFE_NP);
  memcpy(e->s.u, MFE_U_START, sizeof(double) * (MFE_NU + 1));
  memcpy(e->s.opts, MFE_OPTS_START, sizeof(double) * MFE_NOPT);
  for (int k = 0; k < MFE_NU; ++k) e->s.R[MFE_INPUT_VR0 + k] = e->s.u[k];
  e->s.theta_init = MFE_THETA_INIT_START;
  e->s.method = MFE_METHOD_START;
  e->s.fmi_state = S_INSTANTIATED;
  e->s.t0 = 0.0;
  set_time(e, 0.0);
  set_stop(e, INFINITY);
  bind(e);
}

/* -- the state machine ---------------------------------------------------------------------------- */
static int refused(eng_t *e, const char *call, int mask) {
  if (mask & B(e->s.fmi_state)) return 0;
  char where[200] = "";
  for (int st = S_INSTANTIATED; st <= S_TERMINATED; ++st)
    if (mask & B(st)) {
      if (where[0]) strncat(where, " or ", sizeof where - strlen(where) - 1);
      strncat(where, STATE_LONG[st], sizeof where - strlen(where) - 1);
    }
  const char *hint = e->s.fmi_state == S_TERMINATED ? "the instance was terminated: fmi2Reset returns it to Instantiated"
                     : mask & B(S_STEP) ? "call fmi2SetupExperiment, fmi2EnterInitializationMode and fmi2ExitInitializationMode first"
                     : mask & B(S_INIT) ? "call fmi2EnterInitializationMode first"
                                        : "only fmi2Reset returns an instance to Instantiated";
  report(e, 3, "%s is not allowed in state %s: it is allowed in %s only (%s); nothing was done", call,
         STATE_LONG[e->s.fmi_state], where, hint);
  return 1;
}

#define ENGINE(c) eng_t *e = (eng_t *)(c); if (!e) return 3
#define GUARD(call, mask) do { if (refused(e, call, mask)) return 3; } while (0)
#define ARRAYS(call, n, vr, v) do { if ((n) && (!(vr) || !(v))) return report(e, 3, "%s: nvr = %zu but the value " \
  "reference or value array is NULL; nothing was done", call, (size_t)(n)); } while (0)
#define READABLE(call) do { if (e->s.fmi_state == S_INSTANTIATED) return report(e, 3, "%s: not allowed in state " \
  "Instantiated: variables can be read from Initialization Mode on (call fmi2EnterInitializationMode first); " \
  "nothing was done", call); } while (0)

MFE_EXPORT const char *mfe_fmi2GetTypesPlatform(void) { return "default"; }
MFE_EXPORT const char *mfe_fmi2GetVersion(void) { return "2.0"; }
MFE_EXPORT const char *mfe_guid(void) { return MFE_GUID; }

MFE_EXPORT fmi2Component mfe_fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                             const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
  (void)resources; (void)visible; /* the model is compiled in: the FMU needs no resources */
  eng_t probe;
  memset(&probe, 0, sizeof probe);
  if (cb) probe.cb = *cb;
  snprintf(probe.name, sizeof probe.name, "%s", name ? name : "");
  if (type != 1) {
    report(&probe, 3, "fmi2Instantiate: fmuType = %d is invalid: this FMU is a co-simulation FMU (fmi2CoSimulation = 1)", type);
    return NULL;
  }
  if (!guid || strcmp(guid, MFE_GUID) != 0) {
    report(&probe, 3, "fmi2Instantiate: fmuGUID = %s is not this FMU's (%s): the modelDescription.xml the host read "
           "belongs to another build", guid ? guid : "(null)", MFE_GUID);
    return NULL;
  }
  eng_t *e = (eng_t *)alloc(&probe, sizeof(eng_t));
  if (!e) {
    report(&probe, 3, "fmi2Instantiate: out of memory");
    return NULL;
  }
  memset(e, 0, sizeof *e);
  e->cb = probe.cb;
  memcpy(e->name, probe.name, sizeof e->name);
  e->categories = loggingOn ? (1u << MFE_N_CATEGORIES) - 1 : 0;
  e->ws = miura_new();
  if (!e->ws) {
    report(&probe, 3, "fmi2Instantiate: out of memory");
    release(&probe, e);
    return NULL;
  }
  defaults(e);
  if (start(e)) {
    report(e, 3, "fmi2Instantiate: the scene's start state cannot be evaluated; no instance was made");
    miura_free(e->ws);
    release(&probe, e);
    return NULL;
  }
  return e;
}

static void free_states(eng_t *e) {
  for (handle_t *h = e->states, *next; h; h = next) {
    next = h->next;
    release(e, h);
  }
  e->states = NULL;
}

MFE_EXPORT void mfe_fmi2FreeInstance(fmi2Component c) {
  eng_t *e = (eng_t *)c;
  if (!e) return;
  free_states(e);
  miura_free(e->ws);
  fmi2CallbackFunctions cb = e->cb;
  eng_t owner;
  owner.cb = cb;
  release(&owner, e);
}

/* errors are on from fmi2Instantiate until the master switches them off: loggingOn = false for all
 * categories (nCategories = 0), or for logStatusError or logAll; the other categories as FMI says */
MFE_EXPORT fmi2Status mfe_fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
  ENGINE(c);
  if (n && !cats) return report(e, 3, "fmi2SetDebugLogging: nCategories = %zu but categories is NULL; nothing was done", n);
  unsigned mask = 0;
  int errors = n == 0;
  for (size_t i = 0; i < n; ++i) {
    int k = cats[i] ? category_index(cats[i]) : -1;
    if (k < 0)
      return report(e, 3, "fmi2SetDebugLogging: category %s is not one of this FMU's LogCategories (%s); nothing was done",
                    cats[i] ? cats[i] : "(null)", MFE_LOG_CATEGORIES);
    mask |= 1u << k;
    if (!strcmp(cats[i], "logStatusError") || !strcmp(cats[i], "logAll")) errors = 1;
  }
  if (n == 0) mask = (1u << MFE_N_CATEGORIES) - 1;
  int all = category_index("logAll");
  if (all >= 0 && (mask & (1u << all))) mask = (1u << MFE_N_CATEGORIES) - 1;
  unsigned before = e->categories;
  e->categories = on ? (e->categories | mask) : (e->categories & ~mask);
  if (errors) e->quiet = !on;
  if (MFE_HAS_EVENTS && e->categories != before) count_events(e, e->events);
  return 0;
}

MFE_EXPORT fmi2Status mfe_fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                                              fmi2Boolean stopDef, fmi2Real t1) {
  (void)tolDef; (void)tol; /* the tolerance is the parameter `tolerance` */
  ENGINE(c);
  GUARD("fmi2SetupExperiment", B(S_INSTANTIATED));
  char b[32];
  if (!isfinite(t0))
    return report(e, 3, "fmi2SetupExperiment: startTime = %s is invalid: it must be a finite number of seconds; nothing was done",
                  repr(b, t0));
  double t_stop = stopDef ? t1 : INFINITY;
  if (!(t_stop > t0)) t_stop = INFINITY; /* NaN, or not after the start: no limit (the master's own business) */
  e->s.t0 = t0;
  set_time(e, t0);
  set_stop(e, t_stop);
  return 0;
}

MFE_EXPORT fmi2Status mfe_fmi2EnterInitializationMode(fmi2Component c) {
  ENGINE(c);
  GUARD("fmi2EnterInitializationMode", B(S_INSTANTIATED));
  e->s.fmi_state = S_INIT;
  return 0;
}

MFE_EXPORT fmi2Status mfe_fmi2ExitInitializationMode(fmi2Component c) {
  ENGINE(c);
  GUARD("fmi2ExitInitializationMode", B(S_INIT));
  set_time(e, e->s.t0);
  if (start(e)) return 3;
  e->s.fmi_state = S_STEP;
  return 0;
}

MFE_EXPORT fmi2Status mfe_fmi2Terminate(fmi2Component c) {
  ENGINE(c);
  GUARD("fmi2Terminate", B(S_STEP));
  e->s.fmi_state = S_TERMINATED;
  return 0;
}

MFE_EXPORT fmi2Status mfe_fmi2Reset(fmi2Component c) {
  ENGINE(c);
  defaults(e);
  start(e);
  return 0;
}

/* -- variables -------------------------------------------------------------------------------------- */
static const char *type_name(char t) { return t == 'R' ? "Real" : t == 'I' ? "Integer" : t == 'B' ? "Boolean" : "String"; }

static void not_of_type(eng_t *e, const char *call, const char *typ, fmi2ValueReference vr, int get) {
  if (vr >= MFE_N_VARS) {
    report(e, 3, "%s: value reference %u is unknown: this FMU's value references are 0 .. %d (see modelDescription.xml)",
           call, vr, MFE_N_VARS - 1);
    return;
  }
  const char *t = type_name(MFE_VARS[vr].type);
  report(e, 3, "%s: variable `%s` (value reference %u) is of type %s, not %s: use fmi2%s%s", call, MFE_VARS[vr].name, vr,
         t, typ, get ? "Get" : "Set", t);
}

static int fold_through(eng_t *e) {
  int n = 0;
  for (int i = 0; i < MFE_N_THETA; ++i) n += fabs(e->s.R[MFE_THETA_SLOTS[i]]) > HALF_PI;
  return n;
}

MFE_EXPORT fmi2Status mfe_fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
  ENGINE(c);
  READABLE("fmi2GetReal");
  ARRAYS("fmi2GetReal", n, vr, v);
  int need = 0;
  fmi2Status st = 0;
  for (size_t i = 0; i < n; ++i) {
    if (vr[i] >= MFE_N_REAL) {
      not_of_type(e, "fmi2GetReal", "Real", vr[i], 1);
      st = 3;
    } else if (MFE_VARS[vr[i]].level > need) {
      need = MFE_VARS[vr[i]].level;
    }
  }
  if (need > e->fresh && bring(e, need)) st = 3;
  for (size_t i = 0; i < n; ++i) v[i] = vr[i] < MFE_N_REAL ? e->s.R[MFE_VARS[vr[i]].slot] : NAN;
  return st;
}

MFE_EXPORT fmi2Status mfe_fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
  ENGINE(c);
  READABLE("fmi2GetInteger");
  ARRAYS("fmi2GetInteger", n, vr, v);
  fmi2Status st = 0;
  for (size_t i = 0; i < n; ++i) {
    const mfe_var_t *var = vr[i] < MFE_N_VARS ? &MFE_VARS[vr[i]] : NULL;
    v[i] = 0;
    if (!var || var->type != 'I') {
      not_of_type(e, "fmi2GetInteger", "Integer", vr[i], 1);
      st = 3;
    } else if (var->kind == K_FOLD) {
      if (bring(e, L_KIN)) st = 3;
      v[i] = fold_through(e);
    } else if (var->kind == K_METHOD) {
      v[i] = e->s.method;
    } else {
      v[i] = (fmi2Integer)e->s.opts[MFE_O_MAXSTEPS];
    }
  }
  return st;
}

MFE_EXPORT fmi2Status mfe_fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
  ENGINE(c);
  READABLE("fmi2GetBoolean");
  ARRAYS("fmi2GetBoolean", n, vr, v);
  for (size_t i = 0; i < n; ++i) {
    not_of_type(e, "fmi2GetBoolean", "Boolean (this FMU has no Boolean variables)", vr[i], 1);
    v[i] = 0;
  }
  return n ? 3 : 0;
}

MFE_EXPORT fmi2Status mfe_fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
  ENGINE(c);
  READABLE("fmi2GetString");
  ARRAYS("fmi2GetString", n, vr, v);
  for (size_t i = 0; i < n; ++i) {
    not_of_type(e, "fmi2GetString", "String (this FMU has no String variables)", vr[i], 1);
    v[i] = "";
  }
  return n ? 3 : 0;
}

/* whether variable vr of type `typ` may be set now (else report why not) */
static int settable(eng_t *e, const char *call, char typ, fmi2ValueReference vr, double value) {
  char b[32];
  if (vr >= MFE_N_VARS || MFE_VARS[vr].type != typ) {
    not_of_type(e, call, type_name(typ), vr, 0);
    return 0;
  }
  const mfe_var_t *var = &MFE_VARS[vr];
  if (var->kind == K_OUT || var->kind == K_FOLD) {
    report(e, 3, "%s: variable `%s` (value reference %u) is an output: it cannot be set", call, var->name, vr);
    return 0;
  }
  if (!var->tunable && (e->s.fmi_state == S_STEP || e->s.fmi_state == S_TERMINATED)) {
    report(e, 3, "%s: parameter `%s` is fixed: it can only be set before fmi2ExitInitializationMode (got %s at t = %.9g s); "
           "value unchanged", call, var->name, typ == 'I' ? (snprintf(b, sizeof b, "%d", (int)value), b) : repr(b, value), e->s.t);
    return 0;
  }
  return 1;
}

/* something the next step depends on changed: it restarts; the lazy outputs above `keep` are stale */
static void changed(eng_t *e, int keep) {
  e->s.changed = 1;
  if (e->fresh > keep) e->fresh = keep;
}

static double param_value(const eng_t *e, int k) {
  const mfe_param_t *q = &MFE_PARAMS[k];
  return q->p_index >= 0 ? e->s.p[q->p_index] : e->s.theta_init;
}

/* a parameter's new value, checked against its own rule and the rules between parameters */
static int set_param(eng_t *e, int k, double v) {
  const mfe_param_t *q = &MFE_PARAMS[k];
  const char *name = MFE_VARS[q->vr].name;
  char b[32], b2[32];
  if (!isfinite(v)) {
    report(e, 3, "fmi2SetReal: parameter `%s` = %s is invalid: it must be a finite number; value unchanged", name, repr(b, v));
    return 0;
  }
  int lo_bad = q->has_lo && (q->lo_open ? v <= q->lo : v < q->lo);
  int hi_bad = q->has_hi && (q->hi_open ? v >= q->hi : v > q->hi);
  if (lo_bad || hi_bad) {
    report(e, 3, "fmi2SetReal: parameter `%s` = %s is invalid: it must be %s; value unchanged", name, repr(b, v), q->rule);
    return 0;
  }
  double gA = k == MFE_GAMMA_A ? v : MFE_GAMMA_A >= 0 ? param_value(e, MFE_GAMMA_A) : 0.0;
  double gB = k == MFE_GAMMA_B ? v : MFE_GAMMA_B >= 0 ? param_value(e, MFE_GAMMA_B) : 1.0;
  if ((k == MFE_GAMMA_A || k == MFE_GAMMA_B) && !(gA < gB)) {
    report(e, 3, "fmi2SetReal: parameters `gamma_A` = %s and `gamma_B` = %s are invalid: the sector angles must satisfy "
           "0 < gamma_A < gamma_B < pi/2 (sheet A has the shorter crease a); value unchanged", repr(b, gA), repr(b2, gB));
    return 0;
  }
  if (MFE_START_BELOW >= 0 && (k == MFE_START_BELOW || k == MFE_THETA_INIT)) {
    double ti = fabs(k == MFE_THETA_INIT ? v : e->s.theta_init);
    double limit = k == MFE_START_BELOW ? v : param_value(e, MFE_START_BELOW);
    if (ti >= limit) {
      char b3[32];
      report(e, 3, "fmi2SetReal: parameter `%s` = %s is invalid: the initial angle |theta_init| = %s rad is beyond `%s` = %s rad: "
             "it must stay below it (%s); value unchanged", name, repr(b, v), repr(b2, ti), MFE_VARS[MFE_PARAMS[MFE_START_BELOW].vr].name,
             repr(b3, limit), MFE_START_REASON);
      return 0;
    }
  }
  if (q->p_index >= 0) e->s.p[q->p_index] = v;
  else e->s.theta_init = v;
  e->s.R[q->vr] = v;
  if (e->s.fmi_state == S_STEP) changed(e, 0); /* the next step restarts here; every output may depend on it */
  else start(e);                               /* the start state follows the parameters */
  return 1;
}

/* a solver setting (a Real or max_steps): valid values as SolverOptions says; a new tolerance or step
 * limit restarts the next step, max_steps only bounds the work of a step */
static int set_option(eng_t *e, const char *call, int opt, double v, const char *var) {
  char b[32];
  int ok = isfinite(v) && (opt == MFE_O_RTOL ? v >= 1e-14 : opt == MFE_O_HMAX ? v >= 0 : v > 0);
  if (opt == MFE_O_MAXSTEPS) ok = v >= 1;
  if (!ok) {
    const char *rule = MFE_OPTION_RULES[opt];
    if (opt == MFE_O_MAXSTEPS) snprintf(b, sizeof b, "%d", (int)v);
    report(e, 3, "%s: parameter `%s` = %s is invalid: it must be %s; value unchanged", call, var,
           opt == MFE_O_MAXSTEPS ? b : repr(b, v), rule);
    return 0;
  }
  if (e->s.opts[opt] == v) return 1;
  e->s.opts[opt] = v;
  if (opt != MFE_O_MAXSTEPS && e->s.fmi_state == S_STEP) changed(e, L_TOP);
  return 1;
}

MFE_EXPORT fmi2Status mfe_fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
  ENGINE(c);
  ARRAYS("fmi2SetReal", n, vr, v);
  GUARD("fmi2SetReal", SETTABLE);
  fmi2Status st = 0;
  char b[32], b2[32];
  for (size_t i = 0; i < n; ++i) {
    fmi2ValueReference r = vr[i];
    if (r >= MFE_INPUT_VR0 && r < MFE_INPUT_VR0 + MFE_NU) { /* an input (the common case in a coupled run) */
      if (v[i] == e->s.R[r]) continue;                          /* the value it had: not a change */
      if (!isfinite(v[i])) {
        report(e, 3, "fmi2SetReal: input `%s` = %s is invalid: it must be a finite number (%s); value unchanged (still %s)",
               MFE_VARS[r].name, repr(b, v[i]), MFE_VARS[r].unit, repr(b2, e->s.R[r]));
        st = 3;
        continue;
      }
      e->s.u[r - MFE_INPUT_VR0] = e->s.R[r] = v[i];
      changed(e, L_KIN);
      continue;
    }
    if (!settable(e, "fmi2SetReal", 'R', r, v[i])) {
      st = 3;
      continue;
    }
    if (e->s.fmi_state == S_STEP && v[i] == e->s.R[r]) continue;
    const mfe_var_t *var = &MFE_VARS[r];
    int ok = var->kind == K_PARAM ? set_param(e, var->index, v[i]) : set_option(e, "fmi2SetReal", var->index, v[i], var->name);
    if (!ok) st = 3;
    else if (var->kind == K_SOLVER) e->s.R[r] = v[i];
  }
  return st;
}

MFE_EXPORT fmi2Status mfe_fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
  ENGINE(c);
  ARRAYS("fmi2SetInteger", n, vr, v);
  GUARD("fmi2SetInteger", SETTABLE);
  fmi2Status st = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!settable(e, "fmi2SetInteger", 'I', vr[i], v[i])) {
      st = 3;
      continue;
    }
    const mfe_var_t *var = &MFE_VARS[vr[i]];
    if (var->kind == K_METHOD) {
      if (v[i] < 0 || v[i] >= MFE_N_METHODS) {
        report(e, 3, "fmi2SetInteger: parameter `solver_method` = %d is invalid: it must be one of %s; value unchanged", v[i],
               MFE_METHOD_CHOICES);
        st = 3;
      } else if (v[i] != e->s.method) {
        e->s.method = v[i];
        miura_reset(e->ws); /* a new method starts the integrator over */
        bind(e);
        if (e->s.fmi_state == S_STEP) changed(e, L_TOP);
      }
    } else if (!set_option(e, "fmi2SetInteger", MFE_O_MAXSTEPS, v[i], var->name)) {
      st = 3;
    }
  }
  return st;
}

MFE_EXPORT fmi2Status mfe_fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
  ENGINE(c);
  ARRAYS("fmi2SetBoolean", n, vr, v);
  GUARD("fmi2SetBoolean", SETTABLE);
  for (size_t i = 0; i < n; ++i) not_of_type(e, "fmi2SetBoolean", "Boolean (this FMU has no Boolean variables)", vr[i], 0);
  return n ? 3 : 0;
}

MFE_EXPORT fmi2Status mfe_fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
  ENGINE(c);
  ARRAYS("fmi2SetString", n, vr, v);
  GUARD("fmi2SetString", SETTABLE);
  for (size_t i = 0; i < n; ++i) not_of_type(e, "fmi2SetString", "String (this FMU has no String variables)", vr[i], 0);
  return n ? 3 : 0;
}

/* -- stepping ---------------------------------------------------------------------------------------- */
static const char *step_error(eng_t *e, int st, char *buf, size_t size) {
  if (st == MFE_ST_MAXSTEPS)
    snprintf(buf, size, "the maximum number of solver steps (max_steps = %d) was reached in this communication step (raise "
             "`max_steps`, or use solver_method = %s for stiff cases)", (int)e->s.opts[MFE_O_MAXSTEPS], MFE_STIFF_CHOICES);
  else if (st == MFE_ST_NONFINITE)
    snprintf(buf, size, "%s (check the parameters; the tube may have reached a singular configuration)", status_message(st));
  else
    snprintf(buf, size, "%s", status_message(st));
  return buf;
}

static void log_events(eng_t *e, double t0, double t1) {
  double now[2 * MFE_NDOF];
  count_events(e, now);
  for (int i = 0; i < MFE_NDOF; ++i) {
    if (now[2 * i] > e->events[2 * i])
      note(e, "logEvents", "fold-through: half-cell %d passed the flat-folded state |theta| = pi/2 in the step from t = %.9g s "
           "to %.9g s (fold-throughs of it so far: %.0f)", i + 1, t0, t1, now[2 * i]);
    if (now[2 * i + 1] > e->events[2 * i + 1])
      note(e, "logEvents", "snap-through: theta of half-cell %d crossed 0 in the step from t = %.9g s to %.9g s (crossings so far: "
           "%.0f)", i + 1, t0, t1, now[2 * i + 1]);
  }
  memcpy(e->events, now, sizeof now);
}

MFE_EXPORT fmi2Status mfe_fmi2DoStep(fmi2Component c, fmi2Real tc, fmi2Real h, fmi2Boolean noSetPrior) {
  (void)noSetPrior;
  ENGINE(c);
  double t = e->s.t;
  if (!(e->s.fmi_state == S_STEP && h > 0.0 && h < INFINITY && fabs(tc - t) <= e->t_tol)) { /* say what is wrong */
    char b[32], b2[32];
    GUARD("fmi2DoStep", B(S_STEP));
    if (!(isfinite(h) && h > 0.0))
      return report(e, 3, "fmi2DoStep: communicationStepSize = %s is invalid: FMI 2.0 requires a finite number of seconds > 0; "
                    "nothing was done (the FMU stays at t = %.17g s)", repr(b, h), t);
    return report(e, 3, "fmi2DoStep: currentCommunicationPoint = %s s does not match the FMU's time t = %s s (the end of the "
                  "last step, or the time of a state set with fmi2SetFMUstate): the FMU cannot jump in time; call fmi2DoStep "
                  "from the FMU's time (to 1e-9 relative), or restore an FMU state; nothing was done", repr(b, tc), repr(b2, t));
  }
  double t1 = tc + h, t_stop = e->s.t_stop;
  if (e->snap_lo <= t1 && t1 <= e->snap_hi && t < t_stop) t1 = t_stop; /* the last step ends at stopTime */
  int restart = e->s.changed;
  /* steps may run past t1 up to stopTime; after a change the step stops at t1 (a master that changed
   * something may well change it again) */
  int st = miura_cosim_step(e->ws, t, t1, restart || t1 >= t_stop ? t1 : t_stop, restart);
  if (st) {
    char buf[512];
    return report(e, 3, "fmi2DoStep from t = %.9g s with h = %.6g s failed: %s; the state is left at t = %.9g s", tc, h,
                  step_error(e, st, buf, sizeof buf), t);
  }
  set_time(e, t1);
  e->s.changed = 0;
  e->fresh = 0;
  if (MFE_HAS_EVENTS && e->categories & (1u << category_index("logEvents"))) log_events(e, t, t1);
  return 0;
}

MFE_EXPORT fmi2Status mfe_fmi2CancelStep(fmi2Component c) {
  ENGINE(c);
  return report(e, 3, "fmi2CancelStep: not allowed in state %s: it is allowed while an asynchronous step is in progress only, "
                "and this FMU's fmi2DoStep never returns fmi2Pending (it steps synchronously); nothing was done",
                STATE_NAME[e->s.fmi_state]);
}

/* -- FMU states ----------------------------------------------------------------------------------------- */
static handle_t *find(const eng_t *e, const void *s) {
  for (handle_t *h = e->states; h; h = h->next)
    if ((const void *)h->id == s) return h;
  return NULL;
}

/* the next state's id: a serial number (odd, never 0), so a freed state's id is never a live one's */
static uintptr_t next_id(void) {
  static uintptr_t serial = 0;
  return (__atomic_add_fetch(&serial, 1, __ATOMIC_RELAXED) << 4) | 0x9;
}

#define CAPABLE(call, flag, what) do { if (!(flag)) return report(e, 3, "%s: not provided by this FMU (" what \
  " is false); nothing was done", call); } while (0)
#define LIVE(call, s) handle_t *h_ = find(e, s); \
  if (!h_) return report(e, 3, "%s: FMUstate %p is not a live FMU state of this instance (freed, of another instance, " \
                         "or not an FMU state at all); nothing was done", call, (const void *)(s))

static void save(eng_t *e, snapshot_t *out) {
  *out = e->s;
  out->n_carry = MFE_NCARRY;
  out->n_x = MFE_NX;
  miura_carry_get(e->ws, out->carry);
}

MFE_EXPORT fmi2Status mfe_fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
  ENGINE(c);
  CAPABLE("fmi2GetFMUstate", MFE_CAN_GET_AND_SET_STATE, "canGetAndSetFMUstate");
  if (!s) return report(e, 3, "fmi2GetFMUstate: the FMUstate argument is NULL: pass the address of an fmi2FMUstate");
  handle_t *h = NULL;
  if (*s) {
    h = find(e, *s);
    if (!h) return report(e, 3, "fmi2GetFMUstate: *FMUstate = %p is neither NULL nor a live FMU state of this instance (to "
                          "update a state in place pass one of its own); nothing was done", *s);
  } else {
    h = (handle_t *)alloc(e, sizeof(handle_t));
    if (!h) return report(e, 3, "fmi2GetFMUstate: out of memory");
    h->next = e->states;
    h->id = next_id();
    e->states = h;
  }
  save(e, &h->snap);
  *s = (fmi2FMUstate)h->id;
  return 0;
}

static void restore(eng_t *e, const snapshot_t *snap) {
  e->s = *snap;
  miura_carry_set(e->ws, snap->carry);
  set_time(e, e->s.t);
  set_stop(e, e->s.t_stop);
  bind(e);
  e->fresh = 0; /* the outputs are functions of (x, p, u, r): evaluated again, bit for bit */
  if (MFE_HAS_EVENTS) count_events(e, e->events);
}

MFE_EXPORT fmi2Status mfe_fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
  ENGINE(c);
  CAPABLE("fmi2SetFMUstate", MFE_CAN_GET_AND_SET_STATE, "canGetAndSetFMUstate");
  LIVE("fmi2SetFMUstate", s);
  restore(e, &h_->snap);
  return 0;
}

MFE_EXPORT fmi2Status mfe_fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
  ENGINE(c);
  CAPABLE("fmi2FreeFMUstate", MFE_CAN_GET_AND_SET_STATE, "canGetAndSetFMUstate");
  if (!s) return report(e, 3, "fmi2FreeFMUstate: the FMUstate argument is NULL: pass the address of an fmi2FMUstate");
  if (!*s) return 0; /* a NULL state: the call is ignored (FMI 2.0.4, 2.1.8) */
  LIVE("fmi2FreeFMUstate", *s);
  for (handle_t **p = &e->states; *p; p = &(*p)->next)
    if (*p == h_) { *p = h_->next; break; }
  release(e, h_);
  *s = NULL;
  return 0;
}

/* the serialized state: magic, format version, co-simulation state, payload length, checksum, GUID, payload */
#define MAGIC "MIURAFS2"
enum { FORMAT_VERSION = 1, GUID_BYTES = 64, HEADER = 8 + 4 + 4 + 8 + 8 + GUID_BYTES, PAYLOAD = sizeof(snapshot_t) };

static uint64_t fnv1a(const unsigned char *p, size_t n, uint64_t h) {
  for (size_t i = 0; i < n; ++i) { h ^= p[i]; h *= 1099511628211ull; }
  return h;
}

static uint64_t checksum(const unsigned char *payload, size_t n, uint32_t fmi_state) {
  uint64_t h = fnv1a((const unsigned char *)MFE_GUID, strlen(MFE_GUID), 14695981039346656037ull);
  h = fnv1a((const unsigned char *)&fmi_state, sizeof fmi_state, h);
  return fnv1a(payload, n, h);
}

MFE_EXPORT fmi2Status mfe_fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
  ENGINE(c);
  CAPABLE("fmi2SerializedFMUstateSize", MFE_CAN_SERIALIZE_STATE, "canSerializeFMUstate");
  LIVE("fmi2SerializedFMUstateSize", s);
  if (!size) return report(e, 3, "fmi2SerializedFMUstateSize: the size argument is NULL");
  *size = HEADER + PAYLOAD;
  return 0;
}

MFE_EXPORT fmi2Status mfe_fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size) {
  ENGINE(c);
  CAPABLE("fmi2SerializeFMUstate", MFE_CAN_SERIALIZE_STATE, "canSerializeFMUstate");
  LIVE("fmi2SerializeFMUstate", s);
  if (!b || size < HEADER + PAYLOAD)
    return report(e, 3, "fmi2SerializeFMUstate: the buffer of %zu bytes is too small: this state takes %zu bytes "
                  "(fmi2SerializedFMUstateSize); nothing was written", b ? size : (size_t)0, (size_t)(HEADER + PAYLOAD));
  uint32_t version = FORMAT_VERSION, fs = (uint32_t)h_->snap.fmi_state;
  uint64_t len = PAYLOAD, sum = checksum((const unsigned char *)&h_->snap, PAYLOAD, fs);
  char guid[GUID_BYTES] = {0};
  strncpy(guid, MFE_GUID, GUID_BYTES - 1);
  memcpy(b, MAGIC, 8); memcpy(b + 8, &version, 4); memcpy(b + 12, &fs, 4); memcpy(b + 16, &len, 8);
  memcpy(b + 24, &sum, 8); memcpy(b + 32, guid, GUID_BYTES); memcpy(b + HEADER, &h_->snap, PAYLOAD);
  return 0;
}

MFE_EXPORT fmi2Status mfe_fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s) {
  ENGINE(c);
  CAPABLE("fmi2DeSerializeFMUstate", MFE_CAN_SERIALIZE_STATE, "canSerializeFMUstate");
  if (!s) return report(e, 3, "fmi2DeSerializeFMUstate: the FMUstate argument is NULL: pass the address of an fmi2FMUstate");
  if (!b || size < HEADER || memcmp(b, MAGIC, 8) != 0)
    return report(e, 3, "fmi2DeSerializeFMUstate: the %zu bytes are not a serialized state of this FMU (no " MAGIC
                  " header); nothing was done", b ? size : (size_t)0);
  uint32_t version, fs;
  uint64_t len, sum;
  char guid[GUID_BYTES + 1] = {0};
  memcpy(&version, b + 8, 4); memcpy(&fs, b + 12, 4); memcpy(&len, b + 16, 8); memcpy(&sum, b + 24, 8);
  memcpy(guid, b + 32, GUID_BYTES);
  if (strcmp(guid, MFE_GUID) != 0)
    return report(e, 3, "fmi2DeSerializeFMUstate: the state is of another build (GUID %.64s, this FMU's is %s); nothing was done",
                  guid, MFE_GUID);
  if (version != FORMAT_VERSION || fs < S_INSTANTIATED || fs > S_TERMINATED || len != PAYLOAD || size != HEADER + PAYLOAD)
    return report(e, 3, "fmi2DeSerializeFMUstate: the state's header is damaged or truncated (%zu bytes, %llu announced); "
                  "nothing was done", size - HEADER, (unsigned long long)len);
  snapshot_t snap;
  memcpy(&snap, b + HEADER, PAYLOAD);
  if (checksum((const unsigned char *)&snap, PAYLOAD, fs) != sum || (uint32_t)snap.fmi_state != fs ||
      snap.n_carry != MFE_NCARRY || snap.n_x != MFE_NX)
    return report(e, 3, "fmi2DeSerializeFMUstate: the state's bytes are corrupted (checksum mismatch); nothing was done");
  handle_t *h = (handle_t *)alloc(e, sizeof(handle_t));
  if (!h) return report(e, 3, "fmi2DeSerializeFMUstate: out of memory");
  h->snap = snap;
  h->id = next_id();
  h->next = e->states;
  e->states = h;
  *s = (fmi2FMUstate)h->id;
  return 0;
}

/* -- what the FMU does not provide ------------------------------------------------------------------------ */
MFE_EXPORT fmi2Status mfe_fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                       const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) {
  (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
  ENGINE(c);
  return report(e, 3, e->s.fmi_state != S_INSTANTIATED
                ? "fmi2GetDirectionalDerivative: not provided by this FMU (providesDirectionalDerivative is false); nothing was done"
                : "fmi2GetDirectionalDerivative: not allowed in state Instantiated; and not provided by this FMU "
                  "(providesDirectionalDerivative is false); nothing was done");
}

MFE_EXPORT fmi2Status mfe_fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                      const fmi2Integer order[], const fmi2Real v[]) {
  (void)vr; (void)n; (void)order; (void)v;
  ENGINE(c);
  return report(e, 3, "fmi2SetRealInputDerivatives in state %s: not provided by this FMU (canInterpolateInputs is false: inputs "
                "are held constant over a step); nothing was done", STATE_NAME[e->s.fmi_state]);
}

MFE_EXPORT fmi2Status mfe_fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                       const fmi2Integer order[], fmi2Real v[]) {
  (void)vr; (void)n; (void)order; (void)v;
  ENGINE(c);
  return report(e, 3, "fmi2GetRealOutputDerivatives in state %s: not provided by this FMU (maxOutputDerivativeOrder is 0); "
                "nothing was done", STATE_NAME[e->s.fmi_state]);
}

/* fmi2Get*Status (4.2.3): allowed in stepComplete and Terminated here; no status is ever available */
static fmi2Status status_inquiry(eng_t *e, const char *call, int kind, const void *value) {
  if (e->s.fmi_state != S_STEP && e->s.fmi_state != S_TERMINATED)
    return report(e, 3, "%s: not allowed in state %s: it is allowed after fmi2ExitInitializationMode only; nothing was done",
                  call, STATE_NAME[e->s.fmi_state]);
  if (!value) return report(e, 3, "%s: the value argument is NULL", call);
  if (kind < 0 || kind > 3)
    return report(e, 3, "%s: status kind %d is invalid: it must be fmi2DoStepStatus (0), fmi2PendingStatus (1), "
                  "fmi2LastSuccessfulTime (2) or fmi2Terminated (3)", call, kind);
  return report(e, 2, "%s: status kind %d is not available: this FMU steps synchronously (fmi2DoStep never returns "
                "fmi2Pending or fmi2Discard)", call, kind);
}
#define INQUIRY(name, type) \
  MFE_EXPORT fmi2Status mfe_fmi2##name(fmi2Component c, fmi2StatusKind k, type *v) { ENGINE(c); return status_inquiry(e, "fmi2" #name, k, v); }
INQUIRY(GetStatus, fmi2Status)
INQUIRY(GetRealStatus, fmi2Real)
INQUIRY(GetIntegerStatus, fmi2Integer)
INQUIRY(GetBooleanStatus, fmi2Boolean)
INQUIRY(GetStringStatus, fmi2String)
