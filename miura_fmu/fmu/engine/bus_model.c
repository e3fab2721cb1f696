/*
 * The rigid spacecraft bus as a model of the FMI 2.0 layer (model.h): BusBody, co-simulation only.
 *
 *     M_b v' = force + thrust
 *
 * The same FMU as the pythonfmu script miura_fmu/fmu/bus.py with its status shim: the same variables and
 * value references (registration order), start values, units, rules, messages and arithmetic:
 *
 * - force and thrust are held over a step, so a step of h is exact: v += h (force + thrust) / M_b; the
 *   thrust acts in the steps that start in [thrust_t0, thrust_t1) (to 1e-12 s); impulse_* is its time
 *   integral; acc_* = (force + thrust) / M_b is the acceleration over the last step (0 before the first);
 * - an invalid value (not finite, M_b <= 0, an output, an unknown value reference, a type this FMU does
 *   not have) is refused with fmi2Error and a logged message that names the variable, the value and
 *   what is valid; the value stays as it was.
 */
#ifdef _WIN32
#define __USE_MINGW_ANSI_STDIO 1
#endif
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi2_common.h"
#include "model.h"

/* the variables (bus.py: PARAMETERS, INPUTS, OUTPUTS in registration order) */
enum { M_B, THRUST_X, THRUST_Y, THRUST_T0, THRUST_T1, FORCE_X, FORCE_Y, V_X, V_Y, ACC_X, ACC_Y, IMPULSE_X, IMPULSE_Y,
       N_VARS };
enum { K_PARAM, K_INPUT, K_OUTPUT };
static const struct { const char *name; int kind; double start; const char *unit; } VARS[N_VARS] = {
    {"M_b", K_PARAM, 0.5, "kg"},        {"thrust_x", K_PARAM, 0.0, "N"},  {"thrust_y", K_PARAM, 0.0, "N"},
    {"thrust_t0", K_PARAM, 0.0, "s"},   {"thrust_t1", K_PARAM, 0.0, "s"}, {"force_x", K_INPUT, 0.0, "N"},
    {"force_y", K_INPUT, 0.0, "N"},     {"v_x", K_OUTPUT, 0.0, "m/s"},    {"v_y", K_OUTPUT, 0.0, "m/s"},
    {"acc_x", K_OUTPUT, 0.0, "m/s2"},   {"acc_y", K_OUTPUT, 0.0, "m/s2"}, {"impulse_x", K_OUTPUT, 0.0, "N.s"},
    {"impulse_y", K_OUTPUT, 0.0, "N.s"},
};

struct model {
  double x[N_VARS];
};

/* Python's repr of a list of value references: [5, 7] */
static const char *vr_list(char *out, size_t size, const fmi2ValueReference vr[], size_t n) {
  size_t k = (size_t)snprintf(out, size, "[");
  for (size_t i = 0; i < n && k + 16 < size; ++i) k += (size_t)snprintf(out + k, size - k, i ? ", %u" : "%u", vr[i]);
  if (k + 2 < size) snprintf(out + k, size - k, "]");
  return out;
}

model_t *model_new(fmu_t *f) {
  model_t *m = (model_t *)fmu_alloc(f, sizeof(model_t));
  if (m) model_reset(f, m);
  return m;
}

void model_free(fmu_t *f, model_t *m) { fmu_release(f, m); }

fmi2Status model_reset(fmu_t *f, model_t *m) {
  (void)f;
  for (int k = 0; k < N_VARS; ++k) m->x[k] = VARS[k].start;
  return fmi2OK;
}

fmi2Status model_exit_initialization(fmu_t *f, model_t *m) { (void)f; (void)m; return fmi2OK; }
void model_logging_changed(fmu_t *f, model_t *m) { (void)f; (void)m; }

/* every value reference known, else report the first unknown one (nothing is done) */
static int known(fmu_t *f, const char *call, const fmi2ValueReference vr[], size_t n) {
  for (size_t i = 0; i < n; ++i)
    if (vr[i] >= N_VARS) {
      fmu_report(f, fmi2Error, "%s: value reference %u is unknown: this FMU's value references are 0 .. %d; nothing was done",
                 call, vr[i], N_VARS - 1);
      return 0;
    }
  return 1;
}

