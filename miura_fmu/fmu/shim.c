/*
 * FMI 2.0 co-simulation status shim around the pythonfmu 0.7.0 export library.
 *
 * pythonfmu's C wrapper can only say fmi2OK, fmi2Discard (do_step returned False) or fmi2Fatal (a
 * Python exception), and it drops the slave's log messages unless debug logging is on. This shim is
 * the FMU's binary (binaries/<platform>/<modelIdentifier>.so); it loads the pythonfmu library
 * (pythonfmu-export.so next to it), forwards every FMI call, and gives the Python slave two calls
 * through ctypes, valid during the FMI call being served on the calling thread:
 *
 *     miura_shim_log(status, category, message)   log to the host's logger, whatever loggingOn is
 *     miura_shim_status(status)                   the FMI call returns at least this status
 *
 * so an invalid fmi2SetReal or a failed fmi2DoStep returns fmi2Error with a visible message, and the
 * host survives. The shim knows nothing of the model. What pythonfmu cannot do safely it does itself,
 * tracking the co-simulation state from the calls' outcomes (FMI 2.0.4 section 4.2.4):
 *
 * - fmi2GetTypesPlatform, fmi2GetVersion answer without loading pythonfmu's library;
 * - without Python in the process (a plain C host) fmi2Instantiate returns NULL with a message naming the
 *   Python it needs and pointing to the native FMU, instead of failing to load pythonfmu's library;
 * - pythonfmu's double release of its interpreter state at exit is avoided (see sym());
 * - fmi2Instantiate refuses a GUID that is not this build's (MIURA_GUID, compiled in) and a library
 *   that cannot be loaded, with a message, returning NULL;
 * - fmi2Get* is refused in Instantiated (variables are read from Initialization Mode on);
 * - FMU states are handles of the shim, registered per instance, that the master holds as serial
 *   numbers (never reused): a freed, foreign or made-up pointer is refused (it is compared, never
 *   dereferenced); the states left are freed with the instance;
 * - serialized states are an envelope (magic, version, the FMI state, the payload's length, an FNV-1a
 *   checksum and the build's GUID) around pythonfmu's bytes: truncated, corrupted or foreign bytes are
 *   refused before they reach Python (pythonfmu turns a failed decoding into fmi2Fatal);
 * - what the FMU does not provide (fmi2CancelStep, directional and input/output derivatives) is refused,
 *   and the status inquiries fmi2Get*Status answer fmi2Discard (no asynchronous step is ever pending).
 *
 * Every refusal is fmi2Error with a message that names the call, whatever loggingOn says.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h" /* the standard's header, as FMPy ships it (fmpy/c-code) */
#include "fmi2_common.h"   /* the FMI layer's states, refusals, handle registry and serialized envelope */

#define API __attribute__((visibility("default")))
#ifndef PY_NEEDED
#define PY_NEEDED "the Python the FMU was built with"
#endif
#ifndef MIURA_GUID
#define MIURA_GUID ""
#endif
/* the capability flags of the modelDescription (1: true) */
#ifndef MIURA_CAN_GET_AND_SET_STATE
#define MIURA_CAN_GET_AND_SET_STATE 1
#endif
#ifndef MIURA_CAN_SERIALIZE_STATE
#define MIURA_CAN_SERIALIZE_STATE 1
#endif
/* the LogCategories of the modelDescription, comma-separated (fmi2SetDebugLogging refuses others) */
#ifndef MIURA_LOG_CATEGORIES
#define MIURA_LOG_CATEGORIES "logStatusWarning,logStatusDiscard,logStatusError,logStatusFatal,logAll"
#endif

/* the standard's types (fmi2Functions.h declares every function this file defines, with its prototype) */
typedef fmi2Component C;
typedef fmi2ValueReference VR;
typedef fmi2Status St;
typedef fmi2CallbackFunctions callbacks_t;

/* the co-simulation states the FMU can be in (fmi2_common.h; it never enters stepInProgress, stepFailed,
 * stepCanceled, error or fatal: a refused call leaves the state as it was) */
