/*
 * The rigid spacecraft bus as a native FMI 2.0 co-simulation FMU (BusBody, no Python at run time).
 *
 *     M_b v' = force + thrust
 *
 * The same FMU as the pythonfmu script miura_fmu/fmu/bus.py with its status shim (shim.c): the same
 * variables and value references (registration order), start values, units and rules, the same
 * messages, the same arithmetic:
 *
 * - force and thrust are held over a step, so a step of h is exact: v += h (force + thrust) / M_b; the
 *   thrust acts in the steps that start in [thrust_t0, thrust_t1) (to 1e-12 s); impulse_* is its time
 *   integral; acc_* = (force + thrust) / M_b is the acceleration over the last step (0 before the first);
 * - an invalid value (not finite, M_b <= 0, an output, an unknown value reference, a type this FMU does
 *   not have) is refused with fmi2Error and a logged message that names the variable, the value and
 *   what is valid; the value stays as it was;
 * - fmi2DoStep needs h > 0 finite and currentCommunicationPoint equal to the FMU's time (to 1e-9
 *   relative, at least 1e-9 s); the time starts at fmi2SetupExperiment's startTime (0 without one);
 * - the state machine (FMI 2.0.4 section 4.2.4): a call made in a state where it is not allowed is
 *   fmi2Error with a message naming the state, where the call is allowed and what to do; nothing changes;
 * - the FMU state: the values, the time and the co-simulation state; handles are serial numbers
 *   registered per instance (a freed, foreign or made-up handle is refused, never dereferenced);
 *   serialized bytes carry a magic, the build's GUID, the co-simulation state, the length and an FNV-1a
 *   checksum, and are refused when any does not match.
 *
 * Errors are logged whatever loggingOn is, until the master switches them off with fmi2SetDebugLogging
 * (loggingOn = false for all categories, logStatusError or logAll). No call returns fmi2Fatal. The GUID
 * is compiled in: -DBUS_GUID="..." (miura_fmu/fmu/bus_native.py builds it, with the modelDescription).
 */
#ifdef _WIN32
#define __USE_MINGW_ANSI_STDIO 1 /* C99 printf (%zu, %llu, two-digit exponents) */
#define API __declspec(dllexport)
#else
#define API __attribute__((visibility("default")))
#endif

#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef BUS_GUID
#error "compile with -DBUS_GUID=\"...\": the guid of the FMU's modelDescription.xml"
#endif

/* -- the FMI 2.0 types (fmi2TypesPlatform.h "default", fmi2FunctionTypes.h) ------------------------ */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef int fmi2Status; /* fmi2OK 0, fmi2Warning 1, fmi2Discard 2, fmi2Error 3 (fmi2Fatal 4: never) */
typedef int fmi2Type;   /* fmi2CoSimulation 1 */
typedef int fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
  fmi2CallbackLogger logger;
  void *(*allocateMemory)(size_t, size_t);
  void (*freeMemory)(void *);
  void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
  fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* -- the variables (bus.py: PARAMETERS, INPUTS, OUTPUTS in registration order) --------------------- */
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
#define LOG_CATEGORIES "logStatusWarning,logStatusDiscard,logStatusError,logStatusFatal,logAll"
static const char *const CATEGORY_NAMES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                                             "logAll"};
#define N_CATEGORIES 5

enum { S_INSTANTIATED = 1, S_INIT = 2, S_STEP = 3, S_TERMINATED = 4 };
static const char *const STATE_NAME[] = {"?", "Instantiated", "Initialization Mode", "stepComplete", "Terminated"};
static const char *const STATE_LONG[] = {"?", "Instantiated (after fmi2Instantiate or fmi2Reset)", "Initialization Mode",
                                         "slaveInitialized (stepping)", "Terminated"};
#define B(s) (1 << (s))
#define SETTABLE (B(S_INSTANTIATED) | B(S_INIT) | B(S_STEP))

