/*
 * The Miura tube as a model of the FMI 2.0 layer (model.h), over the compiled model (miura_solvers.c).
 *
 * The integrated state x = (theta, omega = theta', the energy accounts E), 4N + NQ values, follows
 *
 *     theta' = omega,   M(theta) omega' = f(theta, omega, p, u),   E' = P(theta, omega, p, u)
 *
 * (the generated right-hand side, miura_rhs). What the model holds (docs/fmu.md for the rules):
 *
 * - the value table R, indexed by value reference: the model's outputs y (R[0 .. NY)), its derived
 *   outputs d (R[NY .. NY+ND)), then the parameters, the inputs and the solver's Real settings, and the
 *   derivatives der(x) in the slots after them; the Integers (fold_through, solver_method, max_steps)
 *   and the derivatives' value references follow the Reals. Outputs are evaluated when read, in four
 *   levels: 1 kinematics (theta, omega, x[i], y[i]), 2 every model output, 3 the derived outputs (energy
 *   accounts and balance, displacements against the start reference r), 4 the derivatives;
 * - get/set by value reference with the checks and messages of docs/fmu.md: unknown value references,
 *   wrong types, outputs, fixed parameters after initialization, non-finite values, a parameter outside
 *   the range its modelDescription declares (min/max, with the rule in words), the rules between
 *   parameters (gamma_A < gamma_B; |theta_init| below contact_angle when contact is on);
 * - co-simulation: continuous stepping (miura_cosim_step): without a change since the last step the
 *   adaptive methods go on from their lead point and may step past the communication point, up to
 *   stopTime; after a change (an input or a tunable value) the step restarts at the communication point
 *   and stops there; fold-through (|theta_i| passing pi/2) and snap-through (theta_i crossing 0) of each
 *   half-cell are logged under logEvents (the model library's monitors);
 * - Model Exchange: the continuous states x, their derivatives from the generated right-hand side (the
 *   same function the integrators call), the event indicators |theta_i| - pi/2 and theta_i (fold- and
 *   snap-through: fold_through, an Integer, changes in Event Mode only), directional derivatives of the
 *   derivatives with respect to the states from the generated Jacobian; a state where the model is
 *   undefined (|theta_i| >= pi), a singular mass matrix or non-finite derivatives are fmi2Discard;
 * - the snapshot: everything needed to go on bit for bit (x, p, u, r, the options, the value table and
 *   the integrator's carry). It opens with the sizes of carry and x, so a reader finds the work counts
 *   (the carry's leading fields) and the state without knowing the rest (miura_fmu.fmu.state_contents).
 */
#ifdef _WIN32
#define __USE_MINGW_ANSI_STDIO 1
#endif
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_common.h"
#include "model.h"

/* the model library (miura_solvers.c and the generated functions), linked into the same binary */
void *miura_new(void);
void miura_free(void *ws);
void miura_reset(void *ws);
int miura_carry_get(void *ws, double *buf);
int miura_carry_set(void *ws, const double *buf);
int miura_cosim_bind(void *ws, int method, double *x, const double *p, const double *u, const double *opts, double *y);
int miura_cosim_step(void *ws, double t, double t_target, double t_stop, int restart);
void miura_set_step_hook(void *ws, void (*hook)(void *ctx, double t, const double *x), void *ctx);
int miura_cosim_outputs(void *ws);
int miura_cosim_kinematics(void *ws);
int miura_start(void *ws, const double *s, const double *p, double *x);
int miura_reference(void *ws, const double *x, const double *p, double *r);
int miura_derived(void *ws, int n, const double *X, const double *p, const double *r, double *D);
int miura_rhs(void *ws, const double *x, const double *p, const double *u, double *xd);
int miura_jtimes(void *ws, const double *x, const double *p, const double *u, const double *xd, const double *v,
                 double *out, int factored);
int miura_vjp(void *ws, const double *x, const double *p, const double *u, const double *xd, const double *w, double *gx,
              double *gu, int factored);
int miura_sensitivity(void *ws, const double *x, const double *p, const double *u, const double *r, double *Ju, double *Yx,
                      double *Yu, double *Dx);

enum { L_KIN = 1, L_OUT = 2, L_DER = 3, L_TOP = 3, L_RATE = 4 };
#define HALF_PI 1.5707963267948966
#define DOMAIN_ANGLE 3.141592653589793
#define RUNNING(f) (fmu_state(f) == FMU_STEP || fmu_state(f) == FMU_EVENT || fmu_state(f) == FMU_CONTINUOUS)

typedef struct {
  uint32_t n_carry, n_x;
  double carry[MFE_NCARRY];
  double x[MFE_NX];
  double theta_init;
  double R[MFE_N_SLOTS];
  double p[MFE_NP + 1], u[MFE_NU + 1], r[MFE_NR], opts[MFE_NOPT];
  int32_t changed, method;
  int32_t folded[MFE_NDOF]; /* Model Exchange: half-cell i beyond the flat-folded state at the last event */
} snapshot_t;

struct model {
  void *ws;
  snapshot_t s;  /* the live values (s.carry is used only when saving) */
  int fresh;      /* the lazy outputs are current up to this level */
  int rate_fresh; /* the derivatives in R are those at x */
  int sens_fresh; /* Ju, Yx, Yu, Dx are the sensitivities at x */
  double events[2 * MFE_NDOF]; /* fold and snap counts at the last look (logEvents) */
  double v[MFE_NX], Jv[MFE_NX];                 /* a direction in x and dF/dx times it */
  double Ju[MFE_NX * MFE_NU + 1];               /* dF/du */
  double Yx[MFE_NY * MFE_NX], Yu[MFE_NY * MFE_NU + 1]; /* the outputs' Jacobians */
  double Dx[MFE_ND * MFE_NX + 1];               /* the derived outputs' Jacobian */
  /* intermediate updates: the ends (t, x) of the integrator's accepted steps not yet reported to the host */
  struct { double t, x[MFE_NX]; } *queue;
  int nq, capq, collecting;
};