enum { S_INSTANTIATED = FMU_INSTANTIATED, S_INIT = FMU_INIT, S_STEP = FMU_STEP, S_TERMINATED = FMU_TERMINATED };
#define STATE_NAME FMU_STATE_NAME

/* an FMU state: the layer's handle, its data pythonfmu's state */
typedef fmu_handle_t handle_t;

typedef struct {
  void *inner;
  callbacks_t cb;
  char name[256];
  int state;
  int quiet;        /* the master switched the error messages off (fmi2SetDebugLogging) */
  int events;       /* logEvents is on (loggingOn at fmi2Instantiate, or fmi2SetDebugLogging) */
  handle_t *states; /* the live FMU states of this instance */
} comp_t;

static void *lib = NULL;
static __thread comp_t *current = NULL;
static __thread int pending = 0;

/* Python in this process? pythonfmu's library takes the interpreter's symbols from the global scope (it
 * links no libpython): a host without them (a plain C program) cannot load it */
static int python_present(void) {
  return dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL && dlsym(RTLD_DEFAULT, "_Py_NoneStruct") != NULL;
}

extern int __cxa_atexit(void (*)(void *), void *, void *);

static void *sym(const char *name) {
  if (!lib) {
    Dl_info info;
    char path[4096];
    if (!python_present() || !dladdr((void *)&sym, &info) || !info.dli_fname) return NULL;
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    if (slash) slash[1] = '\0'; else path[0] = '\0';
    strncat(path, "pythonfmu-export.so", sizeof path - strlen(path) - 1);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (!lib) return NULL;
    /* pythonfmu 0.7.0's teardown releases its static interpreter state twice at exit (a static destructor,
     * then its library destructor on the freed block: a write into freed heap that can abort the host
     * later, docs/fmu.md). Its own finalizePythonInterpreter, registered after its static's destructor,
     * runs first at exit() and empties the state, so the second release finds nothing. The library is
     * loaded NODELETE: the handler is only ever called at exit(). */
    void (*finalize)(void *) = (void (*)(void *))dlsym(lib, "finalizePythonInterpreter");
    if (finalize) __cxa_atexit(finalize, NULL, NULL);
  }
  return dlsym(lib, name);
}

API void miura_shim_log(int status, const char *category, const char *message) {
  comp_t *c = current;
  if (c && c->cb.logger && !c->quiet) c->cb.logger(c->cb.componentEnvironment, c->name, status, category, message);
}

/* the engine's logger (fmi2CallbackLogger): its messages go to the host's logger of the instance whose call
 * is being served; logEvents as the master switched it, the others unless it switched errors off */
API void miura_shim_logger(void *env, const char *instance, int status, const char *category, const char *message, ...) {
  (void)env; (void)instance;
  comp_t *c = current;
  if (!c || !c->cb.logger || !category) return;
  if (strcmp(category, "logEvents") == 0 ? !c->events : c->quiet) return;
  c->cb.logger(c->cb.componentEnvironment, c->name, status, category, message);
}

API void miura_shim_status(int status) {
  if (status > pending) pending = status;
}

/* log `fmt` as fmi2Error (or `status`) of instance w, whatever loggingOn is; return the status */
static St report(const comp_t *w, St status, const char *fmt, ...) {
  char raw[1024], msg[1024];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(raw, sizeof raw, fmt, ap);
  va_end(ap);
  fmu_no_percent(msg, sizeof msg, raw);
  if (w && w->cb.logger && !w->quiet)
    w->cb.logger(w->cb.componentEnvironment, w->name, status, status == 2 ? "logStatusDiscard" : "logStatusError", msg);
  return status;
}

#define ENTER(c) comp_t *w_ = (comp_t *)(c); comp_t *prev_ = current; current = w_; pending = 0
#define LEAVE(st) do { int s_ = (int)(st); current = prev_; if (pending > s_) s_ = pending; pending = 0; return (St)s_; } while (0)
#define INNER(name, ...) ((St(*)())sym(#name))(__VA_ARGS__)
#define NOINST(c) do { if (!(c)) return fmi2Error; } while (0)
#define ARRAYS(call, n, vr, v) do { if ((n) && (!(vr) || !(v))) LEAVE(report(w_, 3, FMU_ARRAYS_MESSAGE, call, (size_t)(n))); \
  } while (0)