/* what an FMU state holds: everything the bus goes on from */
typedef struct {
  int fmi_state;
  double t;
  double x[N_VARS];
} snapshot_t;

typedef struct handle_t {
  struct handle_t *next;
  uintptr_t id; /* what the master holds as its fmi2FMUstate: a serial number, never reused */
  snapshot_t snap;
} handle_t;

typedef struct {
  fmi2CallbackFunctions cb;
  char name[256];
  int quiet; /* the master switched the error messages off */
  snapshot_t s;
  handle_t *states;
} bus_t;

/* -- messages ---------------------------------------------------------------------------------------- */
/* Python's repr of a float (bus.py's messages): the shortest digits that read back as v, in fixed
 * notation for 1e-4 <= |v| < 1e16 (with ".0" when integral), else d.ddde+XX: 0.5, 0.0, -1.0, 1e-05,
 * 1e+16, nan, inf, -inf */
static const char *repr(char *out, double v) {
  if (isnan(v)) return "nan";
  if (isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[40];
  int prec = 1;
  for (; prec <= 17; ++prec) {
    snprintf(buf, sizeof buf, "%.*e", prec - 1, v);
    if (strtod(buf, NULL) == v) break;
  }
  if (prec > 17) prec = 17;
  snprintf(buf, sizeof buf, "%.*e", prec - 1, v);
  char digits[24];
  int nd = 0, neg = buf[0] == '-';
  const char *p = buf + neg;
  for (; *p && *p != 'e'; ++p)
    if (*p >= '0' && *p <= '9') digits[nd++] = *p;
  while (nd > 1 && digits[nd - 1] == '0') --nd;
  digits[nd] = '\0';
  int exp10 = *p == 'e' ? (int)strtol(p + 1, NULL, 10) : 0;
  char *o = out;
  if (neg) *o++ = '-';
  if (exp10 < -4 || exp10 >= 16) {
    *o++ = digits[0];
    if (nd > 1) {
      *o++ = '.';
      memcpy(o, digits + 1, (size_t)(nd - 1));
      o += nd - 1;
    }
    unsigned mag = (unsigned)(exp10 < 0 ? -exp10 : exp10) % 1000u; /* a double's exponent: at most 3 digits */
    snprintf(o, 8, "e%c%02u", exp10 < 0 ? '-' : '+', mag);
  } else if (exp10 < 0) {
    *o++ = '0';
    *o++ = '.';
    for (int k = 0; k < -exp10 - 1; ++k) *o++ = '0';
    memcpy(o, digits, (size_t)nd);
    o[nd] = '\0';
  } else {
    for (int k = 0; k <= exp10; ++k) *o++ = k < nd ? digits[k] : '0';
    *o++ = '.';
    if (nd > exp10 + 1) {
      memcpy(o, digits + exp10 + 1, (size_t)(nd - exp10 - 1));
      o += nd - exp10 - 1;
    } else {
      *o++ = '0';
    }
    *o = '\0';
  }
  return out;
}

/* Python's repr of a list of value references: [5, 7] */
static const char *vr_list(char *out, size_t size, const fmi2ValueReference vr[], size_t n) {
  size_t k = (size_t)snprintf(out, size, "[");
  for (size_t i = 0; i < n && k + 16 < size; ++i) k += (size_t)snprintf(out + k, size - k, i ? ", %u" : "%u", vr[i]);
  if (k + 2 < size) snprintf(out + k, size - k, "]");
  return out;
}

/* log `fmt` as fmi2Error (or `status`) whatever loggingOn is, unless the master switched errors off */
static fmi2Status report(const bus_t *b, fmi2Status status, const char *fmt, ...) {
  if (!b || b->quiet || !b->cb.logger) return status;
  char raw[2048], msg[2048];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(raw, sizeof raw, fmt, ap);
  va_end(ap);
  /* the message is the logger's format string (many hosts format it): no '%' in it */
  size_t k = 0;
  for (const char *q = raw; *q && k + 1 < sizeof msg; ++q) msg[k++] = *q == '%' ? '#' : *q;
  msg[k] = '\0';
  b->cb.logger(b->cb.componentEnvironment, b->name, status, status == 2 ? "logStatusDiscard" : status == 1 ?
               "logStatusWarning" : "logStatusError", msg);
  return status;
}

/* -- memory: the host's functions (calloc/free without them) ------------------------------------------ */
static void *alloc(const bus_t *b, size_t n) {
  void *p = b && b->cb.allocateMemory ? b->cb.allocateMemory(1, n) : calloc(1, n);
  if (p) memset(p, 0, n);
  return p;
}
static void release(const bus_t *b, void *p) {
  if (!p) return;
  if (b && b->cb.allocateMemory && b->cb.freeMemory) b->cb.freeMemory(p);
  else free(p);
}

/* -- the state machine ----------------------------------------------------------------------------------- */
static int refused(bus_t *b, const char *call, int mask) {
  if (mask & B(b->s.fmi_state)) return 0;
  char where[200] = "";
  for (int st = S_INSTANTIATED; st <= S_TERMINATED; ++st)
    if (mask & B(st)) {
      if (where[0]) strncat(where, " or ", sizeof where - strlen(where) - 1);
      strncat(where, STATE_LONG[st], sizeof where - strlen(where) - 1);
    }
  const char *hint = b->s.fmi_state == S_TERMINATED ? "the instance was terminated: fmi2Reset returns it to Instantiated"
                     : mask & B(S_STEP) ? "call fmi2SetupExperiment, fmi2EnterInitializationMode and fmi2ExitInitializationMode first"
                     : mask & B(S_INIT) ? "call fmi2EnterInitializationMode first"
                                        : "only fmi2Reset returns an instance to Instantiated";
  report(b, 3, "%s is not allowed in state %s: it is allowed in %s only (%s); nothing was done", call,
         STATE_LONG[b->s.fmi_state], where, hint);
  return 1;
}

#define BUS(c) bus_t *b = (bus_t *)(c); if (!b) return 3
#define GUARD(call, mask) do { if (refused(b, call, mask)) return 3; } while (0)
#define ARRAYS(call, n, vr, v) do { if ((n) && (!(vr) || !(v))) return report(b, 3, "%s: nvr = %zu but the value " \
  "reference or value array is NULL; nothing was done", call, (size_t)(n)); } while (0)