/* the integrator's accepted step ended at (t, x): queued for the host while a step collects them */
static void step_hook(void *ctx, double t, const double *x) {
  model_t *m = (model_t *)ctx;
  if (!m->collecting) return;
  if (m->nq == m->capq) {
    int cap = m->capq ? 2 * m->capq : 64;
    void *q = realloc(m->queue, sizeof(*m->queue) * (size_t)cap);
    if (!q) return; /* out of memory: this update is not reported */
    m->queue = q;
    m->capq = cap;
  }
  m->queue[m->nq].t = t;
  memcpy(m->queue[m->nq].x, x, sizeof(double) * MFE_NX);
  m->nq += 1;
}

static const char *status_message(int st) {
  return st >= 0 && st < MFE_N_STATUS ? MFE_STATUS_MESSAGES[st] : "unknown status";
}

/* -- the compiled model ------------------------------------------------------------------------------- */
static void bind(model_t *m) {
  miura_cosim_bind(m->ws, m->s.method, m->s.x, m->s.p, m->s.u, m->s.opts, m->s.R);
}

static void count_events(model_t *m, double *out) {
  static __thread double carry[MFE_NCARRY];
  miura_carry_get(m->ws, carry);
  for (int i = 0; i < MFE_NDOF; ++i) {
    out[2 * i] = carry[MFE_CARRY_HEAD + MFE_NMON * i + MFE_MON_FOLD_N];
    out[2 * i + 1] = carry[MFE_CARRY_HEAD + MFE_NMON * i + MFE_MON_ZERO_N];
  }
}

/* the state where the fold-angle parametrization holds: |theta_i| < pi */
static int outside_domain(const double *x) {
  for (int i = 0; i < MFE_NDOF; ++i)
    if (!(fabs(x[i]) < DOMAIN_ANGLE)) return i + 1;
  return 0;
}

static int evaluate(model_t *m, int level) {
  switch (level) {
    case L_KIN: return miura_cosim_kinematics(m->ws);
    case L_OUT: return miura_cosim_outputs(m->ws);
    default: return miura_derived(m->ws, 1, m->s.x, m->s.p, m->s.r, m->s.R + MFE_NY);
  }
}

/* make the value table current up to level `need`; 0 or the failed evaluation's status */
static int bring(fmu_t *f, model_t *m, int need) {
  static const int base[] = {0, 0, 0, L_OUT};
  if (m->fresh >= need) return 0;
  if (m->fresh < base[need] && bring(f, m, base[need])) return 1;
  m->fresh = need;
  int st = evaluate(m, need);
  if (st) fmu_report(f, fmi2Error, "the outputs at t = %.9g s could not be evaluated: %s", fmu_time(f), status_message(st));
  return st;
}

static int fold_count(const model_t *m) {
  int n = 0;
  for (int i = 0; i < MFE_NDOF; ++i) n += fabs(m->s.x[i]) > HALF_PI;
  return n;
}

/* Model Exchange's fold_through: the half-cells folded through at the last event */
static int folded_count(const model_t *m) {
  int n = 0;
  for (int i = 0; i < MFE_NDOF; ++i) n += m->s.folded[i];
  return n;
}

/*
 * The discrete fold state at an event. The host stops at the root of z_i = |theta_i| - pi/2 that it
 * located, within its tolerance on either side, so a half-cell is taken to have crossed when z_i is
 * within FOLD_HYSTERESIS of the threshold on the side it is moving to: folded when z_i > -FOLD_HYSTERESIS
 * after being unfolded, unfolded when z_i < FOLD_HYSTERESIS after being folded.
 */
#define FOLD_HYSTERESIS 1e-8
static int update_folded(model_t *m) {
  int changed_any = 0;
  for (int i = 0; i < MFE_NDOF; ++i) {
    double z = fabs(m->s.x[i]) - HALF_PI;
    int now = m->s.folded[i] ? !(z < FOLD_HYSTERESIS) : z > -FOLD_HYSTERESIS;
    if (now != m->s.folded[i]) changed_any = 1;
    m->s.folded[i] = now;
  }
  return changed_any;
}

/* x, p or u changed: nothing evaluated holds */
static void stale(model_t *m) {
  m->fresh = 0;
  m->rate_fresh = 0;
  m->sens_fresh = 0;
}

/* the start state from the parameters; the values of the parameters and solver settings in R */
static int start(fmu_t *f, model_t *m) {
  double s[MFE_NS];
  for (int i = 0; i < MFE_NS; ++i) s[i] = MFE_START_IS_THETA[i] ? m->s.theta_init : MFE_START_VALUES[i];
  int st = miura_start(m->ws, s, m->s.p, m->s.x);
  if (!st) st = miura_reference(m->ws, m->s.x, m->s.p, m->s.r);
  miura_reset(m->ws);
  for (int k = 0; k < MFE_N_PARAMS; ++k) {
    const mfe_param_t *q = &MFE_PARAMS[k];
    m->s.R[q->vr] = q->p_index >= 0 ? m->s.p[q->p_index] : m->s.theta_init;
  }
  for (int k = 0; k < MFE_N_VARS; ++k)
    if (MFE_VARS[k].kind == K_SOLVER) m->s.R[k] = m->s.opts[MFE_VARS[k].index];
  stale(m);
  m->s.changed = 0;
  if (!st) st = bring(f, m, L_TOP);
  else fmu_report(f, fmi2Error, "the initial state gives non-finite values (%s)", status_message(st));
  for (int i = 0; i < MFE_NDOF; ++i) m->s.folded[i] = fabs(m->s.x[i]) > HALF_PI;
  count_events(m, m->events);
  return st;
}

/* the values of a fresh instance: the scene's parameters, inputs and solver settings */
static void defaults(model_t *m) {
  memset(&m->s, 0, sizeof m->s);
  memcpy(m->s.p, MFE_P_START, sizeof(double) * MFE_NP);
  memcpy(m->s.u, MFE_U_START, sizeof(double) * (MFE_NU + 1));
  memcpy(m->s.opts, MFE_OPTS_START, sizeof(double) * MFE_NOPT);
  for (int k = 0; k < MFE_NU; ++k) m->s.R[MFE_INPUT_VR0 + k] = m->s.u[k];
  m->s.theta_init = MFE_THETA_INIT_START;
  m->s.method = MFE_METHOD_START;
  bind(m);
}