/* a type this FMU has no variables of: an empty request is valid, any other is refused */
static fmi2Status no_such_type(fmu_t *f, const char *call, const char *kind, const fmi2ValueReference vr[], size_t n) {
  if (!n) return fmi2OK;
  char list[512];
  return fmu_report(f, fmi2Error, "%s: this FMU has no %s variables (value references %s): its variables are Real; nothing "
                    "was done", call, kind, vr_list(list, sizeof list, vr, n));
}

fmi2Status model_get_real(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
  int ok = known(f, fmu_call(f), vr, n);
  for (size_t i = 0; i < n; ++i) v[i] = ok ? m->x[vr[i]] : 0.0;
  return ok ? fmi2OK : fmi2Error;
}

fmi2Status model_get_integer(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
  (void)m;
  for (size_t i = 0; i < n; ++i) v[i] = 0;
  return no_such_type(f, fmu_call(f), "Integer", vr, n);
}

fmi2Status model_get_boolean(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
  (void)m;
  for (size_t i = 0; i < n; ++i) v[i] = 0;
  return no_such_type(f, fmu_call(f), "Boolean", vr, n);
}

fmi2Status model_get_string(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
  (void)m;
  for (size_t i = 0; i < n; ++i) v[i] = "";
  return no_such_type(f, fmu_call(f), "String", vr, n);
}

/* bus.py's _set: outputs cannot be set; every value must be finite; M_b > 0 */
static int set_one(fmu_t *f, model_t *m, fmi2ValueReference k, double v) {
  char r[40], r2[40];
  const char *name = VARS[k].name;
  double old = m->x[k];
  if (VARS[k].kind == K_OUTPUT) {
    fmu_report(f, fmi2Error, "%s: `%s` is an output and cannot be set (got %s); value unchanged", fmu_call(f), name,
               fmu_repr(r, v));
    return 0;
  }
  if (!isfinite(v)) {
    fmu_report(f, fmi2Error, "%s: `%s` = %s is invalid: it must be a finite number (%s); value unchanged (still %s)",
               fmu_call(f), name, fmu_repr(r, v), VARS[k].unit, fmu_repr(r2, old));
    return 0;
  }
  if (k == M_B && v <= 0.0) {
    fmu_report(f, fmi2Error, "%s: parameter `M_b` = %s is invalid: the mass of the bus must be > 0 (kg); value "
               "unchanged (still %s)", fmu_call(f), fmu_repr(r, v), fmu_repr(r2, old));
    return 0;
  }
  m->x[k] = v;
  return 1;
}

fmi2Status model_set_real(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
  if (!known(f, fmu_call(f), vr, n)) return fmi2Error;
  fmi2Status st = fmi2OK;
  for (size_t i = 0; i < n; ++i)
    if (!set_one(f, m, vr[i], v[i])) st = fmi2Error;
  return st;
}

fmi2Status model_set_integer(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
  (void)m; (void)v;
  return no_such_type(f, fmu_call(f), "Integer", vr, n);
}

fmi2Status model_set_boolean(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
  (void)m; (void)v;
  return no_such_type(f, fmu_call(f), "Boolean", vr, n);
}

fmi2Status model_set_string(fmu_t *f, model_t *m, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
  (void)m; (void)v;
  return no_such_type(f, fmu_call(f), "String", vr, n);
}

fmi2Status model_do_step(fmu_t *f, model_t *m, double tc, double h, double t1) {
  (void)f; (void)t1;
  double *x = m->x;
  double ts = tc + 1e-12;
  int on = x[THRUST_T0] <= ts && ts < x[THRUST_T1];
  double tx = on ? x[THRUST_X] : 0.0, ty = on ? x[THRUST_Y] : 0.0;
  x[ACC_X] = (x[FORCE_X] + tx) / x[M_B];
  x[ACC_Y] = (x[FORCE_Y] + ty) / x[M_B];
  x[V_X] += h * x[ACC_X];
  x[V_Y] += h * x[ACC_Y];
  x[IMPULSE_X] += h * tx;
  x[IMPULSE_Y] += h * ty;
  return fmi2OK;
}

size_t model_snapshot_bytes(void) { return sizeof(double) * N_VARS; }
void model_save(fmu_t *f, model_t *m, void *snapshot) { (void)f; memcpy(snapshot, m->x, sizeof m->x); }
int model_snapshot_valid(const void *snapshot) { (void)snapshot; return 1; }
void model_restore(fmu_t *f, model_t *m, const void *snapshot) { (void)f; memcpy(m->x, snapshot, sizeof m->x); }