#define READABLE(call) do { if (b->s.fmi_state == S_INSTANTIATED) return report(b, 3, "%s: not allowed in state " \
  "Instantiated: variables can be read from Initialization Mode on (call fmi2EnterInitializationMode first); " \
  "nothing was done", call); } while (0)

static void defaults(bus_t *b) {
  memset(&b->s, 0, sizeof b->s);
  for (int k = 0; k < N_VARS; ++k) b->s.x[k] = VARS[k].start;
  b->s.t = 0.0;
  b->s.fmi_state = S_INSTANTIATED;
}

API const char *fmi2GetTypesPlatform(void) { return "default"; }
API const char *fmi2GetVersion(void) { return "2.0"; }

API fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                  const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
  (void)resources; (void)visible; (void)loggingOn; /* nothing to load; errors are logged whatever loggingOn is */
  bus_t probe;
  memset(&probe, 0, sizeof probe);
  if (cb) probe.cb = *cb;
  snprintf(probe.name, sizeof probe.name, "%s", name ? name : "");
  if (type != 1) {
    report(&probe, 3, "fmi2Instantiate: fmuType = %d is invalid: this FMU is a co-simulation FMU (fmi2CoSimulation = 1)", type);
    return NULL;
  }
  if (!guid || strcmp(guid, BUS_GUID) != 0) {
    report(&probe, 3, "fmi2Instantiate: fmuGUID = %s is not this FMU's (%s): the modelDescription.xml the host read "
           "belongs to another build", guid ? guid : "(null)", BUS_GUID);
    return NULL;
  }
  bus_t *b = (bus_t *)alloc(&probe, sizeof(bus_t));
  if (!b) {
    report(&probe, 3, "fmi2Instantiate: out of memory");
    return NULL;
  }
  *b = probe;
  defaults(b);
  return b;
}