model_t *model_new(fmu_t *f) {
  model_t *m = (model_t *)fmu_alloc(f, sizeof(model_t));
  if (!m) return NULL;
  m->ws = miura_new();
  if (!m->ws) {
    fmu_release(f, m);
    return NULL;
  }
  miura_set_step_hook(m->ws, step_hook, m);
  defaults(m);
  if (start(f, m)) {
    miura_free(m->ws);
    fmu_release(f, m);
    return NULL;
  }
  return m;
}

void model_free(fmu_t *f, model_t *m) {
  if (!m) return;
  free(m->queue);
  miura_free(m->ws);
  fmu_release(f, m);
}

fmi2Status model_reset(fmu_t *f, model_t *m) {
  m->nq = 0;
  defaults(m);
  start(f, m);
  return fmi2OK;
}

fmi2Status model_exit_initialization(fmu_t *f, model_t *m) {
  return start(f, m) ? fmi2Error : fmi2OK;
}

void model_logging_changed(fmu_t *f, model_t *m) {
  (void)f;
  count_events(m, m->events);
}

static fmi2Status rates(fmu_t *f, model_t *m, const char *call);

/* -- variables -------------------------------------------------------------------------------------- */
static const char *type_name(char t) { return t == 'R' ? "Real" : t == 'I' ? "Integer" : t == 'B' ? "Boolean" : "String"; }

static void not_of_type(fmu_t *f, const char *call, const char *typ, fmi2ValueReference vr, int get) {
  if (vr >= MFE_N_VARS) {
    fmu_report(f, fmi2Error, "%s: value reference %u is unknown: this FMU's value references are 0 .. %d (see "
               "modelDescription.xml)", call, vr, MFE_N_VARS - 1);
    return;
  }
  const char *t = type_name(MFE_VARS[vr].type);
  fmu_report(f, fmi2Error, "%s: variable `%s` (value reference %u) is of type %s, not %s: use fmi2%s%s", call,
             MFE_VARS[vr].name, vr, t, typ, get ? "Get" : "Set", t);
}

fmi2Status model_get_real(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
  int need = 0, rate = 0; /* the output level the values need; whether derivatives are among them */
  fmi2Status st = fmi2OK;
  for (size_t i = 0; i < n; ++i) {
    if (vr[i] >= MFE_N_VARS || MFE_VARS[vr[i]].type != 'R') {
      not_of_type(f, fmu_call(f), "Real", vr[i], 1);
      st = fmi2Error;
    } else if (MFE_VARS[vr[i]].level == L_RATE) {
      rate = 1;
    } else if (MFE_VARS[vr[i]].level > need) {
      need = MFE_VARS[vr[i]].level;
    }
  }
  if (rate && rates(f, m, fmu_call(f)) != fmi2OK) st = fmi2Error;
  if (need > m->fresh && bring(f, m, need)) st = fmi2Error;
  for (size_t i = 0; i < n; ++i)
    v[i] = vr[i] < MFE_N_VARS && MFE_VARS[vr[i]].type == 'R' ? m->s.R[MFE_VARS[vr[i]].slot] : NAN;
  return st;
}

fmi2Status model_get_integer(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
  fmi2Status st = fmi2OK;
  for (size_t i = 0; i < n; ++i) {
    const mfe_var_t *var = vr[i] < MFE_N_VARS ? &MFE_VARS[vr[i]] : NULL;
    v[i] = 0;
    if (!var || var->type != 'I') {
      not_of_type(f, fmu_call(f), "Integer", vr[i], 1);
      st = fmi2Error;
    } else if (var->kind == K_FOLD) {
      /* co-simulation: the count at the communication point; Model Exchange: at the last event */
      v[i] = fmu_type(f) == fmi2ModelExchange && RUNNING(f) ? folded_count(m) : fold_count(m);
    } else if (var->kind == K_METHOD) {
      v[i] = m->s.method;
    } else {
      v[i] = (fmi2Integer)m->s.opts[MFE_O_MAXSTEPS];
    }
  }
  return st;
}

fmi2Status model_get_boolean(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
  (void)m;
  for (size_t i = 0; i < n; ++i) {
    not_of_type(f, fmu_call(f), "Boolean (this FMU has no Boolean variables)", vr[i], 1);
    v[i] = 0;
  }
  return n ? fmi2Error : fmi2OK;
}

fmi2Status model_get_string(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
  (void)m;
  for (size_t i = 0; i < n; ++i) {
    not_of_type(f, fmu_call(f), "String (this FMU has no String variables)", vr[i], 1);
    v[i] = "";
  }
  return n ? fmi2Error : fmi2OK;
}

/* whether variable vr of type `typ` may be set now (else report why not) */
static int settable(fmu_t *f, const char *call, char typ, fmi2ValueReference vr, double value) {
  char b[40];
  if (vr >= MFE_N_VARS || MFE_VARS[vr].type != typ) {
    not_of_type(f, call, type_name(typ), vr, 0);
    return 0;
  }
  const mfe_var_t *var = &MFE_VARS[vr];
  if (var->kind == K_OUT || var->kind == K_FOLD || var->kind == K_RATE) {
    fmu_report(f, fmi2Error, "%s: variable `%s` (value reference %u) is an output: it cannot be set%s", call, var->name, vr,
               var->kind != K_RATE ? "" : fmu_api(f)[3] == '3'
               ? " (a derivative of the state: set the state with fmi3SetContinuousStates)"
               : " (a derivative of the state: set the state with fmi2SetContinuousStates)");
    return 0;
  }
  int st = fmu_state(f);
  if (!var->tunable && (RUNNING(f) || st == FMU_TERMINATED)) {
    fmu_report(f, fmi2Error, "%s: parameter `%s` is fixed: it can only be set before %sExitInitializationMode (got %s at "
               "t = %.9g s); value unchanged", call, var->name, fmu_api(f),
               typ == 'I' ? (snprintf(b, sizeof b, "%d", (int)value), b) : fmu_repr(b, value), fmu_time(f));
    return 0;
  }
  if (st == FMU_CONTINUOUS) {
    fmu_report(f, fmi2Error, "%s: parameter `%s` cannot be set in Continuous-Time Mode: a tunable parameter is set in Event "
               "Mode (call %sEnterEventMode first; %s); value unchanged", call, var->name, fmu_api(f),
               fmu_api(f)[3] == '3' ? "FMI 3.0.2 section 3.2" : "FMI 2.0.4 section 3.2.3");
    return 0;
  }
  return 1;
}

