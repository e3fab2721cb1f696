/*
 * The core of the FMI layers (fmu_core.h): the services to the model, the LogCategories, time and the
 * communication points, the refusal of a call in the wrong state, and the FMU states (handles registered
 * per instance, the snapshot of the model and the layer, the serialized envelope of fmi2_common.h).
 * Messages name the call being served (f->call) and the standard's words of the instance's version.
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

#define STATE_MAGIC MODEL_STATE_MAGIC /* 8 characters: the model's serialized states */

/* what the layer saves with an FMU state beside the model's snapshot: time and the FMI state */
typedef struct {
  double t, t0, t_stop;
  int32_t fmi_state, type, version, pad;
} layer_state_t;
#define MODEL_BYTES model_snapshot_bytes()
#define SNAPSHOT_BYTES (model_snapshot_bytes() + sizeof(layer_state_t))

/* -- services to the model ---------------------------------------------------------------------------- */
int fmu_category_index(const char *name) {
  for (int i = 0; i < MODEL_N_CATEGORIES; ++i)
    if (!strcmp(MODEL_CATEGORY_NAMES[i], name)) return i;
  return -1;
}

static void say(const fmu_t *f, int status, const char *category, const char *fmt, va_list ap) {
  char raw[2048], msg[2048];
  vsnprintf(raw, sizeof raw, fmt, ap);
  fmu_no_percent(msg, sizeof msg, raw);
  if (f->emit && f->logger) f->emit(f, status, category, msg);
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
  int i = fmu_category_index(category);
  return i >= 0 && (f->categories & (1u << i));
}

void fmu_note(const fmu_t *f, const char *category, const char *fmt, ...) {
  if (!fmu_logs(f, category)) return;
  va_list ap;
  va_start(ap, fmt);
  say(f, 0, category, fmt, ap);
  va_end(ap);
}

void *fmu_alloc(const fmu_t *f, size_t n) {
  void *p = f && f->allocate ? f->allocate(1, n) : calloc(1, n);
  if (p) memset(p, 0, n);
  return p;
}

void fmu_release(const fmu_t *f, void *p) {
  if (!p) return;
  if (f && f->allocate && f->deallocate) f->deallocate(p);
  else free(p);
}

int fmu_type(const fmu_t *f) { return f->type; }
int fmu_state(const fmu_t *f) { return f->state; }
double fmu_time(const fmu_t *f) { return f->t; }
double fmu_stop_time(const fmu_t *f) { return f->t_stop; }
const char *fmu_call(const fmu_t *f) { return f->call ? f->call : "?"; }
const char *fmu_api(const fmu_t *f) { return f->version == 3 ? "fmi3" : "fmi2"; }
int fmu_early_return_allowed(const fmu_t *f) { return f->early_return; }
void fmu_return_early(fmu_t *f, double t) { f->returned_at = t; }
int fmu_intermediate_wanted(const fmu_t *f) { return f->update && f->intermediate_update; }
void fmu_intermediate_update(fmu_t *f, double t) {
  if (!fmu_intermediate_wanted(f)) return;
  const char *call = f->call;
  f->in_update = 1;
  f->update(f, t);
  f->in_update = 0;
  f->call = call;
}