API const char *fmi2GetTypesPlatform(void) { return "default"; }
API const char *fmi2GetVersion(void) { return "2.0"; }

API C fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources, const callbacks_t *cb,
                      fmi2Boolean visible, fmi2Boolean loggingOn) {
  comp_t probe = {0};
  if (cb) probe.cb = *cb;
  snprintf(probe.name, sizeof probe.name, "%s", name ? name : "");
  if (type != 1) {
    report(&probe, 3, "fmi2Instantiate: fmuType = %d is invalid: this FMU is a co-simulation FMU (fmi2CoSimulation = 1)", type);
    return NULL;
  }
  if (MIURA_GUID[0] && (!guid || strcmp(guid, MIURA_GUID) != 0)) {
    report(&probe, 3, "fmi2Instantiate: fmuGUID = %s is not this FMU's (%s): the modelDescription.xml the host read "
           "belongs to another build", guid ? guid : "(null)", MIURA_GUID);
    return NULL;
  }
  void *(*inst)(const char *, int, const char *, const char *, const callbacks_t *, int, int) =
      (void *(*)(const char *, int, const char *, const char *, const callbacks_t *, int, int))sym("fmi2Instantiate");
  if (!inst) {
    if (!python_present())
      report(&probe, 3, "fmi2Instantiate: this is the pythonfmu FMU: it runs only in a process that already has Python in it ("
             PY_NEEDED "), such as FMPy's, and this host has no Python interpreter; use the native FMU (build_fmu.py "
             "--native), which needs no Python, in this host");
    else
      report(&probe, 3, "fmi2Instantiate: cannot load pythonfmu-export.so next to the FMU binary (%s)", dlerror());
    return NULL;
  }
  comp_t *w = (comp_t *)calloc(1, sizeof(comp_t));
  if (!w) return NULL;
  *w = probe;
  comp_t *prev = current;
  current = w; pending = 0;
  w->inner = inst(name, type, guid, resources, cb, visible, loggingOn);
  current = prev; pending = 0;
  if (!w->inner) { free(w); return NULL; }
  w->state = S_INSTANTIATED;
  w->events = loggingOn != 0;
  return w;
}

API void fmi2FreeInstance(C c) {
  if (!c) return;
  comp_t *w = (comp_t *)c;
  comp_t *prev = current;
  current = w;
  St (*free_state)(void *, void **) = (St(*)(void *, void **))sym("fmi2FreeFMUstate");
  for (handle_t *h = w->states, *next; h; h = next) {
    next = h->next;
    if (free_state && h->data) free_state(w->inner, &h->data);
    free(h);
  }
  ((void (*)(void *))sym("fmi2FreeInstance"))(w->inner);
  current = prev;
  free(w);
}

/* the state table (FMI 2.0.4 section 4.2.4) for the calls pythonfmu would serve in any state: a call
 * made in another state is refused, with the state it is in, where it is allowed and what to do */
#define B(s) FMU_B(s)
static int refused(comp_t *w, const char *call, int mask) {
  char msg[1024];
  if (!fmu_refusal(msg, sizeof msg, call, w->state, mask)) return 0;
  report(w, 3, "%s", msg);
  return 1;
}
#define GUARD(call, mask) do { if (refused(w_, call, mask)) LEAVE(3); } while (0)
#define SETTABLE (B(S_INSTANTIATED) | B(S_INIT) | B(S_STEP))

/* the call's outcome moves the state machine: `to` if it succeeded (status <= fmi2Warning, including
 * what the slave raised through miura_shim_status during the call) */
static St moved(comp_t *w, St st, int to) {
  if (st <= 1 && pending <= 1) w->state = to;
  return st;
}