/* something the next step depends on changed: it restarts; the lazy outputs above `keep` are stale */
static void changed(model_t *m, int keep) {
  m->s.changed = 1;
  if (m->fresh > keep) m->fresh = keep;
  m->rate_fresh = 0;
  m->sens_fresh = 0;
}

static double param_value(const model_t *m, int k) {
  const mfe_param_t *q = &MFE_PARAMS[k];
  return q->p_index >= 0 ? m->s.p[q->p_index] : m->s.theta_init;
}

/* a parameter's new value, checked against its own rule and the rules between parameters */
static int set_param(fmu_t *f, model_t *m, int k, double v) {
  const mfe_param_t *q = &MFE_PARAMS[k];
  const char *name = MFE_VARS[q->vr].name;
  char b[40], b2[40];
  if (!isfinite(v)) {
    fmu_report(f, fmi2Error, "%s: parameter `%s` = %s is invalid: it must be a finite number; value unchanged", fmu_call(f), name,
               fmu_repr(b, v));
    return 0;
  }
  int lo_bad = q->has_lo && (q->lo_open ? v <= q->lo : v < q->lo);
  int hi_bad = q->has_hi && (q->hi_open ? v >= q->hi : v > q->hi);
  if (lo_bad || hi_bad) {
    fmu_report(f, fmi2Error, "%s: parameter `%s` = %s is invalid: it must be %s; value unchanged", fmu_call(f), name, fmu_repr(b, v),
               q->rule);
    return 0;
  }
  double gA = k == MFE_GAMMA_A ? v : MFE_GAMMA_A >= 0 ? param_value(m, MFE_GAMMA_A) : 0.0;
  double gB = k == MFE_GAMMA_B ? v : MFE_GAMMA_B >= 0 ? param_value(m, MFE_GAMMA_B) : 1.0;
  if ((k == MFE_GAMMA_A || k == MFE_GAMMA_B) && !(gA < gB)) {
    fmu_report(f, fmi2Error, "%s: parameters `gamma_A` = %s and `gamma_B` = %s are invalid: the sector angles must "
               "satisfy 0 < gamma_A < gamma_B < pi/2 (sheet A has the shorter crease a); value unchanged", fmu_call(f), fmu_repr(b, gA),
               fmu_repr(b2, gB));
    return 0;
  }
  if (MFE_START_BELOW >= 0 && (k == MFE_START_BELOW || k == MFE_THETA_INIT)) {
    double ti = fabs(k == MFE_THETA_INIT ? v : m->s.theta_init);
    double limit = k == MFE_START_BELOW ? v : param_value(m, MFE_START_BELOW);
    if (ti >= limit) {
      char b3[40];
      fmu_report(f, fmi2Error, "%s: parameter `%s` = %s is invalid: the initial angle |theta_init| = %s rad is beyond "
                 "`%s` = %s rad: it must stay below it (%s); value unchanged", fmu_call(f), name, fmu_repr(b, v), fmu_repr(b2, ti),
                 MFE_VARS[MFE_PARAMS[MFE_START_BELOW].vr].name, fmu_repr(b3, limit), MFE_START_REASON);
      return 0;
    }
  }
  if (q->p_index >= 0) m->s.p[q->p_index] = v;
  else m->s.theta_init = v;
  m->s.R[q->vr] = v;
  if (RUNNING(f)) changed(m, 0); /* the next step restarts here; every output may depend on it */
  else start(f, m);              /* the start state follows the parameters */
  return 1;
}

/* a solver setting (a Real or max_steps): valid values as SolverOptions says; a new tolerance or step
 * limit restarts the next step, max_steps only bounds the work of a step */
static int set_option(fmu_t *f, model_t *m, const char *call, int opt, double v, const char *var) {
  char b[40];
  int ok = isfinite(v) && (opt == MFE_O_RTOL ? v >= 1e-14 : opt == MFE_O_HMAX ? v >= 0 : v > 0);
  if (opt == MFE_O_MAXSTEPS) ok = v >= 1;
  if (!ok) {
    const char *rule = MFE_OPTION_RULES[opt];
    if (opt == MFE_O_MAXSTEPS) snprintf(b, sizeof b, "%d", (int)v);
    fmu_report(f, fmi2Error, "%s: parameter `%s` = %s is invalid: it must be %s; value unchanged", call, var,
               opt == MFE_O_MAXSTEPS ? b : fmu_repr(b, v), rule);
    return 0;
  }
  if (m->s.opts[opt] == v) return 1;
  m->s.opts[opt] = v;
  if (opt != MFE_O_MAXSTEPS && fmu_state(f) == FMU_STEP) changed(m, L_TOP);
  return 1;
}

fmi2Status model_set_real(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
  fmi2Status st = fmi2OK;
  char b[40], b2[40];
  for (size_t i = 0; i < n; ++i) {
    fmi2ValueReference r = vr[i];
    if (r >= MFE_INPUT_VR0 && r < MFE_INPUT_VR0 + MFE_NU) { /* an input (the common case in a coupled run) */
      if (v[i] == m->s.R[r]) continue;                          /* the value it had: not a change */
      if (!isfinite(v[i])) {
        fmu_report(f, fmi2Error, "%s: input `%s` = %s is invalid: it must be a finite number (%s); value unchanged "
                   "(still %s)", fmu_call(f), MFE_VARS[r].name, fmu_repr(b, v[i]), MFE_VARS[r].unit, fmu_repr(b2, m->s.R[r]));
        st = fmi2Error;
        continue;
      }
      m->s.u[r - MFE_INPUT_VR0] = m->s.R[r] = v[i];
      changed(m, L_KIN);
      continue;
    }
    if (!settable(f, fmu_call(f), 'R', r, v[i])) {
      st = fmi2Error;
      continue;
    }
    if (RUNNING(f) && v[i] == m->s.R[r]) continue;
    const mfe_var_t *var = &MFE_VARS[r];
    int ok = var->kind == K_PARAM ? set_param(f, m, var->index, v[i])
                                  : set_option(f, m, fmu_call(f), var->index, v[i], var->name);
    if (!ok) st = fmi2Error;
    else if (var->kind == K_SOLVER) m->s.R[r] = v[i];
  }
  return st;
}