API void fmi2FreeInstance(fmi2Component c) {
  bus_t *b = (bus_t *)c;
  if (!b) return;
  for (handle_t *h = b->states, *next; h; h = next) {
    next = h->next;
    release(b, h);
  }
  bus_t owner;
  owner.cb = b->cb;
  release(&owner, b);
}

static int category_index(const char *name) {
  for (int i = 0; i < N_CATEGORIES; ++i)
    if (!strcmp(CATEGORY_NAMES[i], name)) return i;
  return -1;
}

API fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
  BUS(c);
  if (n && !cats) return report(b, 3, "fmi2SetDebugLogging: nCategories = %zu but categories is NULL; nothing was done", n);
  int errors = n == 0;
  for (size_t i = 0; i < n; ++i) {
    if (!cats[i] || category_index(cats[i]) < 0)
      return report(b, 3, "fmi2SetDebugLogging: category %s is not one of this FMU's LogCategories (%s); nothing was done",
                    cats[i] ? cats[i] : "(null)", LOG_CATEGORIES);
    if (!strcmp(cats[i], "logStatusError") || !strcmp(cats[i], "logAll")) errors = 1;
  }
  if (errors) b->quiet = !on;
  return 0;
}

API fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0, fmi2Boolean stopDef,
                                   fmi2Real t1) {
  (void)tolDef; (void)tol; (void)stopDef; (void)t1; /* exact steps: no tolerance; the master stops */
  BUS(c);
  GUARD("fmi2SetupExperiment", B(S_INSTANTIATED));
  char r[40];
  if (!isfinite(t0))
    return report(b, 3, "fmi2SetupExperiment: startTime = %s is invalid: it must be a finite number of seconds; nothing was "
                  "done", repr(r, t0));
  b->s.t = t0;
  return 0;
}

API fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  BUS(c);
  GUARD("fmi2EnterInitializationMode", B(S_INSTANTIATED));
  b->s.fmi_state = S_INIT;
  return 0;
}

API fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  BUS(c);
  GUARD("fmi2ExitInitializationMode", B(S_INIT));
  b->s.fmi_state = S_STEP;
  return 0;
}

API fmi2Status fmi2Terminate(fmi2Component c) {
  BUS(c);
  GUARD("fmi2Terminate", B(S_STEP));
  b->s.fmi_state = S_TERMINATED;
  return 0;
}

API fmi2Status fmi2Reset(fmi2Component c) {
  BUS(c);
  defaults(b); /* the start values and t = 0, as a new instance (the FMU states stay live) */
  return 0;
}

/* -- variables ------------------------------------------------------------------------------------------ */
/* every value reference known, else report the first unknown one (nothing is done) */
static int known(bus_t *b, const char *call, const fmi2ValueReference vr[], size_t n) {
  for (size_t i = 0; i < n; ++i)
    if (vr[i] >= N_VARS) {
      report(b, 3, "%s: value reference %u is unknown: this FMU's value references are 0 .. %d; nothing was done", call,
             vr[i], N_VARS - 1);
      return 0;
    }
  return 1;
}

/* a type this FMU has no variables of: an empty request is valid, any other is refused */
static fmi2Status no_such_type(bus_t *b, const char *call, const char *kind, const fmi2ValueReference vr[], size_t n) {
  if (!n) return 0;
  char list[512];
  return report(b, 3, "%s: this FMU has no %s variables (value references %s): its variables are Real; nothing was done",
                call, kind, vr_list(list, sizeof list, vr, n));
}

API fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
  BUS(c);
  READABLE("fmi2GetReal");
  ARRAYS("fmi2GetReal", n, vr, v);
  int ok = known(b, "fmi2GetReal", vr, n);
  for (size_t i = 0; i < n; ++i) v[i] = ok ? b->s.x[vr[i]] : 0.0;
  return ok ? 0 : 3;
}

API fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
  BUS(c);
  READABLE("fmi2GetInteger");
  ARRAYS("fmi2GetInteger", n, vr, v);
  for (size_t i = 0; i < n; ++i) v[i] = 0;
  return no_such_type(b, "fmi2GetInteger", "Integer", vr, n);
}

API fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
  BUS(c);
  READABLE("fmi2GetBoolean");
  ARRAYS("fmi2GetBoolean", n, vr, v);
  for (size_t i = 0; i < n; ++i) v[i] = 0;
  return no_such_type(b, "fmi2GetBoolean", "Boolean", vr, n);
}

API fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
  BUS(c);
  READABLE("fmi2GetString");
  ARRAYS("fmi2GetString", n, vr, v);
  for (size_t i = 0; i < n; ++i) v[i] = "";
  return no_such_type(b, "fmi2GetString", "String", vr, n);
}

/* bus.py's _set: outputs cannot be set; every value must be finite; M_b > 0 */
static int set_one(bus_t *b, fmi2ValueReference k, double v) {
  char r[40], r2[40];
  const char *name = VARS[k].name;
  double old = b->s.x[k];
  if (VARS[k].kind == K_OUTPUT) {
    report(b, 3, "fmi2SetReal: `%s` is an output and cannot be set (got %s); value unchanged", name, repr(r, v));
    return 0;
  }
  if (!isfinite(v)) {
    report(b, 3, "fmi2SetReal: `%s` = %s is invalid: it must be a finite number (%s); value unchanged (still %s)", name,
           repr(r, v), VARS[k].unit, repr(r2, old));
    return 0;
  }
  if (k == M_B && v <= 0.0) {
    report(b, 3, "fmi2SetReal: parameter `M_b` = %s is invalid: the mass of the bus must be > 0 (kg); value unchanged "
           "(still %s)", repr(r, v), repr(r2, old));
    return 0;
  }
  b->s.x[k] = v;
  return 1;
}

API fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
  BUS(c);
  ARRAYS("fmi2SetReal", n, vr, v);
  GUARD("fmi2SetReal", SETTABLE);
  if (!known(b, "fmi2SetReal", vr, n)) return 3;
  fmi2Status st = 0;
  for (size_t i = 0; i < n; ++i)
    if (!set_one(b, vr[i], v[i])) st = 3;
  return st;
}

API fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
  BUS(c);
  ARRAYS("fmi2SetInteger", n, vr, v);
  GUARD("fmi2SetInteger", SETTABLE);
  return no_such_type(b, "fmi2SetInteger", "Integer", vr, n);
}

API fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
  BUS(c);
  ARRAYS("fmi2SetBoolean", n, vr, v);
  GUARD("fmi2SetBoolean", SETTABLE);
  return no_such_type(b, "fmi2SetBoolean", "Boolean", vr, n);
}

API fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
  BUS(c);
  ARRAYS("fmi2SetString", n, vr, v);
  GUARD("fmi2SetString", SETTABLE);
  return no_such_type(b, "fmi2SetString", "String", vr, n);
}