/* a declared log category? */
static int known_category(const char *cat) {
  size_t k = strlen(cat);
  for (const char *p = MIURA_LOG_CATEGORIES; *p;) {
    const char *e = strchr(p, ',');
    size_t len = e ? (size_t)(e - p) : strlen(p);
    if (len == k && strncmp(p, cat, k) == 0) return 1;
    if (!e) break;
    p = e + 1;
  }
  return 0;
}

/* the shim's messages (errors, discards) are on from fmi2Instantiate until the master switches them off:
 * loggingOn = false for all categories (nCategories = 0), or for logStatusError or logAll */
API St fmi2SetDebugLogging(C c, int on, size_t n, const char *const cats[]) {
  NOINST(c);
  ENTER(c);
  if (n && !cats) LEAVE(report(w_, 3, "fmi2SetDebugLogging: nCategories = %zu but categories is NULL; nothing was done", n));
  int errors = n == 0;
  for (size_t i = 0; i < n; ++i) {
    if (!cats[i] || !known_category(cats[i]))
      LEAVE(report(w_, 3, "fmi2SetDebugLogging: category %s is not one of this FMU's LogCategories (%s); nothing was done",
                   cats[i] ? cats[i] : "(null)", MIURA_LOG_CATEGORIES));
    if (!strcmp(cats[i], "logStatusError") || !strcmp(cats[i], "logAll")) errors = 1;
  }
  int events = n == 0;
  for (size_t i = 0; i < n; ++i)
    if (!strcmp(cats[i], "logEvents") || !strcmp(cats[i], "logAll")) events = 1;
  St st = INNER(fmi2SetDebugLogging, w_->inner, on, n, cats);
  if (st <= 1 && errors) w_->quiet = !on;
  if (st <= 1 && events) w_->events = on != 0;
  LEAVE(st);
}
API St fmi2SetupExperiment(C c, int tolDef, double tol, double t0, int stopDef, double t1) {
  NOINST(c);
  ENTER(c);
  GUARD("fmi2SetupExperiment", B(S_INSTANTIATED));
  LEAVE(((St(*)(void *, int, double, double, int, double))sym("fmi2SetupExperiment"))(w_->inner, tolDef, tol, t0, stopDef, t1));
}
API St fmi2EnterInitializationMode(C c) { NOINST(c); ENTER(c); GUARD("fmi2EnterInitializationMode", B(S_INSTANTIATED)); LEAVE(moved(w_, INNER(fmi2EnterInitializationMode, w_->inner), S_INIT)); }
API St fmi2ExitInitializationMode(C c) { NOINST(c); ENTER(c); GUARD("fmi2ExitInitializationMode", B(S_INIT)); LEAVE(moved(w_, INNER(fmi2ExitInitializationMode, w_->inner), S_STEP)); }
API St fmi2Terminate(C c) { NOINST(c); ENTER(c); GUARD("fmi2Terminate", B(S_STEP)); LEAVE(moved(w_, INNER(fmi2Terminate, w_->inner), S_TERMINATED)); }
API St fmi2Reset(C c) { NOINST(c); ENTER(c); LEAVE(moved(w_, INNER(fmi2Reset, w_->inner), S_INSTANTIATED)); }