fmi2Status model_set_integer(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
  fmi2Status st = fmi2OK;
  for (size_t i = 0; i < n; ++i) {
    if (!settable(f, fmu_call(f), 'I', vr[i], v[i])) {
      st = fmi2Error;
      continue;
    }
    const mfe_var_t *var = &MFE_VARS[vr[i]];
    if (var->kind == K_METHOD) {
      if (v[i] < 0 || v[i] >= MFE_N_METHODS) {
        fmu_report(f, fmi2Error, "%s: parameter `solver_method` = %d is invalid: it must be one of %s; value "
                   "unchanged", fmu_call(f), v[i], MFE_METHOD_CHOICES);
        st = fmi2Error;
      } else if (v[i] != m->s.method) {
        m->s.method = v[i];
        miura_reset(m->ws); /* a new method starts the integrator over */
        bind(m);
        if (fmu_state(f) == FMU_STEP) changed(m, L_TOP);
      }
    } else if (!set_option(f, m, fmu_call(f), MFE_O_MAXSTEPS, v[i], var->name)) {
      st = fmi2Error;
    }
  }
  return st;
}

fmi2Status model_set_boolean(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
  (void)m; (void)v;
  for (size_t i = 0; i < n; ++i) not_of_type(f, fmu_call(f), "Boolean (this FMU has no Boolean variables)", vr[i], 0);
  return n ? fmi2Error : fmi2OK;
}

fmi2Status model_set_string(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
  (void)m; (void)v;
  for (size_t i = 0; i < n; ++i) not_of_type(f, fmu_call(f), "String (this FMU has no String variables)", vr[i], 0);
  return n ? fmi2Error : fmi2OK;
}

/* -- co-simulation ------------------------------------------------------------------------------------ */
static const char *step_error(model_t *m, int st, char *buf, size_t size) {
  if (st == MFE_ST_MAXSTEPS)
    snprintf(buf, size, "the maximum number of solver steps (max_steps = %d) was reached in this communication step (raise "
             "`max_steps`, or use solver_method = %s for stiff cases)", (int)m->s.opts[MFE_O_MAXSTEPS], MFE_STIFF_CHOICES);
  else if (st == MFE_ST_NONFINITE)
    snprintf(buf, size, "%s (check the parameters; the tube may have reached a singular configuration)", status_message(st));
  else
    snprintf(buf, size, "%s", status_message(st));
  return buf;
}

static void log_events(fmu_t *f, model_t *m, double t0, double t1) {
  double now[2 * MFE_NDOF];
  count_events(m, now);
  for (int i = 0; i < MFE_NDOF; ++i) {
    if (now[2 * i] > m->events[2 * i])
      fmu_note(f, "logEvents", "fold-through: half-cell %d passed the flat-folded state |theta| = pi/2 in the step from t = "
               "%.9g s to %.9g s (fold-throughs of it so far: %.0f)", i + 1, t0, t1, now[2 * i]);
    if (now[2 * i + 1] > m->events[2 * i + 1])
      fmu_note(f, "logEvents", "snap-through: theta of half-cell %d crossed 0 in the step from t = %.9g s to %.9g s (crossings "
               "so far: %.0f)", i + 1, t0, t1, now[2 * i + 1]);
  }
  memcpy(m->events, now, sizeof now);
}

/*
 * Early return (FMI 3.0 co-simulation with earlyReturnAllowed): when a fold- or snap-through indicator
 * (|theta_i| - pi/2, theta_i) changes sign over the step, the step ends at its first root instead. The root
 * is found on the same solution: every trial restores the workspace to the step's start and steps to the
 * trial time, which, for the adaptive methods, takes the same steps (they stop at the cap, not at the
 * trial time) and reads x there from their dense output; so the run that goes on from the event equals the
 * run without early return (RK4 divides its step at the trial time instead). The step ends on the far side
 * of the root (the Illinois bracket's end where the sign has changed), so the next step starts past it.
 */
static double indicator(const double *x, int k) {
  return k < MFE_NDOF ? fabs(x[k]) - HALF_PI : x[k - MFE_NDOF];
}

static int early_trial(model_t *m, const double *carry0, const double *x0, double t, double s, double cap, int restart) {
  miura_carry_set(m->ws, carry0);
  memcpy(m->s.x, x0, sizeof(double) * MFE_NX);
  return miura_cosim_step(m->ws, t, s, cap, restart);
}

/* after a step t -> t1 that succeeded: the time of the first indicator root in (t, t1); t1 if there is none
 * (the state left at t1); a negative value if a trial failed */
static double early_root(model_t *m, const double *carry0, const double *x0, double t, double t1, double cap, int restart) {
  static __thread double carry1[MFE_NCARRY];
  double x1[MFE_NX], best = t1;
  memcpy(x1, m->s.x, sizeof x1);
  miura_carry_get(m->ws, carry1);
  for (int k = 0; k < 2 * MFE_NDOF; ++k) {
    double ga = indicator(x0, k), gb = indicator(x1, k);
    if ((ga > 0) == (gb > 0)) continue;
    double sa = t, sb = best;
    if (best < t1) { /* the bracket ends at the earlier root found so far */
      if (early_trial(m, carry0, x0, t, sb, cap, restart)) return -1.0;
      gb = indicator(m->s.x, k);
      if ((ga > 0) == (gb > 0)) continue;
    }
    int side = 0;
    for (int it = 0; it < 200 && sb - sa > 1e-13 * fmax(1.0, fabs(sb)); ++it) {
      double s = sb - gb * (sb - sa) / (gb - ga);
      if (!(s > sa && s < sb)) s = 0.5 * (sa + sb);
      if (!(s > sa && s < sb)) break;
      if (early_trial(m, carry0, x0, t, s, cap, restart)) return -1.0;
      double g = indicator(m->s.x, k);
      if ((g > 0) == (ga > 0)) { sa = s; ga = g; if (side == -1) gb *= 0.5; side = -1; }
      else { sb = s; gb = g; if (side == 1) ga *= 0.5; side = 1; }
    }
    best = sb;
  }
  if (best == t1) {
    miura_carry_set(m->ws, carry1);
    memcpy(m->s.x, x1, sizeof x1);
  }
  return best; /* before t1 the caller steps there */
}