/* -- stepping ------------------------------------------------------------------------------------------- */
API fmi2Status fmi2DoStep(fmi2Component c, fmi2Real tc, fmi2Real h, fmi2Boolean noSetPrior) {
  (void)noSetPrior;
  BUS(c);
  GUARD("fmi2DoStep", B(S_STEP));
  char r[40], r2[40];
  double t = b->s.t;
  if (!(isfinite(h) && h > 0.0))
    return report(b, 3, "fmi2DoStep: communicationStepSize = %s is invalid: FMI 2.0 requires a finite number of seconds > 0; "
                  "nothing was done (the FMU stays at t = %s s)", repr(r, h), repr(r2, t));
  if (!isfinite(tc) || fabs(tc - t) > 1e-9 * fmax(1.0, fabs(t)))
    return report(b, 3, "fmi2DoStep: currentCommunicationPoint = %s s does not match the FMU's time t = %s s; call fmi2DoStep "
                  "from the FMU's time; nothing was done", repr(r, tc), repr(r2, t));
  double *x = b->s.x;
  b->s.t = t + h;
  double ts = tc + 1e-12;
  int on = x[THRUST_T0] <= ts && ts < x[THRUST_T1];
  double tx = on ? x[THRUST_X] : 0.0, ty = on ? x[THRUST_Y] : 0.0;
  x[ACC_X] = (x[FORCE_X] + tx) / x[M_B];
  x[ACC_Y] = (x[FORCE_Y] + ty) / x[M_B];
  x[V_X] += h * x[ACC_X];
  x[V_Y] += h * x[ACC_Y];
  x[IMPULSE_X] += h * tx;
  x[IMPULSE_Y] += h * ty;
  return 0;
}

API fmi2Status fmi2CancelStep(fmi2Component c) {
  BUS(c);
  return report(b, 3, "fmi2CancelStep: not allowed in state %s: it is allowed while an asynchronous step is in progress only, "
                "and this FMU's fmi2DoStep never returns fmi2Pending (it steps synchronously); nothing was done",
                STATE_NAME[b->s.fmi_state]);
}

/* -- FMU states -------------------------------------------------------------------------------------------- */
static handle_t *find(const bus_t *b, const void *s) {
  for (handle_t *h = b->states; h; h = h->next)
    if ((const void *)h->id == s) return h;
  return NULL;
}

/* the next state's id: a serial number (odd, never 0), so a freed state's id is never a live one's */
static uintptr_t next_id(void) {
  static uintptr_t serial = 0;
  return (__atomic_add_fetch(&serial, 1, __ATOMIC_RELAXED) << 4) | 0x9;
}

static handle_t *new_handle(bus_t *b, const snapshot_t *snap) {
  handle_t *h = (handle_t *)alloc(b, sizeof(handle_t));
  if (!h) return NULL;
  h->snap = *snap;
  h->id = next_id();
  h->next = b->states;
  b->states = h;
  return h;
}

#define LIVE(call, s) handle_t *h_ = find(b, s); \
  if (!h_) return report(b, 3, "%s: FMUstate %p is not a live FMU state of this instance (freed, of another instance, " \
                         "or not an FMU state at all); nothing was done", call, (const void *)(s))

API fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
  BUS(c);
  if (!s) return report(b, 3, "fmi2GetFMUstate: the FMUstate argument is NULL: pass the address of an fmi2FMUstate");
  if (*s) {
    handle_t *h = find(b, *s);
    if (!h) return report(b, 3, "fmi2GetFMUstate: *FMUstate = %p is neither NULL nor a live FMU state of this instance (to "
                          "update a state in place pass one of its own); nothing was done", *s);
    h->snap = b->s;
    return 0;
  }
  handle_t *h = new_handle(b, &b->s);
  if (!h) return report(b, 3, "fmi2GetFMUstate: out of memory");
  *s = (fmi2FMUstate)h->id;
  return 0;
}

API fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
  BUS(c);
  LIVE("fmi2SetFMUstate", s);
  b->s = h_->snap;
  return 0;
}

API fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
  BUS(c);
  if (!s) return report(b, 3, "fmi2FreeFMUstate: the FMUstate argument is NULL: pass the address of an fmi2FMUstate");
  if (!*s) return 0; /* a NULL state: the call is ignored (FMI 2.0.4, 2.1.8) */
  LIVE("fmi2FreeFMUstate", *s);
  for (handle_t **p = &b->states; *p; p = &(*p)->next)
    if (*p == h_) { *p = h_->next; break; }
  release(b, h_);
  *s = NULL;
  return 0;
}