/* -- instances --------------------------------------------------------------------------------------------- */
fmu_t *fmu_core_new(const fmu_t *probe) {
  fmu_t *f = (fmu_t *)fmu_alloc(probe, sizeof(fmu_t));
  if (!f) {
    fmu_report(probe, fmi2Error, "%s: out of memory", fmu_call(probe));
    return NULL;
  }
  *f = *probe;
  f->state = FMU_INSTANTIATED;
  fmu_set_time(f, 0.0);
  fmu_set_stop(f, INFINITY);
  f->m = model_new(f);
  if (!f->m) {
    fmu_report(probe, fmi2Error, "%s: the model's start state cannot be evaluated, or memory ran out; no instance was made",
               fmu_call(probe));
    fmu_release(probe, f);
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

void fmu_core_free(fmu_t *f) {
  free_states(f);
  model_free(f, f->m);
  fmu_t owner = *f;
  fmu_release(&owner, f);
}

int fmu_core_logging(fmu_t *f, int on, size_t n, const char *const cats[]) {
  if (n && !cats) return fmu_report(f, fmi2Error, "%s: nCategories = %zu but categories is NULL; nothing was done", f->call, n);
  unsigned mask = 0;
  int errors = n == 0;
  for (size_t i = 0; i < n; ++i) {
    int k = cats[i] ? fmu_category_index(cats[i]) : -1;
    if (k < 0)
      return fmu_report(f, fmi2Error, "%s: category %s is not one of this FMU's LogCategories (%s); nothing was done",
                        f->call, cats[i] ? cats[i] : "(null)", MODEL_LOG_CATEGORIES);
    mask |= 1u << k;
    if (!strcmp(cats[i], "logStatusError") || !strcmp(cats[i], "logAll")) errors = 1;
  }
  if (n == 0) mask = (1u << MODEL_N_CATEGORIES) - 1;
  int all = fmu_category_index("logAll");
  if (all >= 0 && (mask & (1u << all))) mask = (1u << MODEL_N_CATEGORIES) - 1;
  unsigned before = f->categories;
  f->categories = on ? (f->categories | mask) : (f->categories & ~mask);
  if (errors) f->quiet = !on;
  if (f->categories != before) model_logging_changed(f, f->m);
  return 0;
}

/* -- time ------------------------------------------------------------------------------------------------ */
void fmu_set_time(fmu_t *f, double t) {
  f->t = t;
  f->t_tol = 1e-9 * fmax(1.0, fabs(t));
}

void fmu_set_stop(fmu_t *f, double t_stop) {
  f->t_stop = t_stop;
  double tol = isfinite(t_stop) ? 1e-9 * fmax(1.0, fabs(t_stop)) : 0.0;
  f->snap_lo = t_stop - tol;
  f->snap_hi = t_stop + tol;
}

int fmu_core_experiment(fmu_t *f, double t0, int stop_defined, double t1) {
  char b[40];
  if (!isfinite(t0))
    return fmu_report(f, fmi2Error, "%s: startTime = %s is invalid: it must be a finite number of seconds; nothing was done",
                      f->call, fmu_repr(b, t0));
  double t_stop = stop_defined ? t1 : INFINITY;
  if (!(t_stop > t0)) t_stop = INFINITY; /* NaN, or not after the start: no limit (the master's own business) */
  f->t0 = t0;
  fmu_set_time(f, t0);
  fmu_set_stop(f, t_stop);
  return 0;
}

void fmu_core_reset(fmu_t *f) {
  f->state = FMU_INSTANTIATED;
  f->t0 = 0.0;
  fmu_set_time(f, 0.0);
  fmu_set_stop(f, INFINITY);
  model_reset(f, f->m); /* the start values, as a new instance (the FMU states stay live) */
}

/* the states of each interface type */
#define CS_STATES (FMU_B(FMU_INSTANTIATED) | FMU_B(FMU_INIT) | FMU_B(FMU_STEP) | FMU_B(FMU_TERMINATED))
#define ME_ALL (FMU_B(FMU_INSTANTIATED) | FMU_B(FMU_INIT) | FMU_B(FMU_EVENT) | FMU_B(FMU_CONTINUOUS) | FMU_B(FMU_TERMINATED))

int fmu_core_refused(fmu_t *f, int mask) {
  char msg[1024];
  mask &= f->type == 0 ? ME_ALL : CS_STATES;
  if (!fmu_refusal_v(msg, sizeof msg, f->call, f->state, mask, f->version)) return 0;
  fmu_report(f, fmi2Error, "%s", msg);
  return 1;
}

int fmu_core_step_check(fmu_t *f, double tc, double h, double *t1) {
  double t = f->t;
  char b[40], b2[40];
  if (!(isfinite(h) && h > 0.0))
    return fmu_report(f, fmi2Error, "%s: communicationStepSize = %s is invalid: FMI %s requires a finite number of seconds "
                      "> 0; nothing was done (the FMU stays at t = %s s)", f->call, fmu_repr(b, h),
                      f->version == 3 ? "3.0" : "2.0", fmu_repr(b2, t));
  if (!(fabs(tc - t) <= f->t_tol))
    return fmu_report(f, fmi2Error, "%s: currentCommunicationPoint = %s s does not match the FMU's time t = %s s (the end of "
                      "the last step, or the time of a state set with %s): the FMU cannot jump in time; call %s from the "
                      "FMU's time (to 1e-9 relative), or restore an FMU state; nothing was done", f->call, fmu_repr(b, tc),
                      fmu_repr(b2, t), f->version == 3 ? "fmi3SetFMUState" : "fmi2SetFMUstate", f->call);
  *t1 = tc + h;
  if (f->snap_lo <= *t1 && *t1 <= f->snap_hi && t < f->t_stop) *t1 = f->t_stop; /* the last step ends at stopTime */
  return 0;
}

/* -- FMU states ------------------------------------------------------------------------------------------ */
static const char *state_type(const fmu_t *f) { return f->version == 3 ? "fmi3FMUState" : "fmi2FMUstate"; }

static void save(fmu_t *f, void *buf) {
  model_save(f, f->m, buf);
  layer_state_t ls = {f->t, f->t0, f->t_stop, f->state, (int32_t)f->type, f->version, 0};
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

static fmu_handle_t *live(fmu_t *f, const void *s) {
  fmu_handle_t *h = fmu_find(f->states, s);
  if (!h) fmu_report(f, fmi2Error, FMU_LIVE_MESSAGE, f->call, s);
  return h;
}

static const char *type_name(int type) { return type == 0 ? "Model Exchange" : "co-simulation"; }

int fmu_core_get_state(fmu_t *f, void **s) {
  if (!s) return fmu_report(f, fmi2Error, "%s: the FMUstate argument is NULL: pass the address of an %s", f->call, state_type(f));
  fmu_handle_t *h = NULL;
  if (*s) {
    h = fmu_find(f->states, *s);
    if (!h) return fmu_report(f, fmi2Error, "%s: *FMUstate = %p is neither NULL nor a live FMU state of this instance (to "
                              "update a state in place pass one of its own); nothing was done", f->call, *s);
  } else if (!(h = new_handle(f))) {
    return fmu_report(f, fmi2Error, "%s: out of memory", f->call);
  }
  save(f, h->data);
  h->fmi_state = f->state;
  *s = (void *)h->id;
  return 0;
}

int fmu_core_set_state(fmu_t *f, const void *s) {
  fmu_handle_t *h = live(f, s);
  if (!h) return fmi2Error;
  layer_state_t ls;
  memcpy(&ls, (const char *)h->data + MODEL_BYTES, sizeof ls);
  if (ls.type != (int32_t)f->type)
    return fmu_report(f, fmi2Error, "%s: the state was saved by a %s instance and this is a %s instance; nothing was done",
                      f->call, type_name(ls.type), type_name(f->type));
  f->state = ls.fmi_state;
  f->t0 = ls.t0;
  fmu_set_time(f, ls.t);
  fmu_set_stop(f, ls.t_stop);
  model_restore(f, f->m, h->data);
  return 0;
}

int fmu_core_free_state(fmu_t *f, void **s) {
  if (!s) return fmu_report(f, fmi2Error, "%s: the FMUstate argument is NULL: pass the address of an %s", f->call, state_type(f));
  if (!*s) return 0; /* a NULL state: the call is ignored (FMI 2.0.4, 2.1.8; FMI 3.0.2, 2.2.6.4) */
  fmu_handle_t *h = live(f, *s);
  if (!h) return fmi2Error;
  fmu_unlink(&f->states, h);
  fmu_release(f, h->data);
  fmu_release(f, h);
  *s = NULL;
  return 0;
}

int fmu_core_state_size(fmu_t *f, const void *s, size_t *size) {
  if (!live(f, s)) return fmi2Error;
  if (!size) return fmu_report(f, fmi2Error, "%s: the size argument is NULL", f->call);
  *size = FMU_HEADER + SNAPSHOT_BYTES;
  return 0;
}

int fmu_core_serialize(fmu_t *f, const void *s, char *b, size_t size) {
  fmu_handle_t *h = live(f, s);
  if (!h) return fmi2Error;
  if (!b || size < FMU_HEADER + SNAPSHOT_BYTES)
    return fmu_report(f, fmi2Error, "%s: the buffer of %zu bytes is too small: this state takes %zu bytes (%s); nothing was "
                      "written", f->call, b ? size : (size_t)0, (size_t)(FMU_HEADER + SNAPSHOT_BYTES),
                      f->version == 3 ? "fmi3SerializedFMUStateSize" : "fmi2SerializedFMUstateSize");
  memcpy(b + FMU_HEADER, h->data, SNAPSHOT_BYTES);
  fmu_seal(b, STATE_MAGIC, MODEL_GUID, (uint32_t)h->fmi_state, SNAPSHOT_BYTES);
  return 0;
}

int fmu_core_deserialize(fmu_t *f, const char *b, size_t size, void **s) {
  if (!s) return fmu_report(f, fmi2Error, "%s: the FMUstate argument is NULL: pass the address of an %s", f->call, state_type(f));
  char msg[512];
  uint32_t fs;
  size_t n;
  if (fmu_unseal(f->call, b, size, STATE_MAGIC, MODEL_GUID, SNAPSHOT_BYTES, MODEL_MODEL_EXCHANGE ? FMU_LAST_STATE : FMU_TERMINATED,
                 &fs, &n, msg, sizeof msg))
    return fmu_report(f, fmi2Error, "%s", msg);
  layer_state_t ls;
  memcpy(&ls, b + FMU_HEADER + MODEL_BYTES, sizeof ls);
  if ((uint32_t)ls.fmi_state != fs || !model_snapshot_valid(b + FMU_HEADER) ||
      !(ls.type == 1 || (MODEL_MODEL_EXCHANGE && ls.type == 0)))
    return fmu_report(f, fmi2Error, "%s: the state's bytes are corrupted (checksum mismatch); nothing was done", f->call);
  if (ls.version != f->version)
    return fmu_report(f, fmi2Error, "%s: the state was saved by an FMI %d.0 instance and this is an FMI %d.0 instance; "
                      "nothing was done", f->call, ls.version, f->version);
  fmu_handle_t *h = new_handle(f);
  if (!h) return fmu_report(f, fmi2Error, "%s: out of memory", f->call);
  memcpy(h->data, b + FMU_HEADER, SNAPSHOT_BYTES);
  h->fmi_state = (int)fs;
  *s = (void *)h->id;
  return 0;
}