/* the queued step ends up to t_end reported to the host, the model showing the values at each meanwhile */
static void report_updates(fmu_t *f, model_t *m, double t_end) {
  int k = 0;
  if (!m->nq || !(m->queue[0].t <= t_end)) return;
  double x[MFE_NX];
  memcpy(x, m->s.x, sizeof x);
  for (; k < m->nq && m->queue[k].t <= t_end; ++k) {
    memcpy(m->s.x, m->queue[k].x, sizeof x);
    stale(m);
    fmu_intermediate_update(f, m->queue[k].t);
  }
  memcpy(m->s.x, x, sizeof x);
  stale(m);
  memmove(m->queue, m->queue + k, sizeof(*m->queue) * (size_t)(m->nq - k));
  m->nq -= k;
}

fmi2Status model_do_step(fmu_t *f, model_t *m, double tc, double h, double t1) {
  double t = fmu_time(f), t_stop = fmu_stop_time(f);
  int restart = m->s.changed;
  /* steps may run past t1 up to stopTime; after a change the step stops at t1 (a master that changed
   * something may well change it again) */
  double cap = restart || t1 >= t_stop ? t1 : t_stop;
  int early = fmu_early_return_allowed(f), updates = fmu_intermediate_wanted(f);
  static __thread double carry0[MFE_NCARRY];
  double x0[MFE_NX];
  if (early) {
    miura_carry_get(m->ws, carry0);
    memcpy(x0, m->s.x, sizeof x0);
  }
  if (restart) m->nq = 0; /* the look-ahead steps after t are dropped: they did not happen */
  int nq0 = m->nq;
  m->collecting = updates;
  int st = miura_cosim_step(m->ws, t, t1, cap, restart);
  m->collecting = 0;
  if (st) m->nq = nq0;
  if (!st && early) {
    double t_end = early_root(m, carry0, x0, t, t1, cap, restart);
    if (t_end < 0) { /* a trial failed where the whole step did not: go on from the whole step */
      m->nq = nq0;
      m->collecting = updates;
      early_trial(m, carry0, x0, t, t1, cap, restart);
      m->collecting = 0;
      t_end = t1;
    } else if (t_end < t1) { /* step to the root: the steps that covers it are the ones that happened */
      m->nq = nq0;
      m->collecting = updates;
      early_trial(m, carry0, x0, t, t_end, cap, restart);
      m->collecting = 0;
      fmu_return_early(f, t_end);
      t1 = t_end;
    }
  }
  if (st) {
    char buf[512];
    return fmu_report(f, fmi2Error, "%s from t = %.9g s with h = %.6g s failed: %s; the state is left at t = %.9g s", fmu_call(f),
                      tc, h, step_error(m, st, buf, sizeof buf), t);
  }
  m->s.changed = 0;
  stale(m);
  if (updates) report_updates(f, m, t1);
  if (fmu_logs(f, "logEvents")) log_events(f, m, t, t1);
  return fmi2OK;
}

/* -- Model Exchange ----------------------------------------------------------------------------------- */
void model_time_changed(fmu_t *f, model_t *m) { (void)f; (void)m; /* autonomous: x' depends on x, p, u only */ }

void model_get_states(fmu_t *f, model_t *m, fmi2Real x[]) {
  (void)f;
  memcpy(x, m->s.x, sizeof(double) * MFE_NX);
}

fmi2Status model_set_states(fmu_t *f, model_t *m, const fmi2Real x[]) {
  (void)f;
  if (memcmp(x, m->s.x, sizeof(double) * MFE_NX) == 0) return fmi2OK; /* the same state: what was computed holds */
  memcpy(m->s.x, x, sizeof(double) * MFE_NX);
  stale(m);
  return fmi2OK;
}

void model_nominals(fmu_t *f, model_t *m, fmi2Real x[]) {
  (void)f; (void)m;
  memcpy(x, MFE_NOMINALS, sizeof(double) * MFE_NX);
}

/* the derivatives at x into R's derivative slots: fmi2OK, or fmi2Discard and why (the host may retry
 * with a smaller step, FMI 2.0.4 section 2.1.3) */
static fmi2Status rates(fmu_t *f, model_t *m, const char *call) {
  if (m->rate_fresh) return fmi2OK;
  int i = outside_domain(m->s.x);
  if (i) {
    char b[40];
    return fmu_report(f, fmi2Discard, "%s at t = %.9g s: theta[%d] = %s rad is outside the model's domain |theta| < pi (a "
                      "half-cell folded over itself): the model is undefined there; retry with a smaller step", call,
                      fmu_time(f), i, fmu_repr(b, m->s.x[i - 1]));
  }
  int st = miura_rhs(m->ws, m->s.x, m->s.p, m->s.u, m->s.R + MFE_RATE_SLOT0);
  if (st)
    return fmu_report(f, fmi2Discard, "%s at t = %.9g s: the derivatives cannot be evaluated at this state: %s; retry with a "
                      "smaller step", call, fmu_time(f), status_message(st));
  m->rate_fresh = 1;
  return fmi2OK;
}

fmi2Status model_derivatives(fmu_t *f, model_t *m, fmi2Real dx[]) {
  fmi2Status st = rates(f, m, fmu_call(f));
  if (st) return st;
  memcpy(dx, m->s.R + MFE_RATE_SLOT0, sizeof(double) * MFE_NX);
  return fmi2OK;
}