/* the serialized state: magic, format version, co-simulation state, payload length, checksum, GUID, then
 * the payload: t and the values, as doubles */
#define MAGIC "MIURABS1"
enum { FORMAT_VERSION = 1, GUID_BYTES = 64, HEADER = 8 + 4 + 4 + 8 + 8 + GUID_BYTES, PAYLOAD = (1 + N_VARS) * 8 };

static uint64_t fnv1a(const unsigned char *p, size_t n, uint64_t h) {
  for (size_t i = 0; i < n; ++i) { h ^= p[i]; h *= 1099511628211ull; }
  return h;
}

static uint64_t checksum(const unsigned char *payload, size_t n, uint32_t fmi_state) {
  uint64_t h = fnv1a((const unsigned char *)BUS_GUID, strlen(BUS_GUID), 14695981039346656037ull);
  h = fnv1a((const unsigned char *)&fmi_state, sizeof fmi_state, h);
  return fnv1a(payload, n, h);
}

API fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
  BUS(c);
  LIVE("fmi2SerializedFMUstateSize", s);
  if (!size) return report(b, 3, "fmi2SerializedFMUstateSize: the size argument is NULL");
  *size = HEADER + PAYLOAD;
  return 0;
}

API fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte out[], size_t size) {
  BUS(c);
  LIVE("fmi2SerializeFMUstate", s);
  if (!out || size < HEADER + PAYLOAD)
    return report(b, 3, "fmi2SerializeFMUstate: the buffer of %zu bytes is too small: this state takes %zu bytes "
                  "(fmi2SerializedFMUstateSize); nothing was written", out ? size : (size_t)0, (size_t)(HEADER + PAYLOAD));
  unsigned char payload[PAYLOAD];
  memcpy(payload, &h_->snap.t, 8);
  memcpy(payload + 8, h_->snap.x, 8 * N_VARS);
  uint32_t version = FORMAT_VERSION, fs = (uint32_t)h_->snap.fmi_state;
  uint64_t len = PAYLOAD, sum = checksum(payload, PAYLOAD, fs);
  char guid[GUID_BYTES] = {0};
  strncpy(guid, BUS_GUID, GUID_BYTES - 1);
  memcpy(out, MAGIC, 8); memcpy(out + 8, &version, 4); memcpy(out + 12, &fs, 4); memcpy(out + 16, &len, 8);
  memcpy(out + 24, &sum, 8); memcpy(out + 32, guid, GUID_BYTES); memcpy(out + HEADER, payload, PAYLOAD);
  return 0;
}

API fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte in[], size_t size, fmi2FMUstate *s) {
  BUS(c);
  if (!s) return report(b, 3, "fmi2DeSerializeFMUstate: the FMUstate argument is NULL: pass the address of an fmi2FMUstate");
  if (!in || size < HEADER || memcmp(in, MAGIC, 8) != 0)
    return report(b, 3, "fmi2DeSerializeFMUstate: the %zu bytes are not a serialized state of this FMU (no " MAGIC
                  " header); nothing was done", in ? size : (size_t)0);
  uint32_t version, fs;
  uint64_t len, sum;
  char guid[GUID_BYTES + 1] = {0};
  memcpy(&version, in + 8, 4); memcpy(&fs, in + 12, 4); memcpy(&len, in + 16, 8); memcpy(&sum, in + 24, 8);
  memcpy(guid, in + 32, GUID_BYTES);
  if (strcmp(guid, BUS_GUID) != 0)
    return report(b, 3, "fmi2DeSerializeFMUstate: the state is of another build (GUID %.64s, this FMU's is %s); nothing was "
                  "done", guid, BUS_GUID);
  if (version != FORMAT_VERSION || fs < S_INSTANTIATED || fs > S_TERMINATED || len != PAYLOAD || size != HEADER + PAYLOAD)
    return report(b, 3, "fmi2DeSerializeFMUstate: the state's header is damaged or truncated (%zu bytes, %llu announced); "
                  "nothing was done", size - HEADER, (unsigned long long)len);
  if (checksum((const unsigned char *)in + HEADER, PAYLOAD, fs) != sum)
    return report(b, 3, "fmi2DeSerializeFMUstate: the state's bytes are corrupted (checksum mismatch); nothing was done");
  snapshot_t snap;
  memset(&snap, 0, sizeof snap);
  snap.fmi_state = (int)fs;
  memcpy(&snap.t, in + HEADER, 8);
  memcpy(snap.x, in + HEADER + 8, 8 * N_VARS);
  int valid = isfinite(snap.t) && snap.x[M_B] > 0.0;
  for (int k = 0; k < N_VARS; ++k) valid = valid && isfinite(snap.x[k]);
  if (!valid)
    return report(b, 3, "fmi2DeSerializeFMUstate: the state's values are invalid (not finite, or M_b <= 0); nothing was done");
  handle_t *h = new_handle(b, &snap);
  if (!h) return report(b, 3, "fmi2DeSerializeFMUstate: out of memory");
  *s = (fmi2FMUstate)h->id;
  return 0;
}