/* variables are read from Initialization Mode on (4.2.4, row fmi2GetReal, ...) */
#define READABLE(call) do { if (w_->state == S_INSTANTIATED) LEAVE(report(w_, 3, FMU_READABLE_MESSAGE, call)); } while (0)
API St fmi2GetReal(C c, const VR vr[], size_t n, double v[]) { NOINST(c); ENTER(c); READABLE("fmi2GetReal"); ARRAYS("fmi2GetReal", n, vr, v); LEAVE(INNER(fmi2GetReal, w_->inner, vr, n, v)); }
API St fmi2GetInteger(C c, const VR vr[], size_t n, int v[]) { NOINST(c); ENTER(c); READABLE("fmi2GetInteger"); ARRAYS("fmi2GetInteger", n, vr, v); LEAVE(INNER(fmi2GetInteger, w_->inner, vr, n, v)); }
API St fmi2GetBoolean(C c, const VR vr[], size_t n, int v[]) { NOINST(c); ENTER(c); READABLE("fmi2GetBoolean"); ARRAYS("fmi2GetBoolean", n, vr, v); LEAVE(INNER(fmi2GetBoolean, w_->inner, vr, n, v)); }
API St fmi2GetString(C c, const VR vr[], size_t n, const char *v[]) { NOINST(c); ENTER(c); READABLE("fmi2GetString"); ARRAYS("fmi2GetString", n, vr, v); LEAVE(INNER(fmi2GetString, w_->inner, vr, n, v)); }
API St fmi2SetReal(C c, const VR vr[], size_t n, const double v[]) { NOINST(c); ENTER(c); ARRAYS("fmi2SetReal", n, vr, v); GUARD("fmi2SetReal", SETTABLE); LEAVE(INNER(fmi2SetReal, w_->inner, vr, n, v)); }
API St fmi2SetInteger(C c, const VR vr[], size_t n, const int v[]) { NOINST(c); ENTER(c); ARRAYS("fmi2SetInteger", n, vr, v); GUARD("fmi2SetInteger", SETTABLE); LEAVE(INNER(fmi2SetInteger, w_->inner, vr, n, v)); }
API St fmi2SetBoolean(C c, const VR vr[], size_t n, const int v[]) { NOINST(c); ENTER(c); ARRAYS("fmi2SetBoolean", n, vr, v); GUARD("fmi2SetBoolean", SETTABLE); LEAVE(INNER(fmi2SetBoolean, w_->inner, vr, n, v)); }
API St fmi2SetString(C c, const VR vr[], size_t n, const char *const v[]) { NOINST(c); ENTER(c); ARRAYS("fmi2SetString", n, vr, v); GUARD("fmi2SetString", SETTABLE); LEAVE(INNER(fmi2SetString, w_->inner, vr, n, v)); }

/* -- FMU states: handles of this shim, registered per instance (fmi2_common.h) ------------------------ */
#define find(w, s) fmu_find((w)->states, s)
#define next_id fmu_next_id

#define CAPABLE(call, flag, name) do { if (!(flag)) LEAVE(report(w_, 3, "%s: not provided by this FMU (" name \
  " is false); nothing was done", call)); } while (0)
#define STATES_OK(call) CAPABLE(call, MIURA_CAN_GET_AND_SET_STATE, "canGetAndSetFMUstate")
#define BYTES_OK(call) CAPABLE(call, MIURA_CAN_SERIALIZE_STATE, "canSerializeFMUstate")

#define LIVE(call, s) handle_t *h_ = find(w_, s); \
  if (!h_) LEAVE(report(w_, 3, FMU_LIVE_MESSAGE, call, (const void *)(s)))

API St fmi2GetFMUstate(C c, void **s) {
  NOINST(c);
  ENTER(c);
  STATES_OK("fmi2GetFMUstate");
  if (!s) LEAVE(report(w_, 3, "fmi2GetFMUstate: the FMUstate argument is NULL: pass the address of an fmi2FMUstate"));
  handle_t *h = NULL;
  if (*s) {
    h = find(w_, *s);
    if (!h) LEAVE(report(w_, 3, "fmi2GetFMUstate: *FMUstate = %p is neither NULL nor a live FMU state of this instance "
                         "(to update a state in place pass one of its own); nothing was done", *s));
  }
  void *inner = NULL;
  St st = INNER(fmi2GetFMUstate, w_->inner, &inner);
  if (st > 1 || pending > 1 || !inner) {
    if (inner) ((St(*)(void *, void **))sym("fmi2FreeFMUstate"))(w_->inner, &inner);
    LEAVE(st > 1 ? st : 3);
  }
  if (h) {
    ((St(*)(void *, void **))sym("fmi2FreeFMUstate"))(w_->inner, &h->data);
  } else {
    h = (handle_t *)calloc(1, sizeof(handle_t));
    if (!h) { ((St(*)(void *, void **))sym("fmi2FreeFMUstate"))(w_->inner, &inner); LEAVE(report(w_, 3, "fmi2GetFMUstate: out of memory")); }
    h->next = w_->states;
    h->id = next_id();
    w_->states = h;
  }
  h->data = inner;
  h->fmi_state = w_->state;
  *s = (void *)h->id;
  LEAVE(st);
}