fmi2Status model_event_indicators(fmu_t *f, model_t *m, fmi2Real z[]) {
  (void)f;
  for (int i = 0; i < MFE_NDOF; ++i) {
    z[2 * i] = fabs(m->s.x[i]) - HALF_PI; /* fold-through: > 0 beyond the flat-folded state */
    z[2 * i + 1] = m->s.x[i];             /* snap-through: theta_i changes sign */
  }
#if MFE_CONTACT_ANGLE >= 0
  double angle = param_value(m, MFE_CONTACT_ANGLE);
  for (int i = 0; i < MFE_NDOF; ++i) z[2 * MFE_NDOF + i] = fabs(m->s.x[i]) - angle; /* contact: > 0 while in it */
#endif
  return fmi2OK;
}

fmi2Status model_completed_step(fmu_t *f, model_t *m, fmi2Boolean *enter_event_mode) {
  (void)f; (void)m;
  *enter_event_mode = fmi2False; /* no step event: the events are the indicators' zero crossings */
  return fmi2OK;
}

fmi2Status model_event_update(fmu_t *f, model_t *m, fmi2EventInfo *info) {
  int before = folded_count(m);
  if (update_folded(m))
    fmu_note(f, "logEvents", "fold-through at t = %.9g s: %d half-cell(s) beyond the flat-folded state |theta| = pi/2 (%d "
             "before)", fmu_time(f), folded_count(m), before);
  info->newDiscreteStatesNeeded = fmi2False;
  info->terminateSimulation = fmi2False;
  info->nominalsOfContinuousStatesChanged = fmi2False;
  info->nextEventTimeDefined = fmi2False;
  return fmi2OK;
}

/* -- directional derivatives ---------------------------------------------------------------------------- */
/*
 * dz = (dz/du) du for unknowns z (the state derivatives der(x), the Real outputs) and knowns u (the
 * continuous states, the inputs): der(x) against the states is one forward sweep dF/dx v (miura_jtimes) at
 * the factor of M the last fmi2GetDerivatives left at this state; the inputs' part and the outputs come
 * from the generated sensitivities (miura_sensitivity: dF/du and the outputs' Jacobians), evaluated once
 * per state and reused until it changes. A known that appears twice adds its seeds.
 */
static int state_of(fmi2ValueReference vr) {
  for (int i = 0; i < MFE_NX; ++i)
    if (MFE_STATE_VRS[i] == (int)vr) return i;
  return -1;
}

/* the unknowns z (state derivatives, Real outputs) and knowns u (states, inputs) of a derivative product: 0, or
 * fmi2Error reported; *rates / *outputs: whether state derivatives / outputs are among the unknowns */
static fmi2Status product_args(fmu_t *f, const fmi2ValueReference z[], size_t nz, const fmi2ValueReference u[], size_t nu,
                               int *rate_rows, int *output_rows) {
  *rate_rows = *output_rows = 0;
  for (size_t i = 0; i < nz; ++i) {
    const mfe_var_t *var = z[i] < MFE_N_VARS ? &MFE_VARS[z[i]] : NULL;
    if (!var || (var->kind != K_RATE && var->kind != K_OUT))
      return fmu_report(f, fmi2Error, "%s: unknown %s (value reference %u) is not a state "
                        "derivative or a Real output: this FMU provides the directional derivatives of der(...) and of "
                        "its Real outputs (ModelStructure/Derivatives and Outputs); nothing was done", fmu_call(f),
                        var ? var->name : "(no such variable)", z[i]);
    if (var->kind == K_RATE) *rate_rows = 1;
    else *output_rows = 1;
  }
  for (size_t j = 0; j < nu; ++j) {
    const mfe_var_t *var = u[j] < MFE_N_VARS ? &MFE_VARS[u[j]] : NULL;
    if (!var || (state_of(u[j]) < 0 && var->kind != K_INPUT))
      return fmu_report(f, fmi2Error, "%s: known %s (value reference %u) is not a continuous state "
                        "or an input: this FMU provides the directional derivatives with respect to the states (theta[i], "
                        "omega[i], the energy accounts) and the inputs; nothing was done", fmu_call(f),
                        var ? var->name : "(no such variable)", u[j]);
  }
  return fmi2OK;
}

/* the outputs' Jacobians (miura_sensitivity) at x, once per state */
static fmi2Status sensitivities(fmu_t *f, model_t *m) {
  if (m->sens_fresh) return fmi2OK;
  int code = miura_sensitivity(m->ws, m->s.x, m->s.p, m->s.u, m->s.r, m->Ju, m->Yx, m->Yu, m->Dx);
  if (code)
    return fmu_report(f, fmi2Discard, "%s at t = %.9g s: the sensitivities cannot be evaluated "
                      "at this state: %s", fmu_call(f), fmu_time(f), status_message(code));
  m->sens_fresh = 1;
  return fmi2OK;
}

static fmi2Status domain_for_products(fmu_t *f, model_t *m) {
  int i = outside_domain(m->s.x);
  if (i)
    return fmu_report(f, fmi2Discard, "%s at t = %.9g s: theta[%d] is outside the model's domain "
                      "|theta| < pi; retry with a smaller step", fmu_call(f), fmu_time(f), i);
  return fmi2OK;
}