/* -- what the FMU does not provide -------------------------------------------------------------------------- */
API fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                            const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) {
  (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
  BUS(c);
  return report(b, 3, b->s.fmi_state != S_INSTANTIATED
                ? "fmi2GetDirectionalDerivative: not provided by this FMU (providesDirectionalDerivative is false); nothing was done"
                : "fmi2GetDirectionalDerivative: not allowed in state Instantiated; and not provided by this FMU "
                  "(providesDirectionalDerivative is false); nothing was done");
}

API fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                           const fmi2Real v[]) {
  (void)vr; (void)n; (void)order; (void)v;
  BUS(c);
  return report(b, 3, "fmi2SetRealInputDerivatives in state %s: not provided by this FMU (canInterpolateInputs is false: inputs "
                "are held constant over a step); nothing was done", STATE_NAME[b->s.fmi_state]);
}

API fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                            fmi2Real v[]) {
  (void)vr; (void)n; (void)order; (void)v;
  BUS(c);
  return report(b, 3, "fmi2GetRealOutputDerivatives in state %s: not provided by this FMU (maxOutputDerivativeOrder is 0); "
                "nothing was done", STATE_NAME[b->s.fmi_state]);
}

/* fmi2Get*Status (4.2.3): allowed in stepComplete and Terminated; no status is ever available */
static fmi2Status status_inquiry(bus_t *b, const char *call, int kind, const void *value) {
  if (b->s.fmi_state != S_STEP && b->s.fmi_state != S_TERMINATED)
    return report(b, 3, "%s: not allowed in state %s: it is allowed after fmi2ExitInitializationMode only; nothing was done",
                  call, STATE_NAME[b->s.fmi_state]);
  if (!value) return report(b, 3, "%s: the value argument is NULL", call);
  if (kind < 0 || kind > 3)
    return report(b, 3, "%s: status kind %d is invalid: it must be fmi2DoStepStatus (0), fmi2PendingStatus (1), "
                  "fmi2LastSuccessfulTime (2) or fmi2Terminated (3)", call, kind);
  return report(b, 2, "%s: status kind %d is not available: this FMU steps synchronously (fmi2DoStep never returns "
                "fmi2Pending or fmi2Discard)", call, kind);
}
#define INQUIRY(name, type) \
  API fmi2Status fmi2##name(fmi2Component c, fmi2StatusKind k, type *v) { BUS(c); return status_inquiry(b, "fmi2" #name, k, v); }
INQUIRY(GetStatus, fmi2Status)
INQUIRY(GetRealStatus, fmi2Real)
INQUIRY(GetIntegerStatus, fmi2Integer)
INQUIRY(GetBooleanStatus, fmi2Boolean)
INQUIRY(GetStringStatus, fmi2String)