API St fmi2SetFMUstate(C c, void *s) {
  NOINST(c);
  ENTER(c);
  STATES_OK("fmi2SetFMUstate");
  LIVE("fmi2SetFMUstate", s);
  St st = INNER(fmi2SetFMUstate, w_->inner, h_->data);
  LEAVE(moved(w_, st, h_->fmi_state));
}

API St fmi2FreeFMUstate(C c, void **s) {
  NOINST(c);
  ENTER(c);
  STATES_OK("fmi2FreeFMUstate");
  if (!s) LEAVE(report(w_, 3, "fmi2FreeFMUstate: the FMUstate argument is NULL: pass the address of an fmi2FMUstate"));
  if (!*s) LEAVE(0); /* a NULL state: the call is ignored (FMI 2.0.4, 2.1.8) */
  LIVE("fmi2FreeFMUstate", *s);
  St st = INNER(fmi2FreeFMUstate, w_->inner, &h_->data);
  fmu_unlink(&w_->states, h_);
  free(h_);
  *s = NULL;
  LEAVE(st);
}

/* the envelope of a serialized state (fmi2_common.h) */
#define MAGIC "MIURAFS1"
#define HEADER FMU_HEADER

API St fmi2SerializedFMUstateSize(C c, void *s, size_t *size) {
  NOINST(c);
  ENTER(c);
  BYTES_OK("fmi2SerializedFMUstateSize");
  LIVE("fmi2SerializedFMUstateSize", s);
  if (!size) LEAVE(report(w_, 3, "fmi2SerializedFMUstateSize: the size argument is NULL"));
  size_t n = 0;
  St st = INNER(fmi2SerializedFMUstateSize, w_->inner, h_->data, &n);
  if (st <= 1) *size = n + HEADER;
  LEAVE(st);
}

API St fmi2SerializeFMUstate(C c, void *s, char b[], size_t size) {
  NOINST(c);
  ENTER(c);
  BYTES_OK("fmi2SerializeFMUstate");
  LIVE("fmi2SerializeFMUstate", s);
  size_t n = 0;
  St st = INNER(fmi2SerializedFMUstateSize, w_->inner, h_->data, &n);
  if (st > 1) LEAVE(st);
  if (!b || size < n + HEADER)
    LEAVE(report(w_, 3, "fmi2SerializeFMUstate: the buffer of %zu bytes is too small: this state takes %zu bytes "
                 "(fmi2SerializedFMUstateSize); nothing was written", size, n + HEADER));
  st = INNER(fmi2SerializeFMUstate, w_->inner, h_->data, b + HEADER, n);
  if (st > 1) LEAVE(st);
  fmu_seal(b, MAGIC, MIURA_GUID, (uint32_t)h_->fmi_state, n);
  LEAVE(st);
}

API St fmi2DeSerializeFMUstate(C c, const char b[], size_t size, void **s) {
  NOINST(c);
  ENTER(c);
  BYTES_OK("fmi2DeSerializeFMUstate");
  if (!s) LEAVE(report(w_, 3, "fmi2DeSerializeFMUstate: the FMUstate argument is NULL: pass the address of an fmi2FMUstate"));
  char why[512];
  uint32_t fs;
  size_t len;
  if (fmu_unseal("fmi2DeSerializeFMUstate", b, size, MAGIC, MIURA_GUID, 0, S_TERMINATED, &fs, &len, why, sizeof why)) LEAVE(report(w_, 3, "%s", why));
  handle_t *h = (handle_t *)calloc(1, sizeof(handle_t));
  if (!h) LEAVE(report(w_, 3, "fmi2DeSerializeFMUstate: out of memory"));
  St st = INNER(fmi2DeSerializeFMUstate, w_->inner, b + HEADER, (size_t)len, &h->data);
  if (st > 1 || pending > 1 || !h->data) {
    if (h->data) ((St(*)(void *, void **))sym("fmi2FreeFMUstate"))(w_->inner, &h->data);
    free(h);
    LEAVE(st > 1 ? st : 3);
  }
  h->fmi_state = (int)fs;
  h->id = next_id();
  h->next = w_->states;
  w_->states = h;
  *s = (void *)h->id;
  LEAVE(st);
}