fmi2Status model_directional_derivative(fmu_t *f, model_t *m, const fmi2ValueReference z[], size_t nz,
                                        const fmi2ValueReference u[], size_t nu, const fmi2Real du[], fmi2Real dz[]) {
  double w[MFE_NU + 1] = {0}; /* the direction: v over the states (m->v), w over the inputs */
  int any_v = 0, any_w = 0, rate_rows, output_rows;
  fmi2Status st = product_args(f, z, nz, u, nu, &rate_rows, &output_rows);
  if (st) return st;
  memset(m->v, 0, sizeof m->v);
  for (size_t j = 0; j < nu; ++j) {
    int c = state_of(u[j]);
    if (c >= 0) m->v[c] += du[j], any_v = 1;
    else w[MFE_VARS[u[j]].index] += du[j], any_w = 1;
  }
  if ((any_v || any_w) && (st = domain_for_products(f, m))) return st;
  if (rate_rows && any_v) { /* dF/dx v: one forward sweep at the last derivatives' state and factor */
    st = rates(f, m, fmu_call(f)); /* leaves M's factor at x (nothing else factors M) */
    if (st) return st;
    int code = miura_jtimes(m->ws, m->s.x, m->s.p, m->s.u, m->s.R + MFE_RATE_SLOT0, m->v, m->Jv, 1);
    if (code)
      return fmu_report(f, fmi2Discard, "%s at t = %.9g s: the Jacobian's product cannot be "
                        "evaluated at this state: %s", fmu_call(f), fmu_time(f), status_message(code));
  }
  if (((rate_rows && any_w) || output_rows) && (any_v || any_w) && (st = sensitivities(f, m))) return st;
  for (size_t r = 0; r < nz; ++r) {
    const mfe_var_t *var = &MFE_VARS[z[r]];
    double sum = 0.0;
    if (var->kind == K_RATE) {
      int row = var->index;
      if (any_v) sum = m->Jv[row];
      if (any_w) for (int k = 0; k < MFE_NU; ++k) sum += m->Ju[row + (size_t)k * MFE_NX] * w[k];
    } else if (var->slot < MFE_NY) {
      int row = var->slot;
      if (any_v) for (int c = 0; c < MFE_NX; ++c) sum += m->Yx[row + (size_t)c * MFE_NY] * m->v[c];
      if (any_w) for (int k = 0; k < MFE_NU; ++k) sum += m->Yu[row + (size_t)k * MFE_NY] * w[k];
    } else {
      int row = var->slot - MFE_NY;
      if (any_v) for (int c = 0; c < MFE_NX; ++c) sum += m->Dx[row + (size_t)c * MFE_ND] * m->v[c];
    }
    dz[r] = sum;
  }
  return fmi2OK;
}

/*
 * The adjoint derivative (FMI 3.0): du_j = sum_i w_i dz_i/du_j, the transpose of the directional derivative.
 * The state derivatives' part is one reverse sweep (miura_vjp) at M's factor the derivatives left; the
 * outputs' part the transposed sensitivities (miura_sensitivity, once per state).
 */
fmi2Status model_adjoint_derivative(fmu_t *f, model_t *m, const fmi2ValueReference z[], size_t nz,
                                    const fmi2ValueReference u[], size_t nu, const fmi2Real w[], fmi2Real du[]) {
  double wx[MFE_NX] = {0}, wy[MFE_NY + MFE_ND + 1] = {0}, gx[MFE_NX] = {0}, gu[MFE_NU + 1] = {0};
  int rate_rows, output_rows, any_x = 0, any_y = 0;
  fmi2Status st = product_args(f, z, nz, u, nu, &rate_rows, &output_rows);
  if (st) return st;
  for (size_t r = 0; r < nz; ++r) {
    const mfe_var_t *var = &MFE_VARS[z[r]];
    if (var->kind == K_RATE) wx[var->index] += w[r], any_x = 1;
    else wy[var->slot] += w[r], any_y = 1;
  }
  if ((any_x || any_y) && nu && (st = domain_for_products(f, m))) return st;
  if (any_x && nu) { /* w' dF/d(x, u): one reverse sweep at the last derivatives' state and factor */
    double gx1[MFE_NX], gu1[MFE_NU + 1];
    st = rates(f, m, fmu_call(f));
    if (st) return st;
    int code = miura_vjp(m->ws, m->s.x, m->s.p, m->s.u, m->s.R + MFE_RATE_SLOT0, wx, gx1, gu1, 1);
    if (code)
      return fmu_report(f, fmi2Discard, "%s at t = %.9g s: the Jacobian's reverse product cannot be evaluated at this "
                        "state: %s", fmu_call(f), fmu_time(f), status_message(code));
    for (int c = 0; c < MFE_NX; ++c) gx[c] += gx1[c];
    for (int k = 0; k < MFE_NU; ++k) gu[k] += gu1[k];
  }
  if (any_y && nu) {
    if ((st = sensitivities(f, m))) return st;
    for (int c = 0; c < MFE_NX; ++c) {
      double sum = 0.0;
      for (int row = 0; row < MFE_NY; ++row) sum += m->Yx[row + (size_t)c * MFE_NY] * wy[row];
      for (int row = 0; row < MFE_ND; ++row) sum += m->Dx[row + (size_t)c * MFE_ND] * wy[MFE_NY + row];
      gx[c] += sum;
    }
    for (int k = 0; k < MFE_NU; ++k) {
      double sum = 0.0;
      for (int row = 0; row < MFE_NY; ++row) sum += m->Yu[row + (size_t)k * MFE_NY] * wy[row];
      gu[k] += sum;
    }
  }
  for (size_t j = 0; j < nu; ++j) {
    int c = state_of(u[j]);
    du[j] = c >= 0 ? gx[c] : gu[MFE_VARS[u[j]].index];
  }
  return fmi2OK;
}

/* -- the snapshot ----------------------------------------------------------------------------------------- */
size_t model_snapshot_bytes(void) { return sizeof(snapshot_t); }

void model_save(fmu_t *f, model_t *m, void *snapshot) {
  (void)f;
  snapshot_t *out = (snapshot_t *)snapshot;
  *out = m->s;
  out->n_carry = MFE_NCARRY;
  out->n_x = MFE_NX;
  miura_carry_get(m->ws, out->carry);
}

int model_snapshot_valid(const void *snapshot) {
  snapshot_t s;
  memcpy(&s, snapshot, sizeof s);
  return s.n_carry == MFE_NCARRY && s.n_x == MFE_NX && s.method >= 0 && s.method < MFE_N_METHODS;
}

void model_restore(fmu_t *f, model_t *m, const void *snapshot) {
  (void)f;
  memcpy(&m->s, snapshot, sizeof m->s);
  m->nq = 0; /* the steps not yet reported belong to another history */
  miura_carry_set(m->ws, m->s.carry);
  bind(m);
  stale(m); /* the outputs are functions of (x, p, u, r): evaluated again, bit for bit */
  count_events(m, m->events);
}