/* -- what the FMU does not provide -------------------------------------------------------------------- */
#define INSPECTABLE (w_->state != S_INSTANTIATED)
API St fmi2GetDirectionalDerivative(C c, const VR u[], size_t nu, const VR z[], size_t nz, const double du[], double dz[]) {
  (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
  NOINST(c);
  ENTER(c);
  LEAVE(report(w_, 3, INSPECTABLE ? "fmi2GetDirectionalDerivative: not provided by this FMU (providesDirectionalDerivative "
               "is false); nothing was done" : "fmi2GetDirectionalDerivative: not allowed in state Instantiated; and not "
               "provided by this FMU (providesDirectionalDerivative is false); nothing was done"));
}
API St fmi2SetRealInputDerivatives(C c, const VR vr[], size_t n, const int order[], const double v[]) {
  (void)vr; (void)n; (void)order; (void)v;
  NOINST(c);
  ENTER(c);
  LEAVE(report(w_, 3, FMU_INPUT_DERIVATIVES_MESSAGE, STATE_NAME[w_->state]));
}
API St fmi2GetRealOutputDerivatives(C c, const VR vr[], size_t n, const int order[], double v[]) {
  (void)vr; (void)n; (void)order; (void)v;
  NOINST(c);
  ENTER(c);
  LEAVE(report(w_, 3, FMU_OUTPUT_DERIVATIVES_MESSAGE, STATE_NAME[w_->state]));
}
API St fmi2DoStep(C c, double t, double h, int noSetPrior) {
  NOINST(c);
  ENTER(c);
  GUARD("fmi2DoStep", B(S_STEP));
  LEAVE(((St(*)(void *, double, double, int))sym("fmi2DoStep"))(w_->inner, t, h, noSetPrior));
}
API St fmi2CancelStep(C c) {
  NOINST(c);
  ENTER(c);
  LEAVE(report(w_, 3, FMU_CANCEL_MESSAGE, STATE_NAME[w_->state]));
}

/* fmi2Get*Status (4.2.3): allowed in stepComplete and Terminated here; no status is ever available */
static St status_inquiry(comp_t *w, const char *call, int kind, const void *value) {
  char msg[512];
  St st = fmu_status_inquiry(msg, sizeof msg, call, w->state, kind, value);
  return report(w, st, "%s", msg);
}
API St fmi2GetStatus(C c, const fmi2StatusKind kind, fmi2Status *v) { NOINST(c); ENTER(c); LEAVE(status_inquiry(w_, "fmi2GetStatus", kind, v)); }
API St fmi2GetRealStatus(C c, const fmi2StatusKind kind, fmi2Real *v) { NOINST(c); ENTER(c); LEAVE(status_inquiry(w_, "fmi2GetRealStatus", kind, v)); }
API St fmi2GetIntegerStatus(C c, const fmi2StatusKind kind, fmi2Integer *v) { NOINST(c); ENTER(c); LEAVE(status_inquiry(w_, "fmi2GetIntegerStatus", kind, v)); }
API St fmi2GetBooleanStatus(C c, const fmi2StatusKind kind, fmi2Boolean *v) { NOINST(c); ENTER(c); LEAVE(status_inquiry(w_, "fmi2GetBooleanStatus", kind, v)); }
API St fmi2GetStringStatus(C c, const fmi2StatusKind kind, fmi2String *v) { NOINST(c); ENTER(c); LEAVE(status_inquiry(w_, "fmi2GetStringStatus", kind, v)); }
