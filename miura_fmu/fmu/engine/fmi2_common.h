/*
 * The FMI 2.0 rules that name no model, shared by the FMI layer (fmi2_layer.c) and the pythonfmu FMU's
 * status shim (../shim.c): the states of both interface types and the refusal of a call made in the
 * wrong one, the registry of FMU-state handles, the envelope of a serialized state, and the number
 * format of the messages. Header only (static functions): each binary compiles its own copy of the
 * one source.
 *
 * FMU-state handles are serial numbers registered per instance: what the master holds as its
 * fmi2FMUstate is compared, never dereferenced, so a freed, foreign or made-up handle is refused.
 *
 * The envelope of a serialized state (little-endian, as the machine writes it):
 *
 *     bytes  0 ..  7  magic (MIURAFS1: the shim's, around pythonfmu's bytes; MIURAFS2: the layer's)
 *            8 .. 11  format version (1)
 *           12 .. 15  the FMI state saved with it
 *           16 .. 23  the payload's length
 *           24 .. 31  FNV-1a checksum of the GUID, the FMI state and the payload
 *           32 .. 95  the build's GUID, NUL-padded
 *           96 ..     the payload
 *
 * and bytes are refused when any of these does not match.
 */
#ifndef MIURA_FMI2_COMMON_H
#define MIURA_FMI2_COMMON_H

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the states of both interface types (FMI 2.0.4 sections 3.2.3 and 4.2.4). A refused call leaves the
 * state as it was, so error and fatal are never entered; stepInProgress, stepFailed and stepCanceled
 * neither (fmi2DoStep is synchronous and a failed step leaves the FMU where it was). */
enum { FMU_INSTANTIATED = 1, FMU_INIT = 2, FMU_STEP = 3, FMU_TERMINATED = 4, FMU_EVENT = 5, FMU_CONTINUOUS = 6,
       FMU_LAST_STATE = 6 };
#define FMU_B(s) (1 << (s))
static const char *const FMU_STATE_NAME[] = {"?", "Instantiated", "Initialization Mode", "stepComplete", "Terminated",
                                             "Event Mode", "Continuous-Time Mode"};
static const char *const FMU_STATE_LONG[] = {"?", "Instantiated (after fmi2Instantiate or fmi2Reset)", "Initialization Mode",
                                             "slaveInitialized (stepping)", "Terminated", "Event Mode",
                                             "Continuous-Time Mode"};

static const char *const FMU3_STATE_LONG[] = {"?", "Instantiated (after fmi3InstantiateCoSimulation, fmi3InstantiateModelExchange or fmi3Reset)",
                                              "Initialization Mode", "Step Mode", "Terminated", "Event Mode",
                                              "Continuous-Time Mode"};

/* 1 and the message of the refusal if `call` may not be made in `state` (`mask`: where it may), else 0;
 * `version` 2 or 3 names the states and the calls of that standard */
static inline int fmu_refusal_v(char *msg, size_t size, const char *call, int state, int mask, int version) {
  if (mask & FMU_B(state)) return 0;
  const char *const *names = version == 3 ? FMU3_STATE_LONG : FMU_STATE_LONG;
  char where[240] = "";
  for (int s = FMU_INSTANTIATED; s <= FMU_LAST_STATE; ++s)
    if (mask & FMU_B(s)) {
      if (where[0]) strncat(where, " or ", sizeof where - strlen(where) - 1);
      strncat(where, names[s], sizeof where - strlen(where) - 1);
    }
  const int running = FMU_B(FMU_STEP) | FMU_B(FMU_EVENT) | FMU_B(FMU_CONTINUOUS);
  const char *start = version == 3 ? "call fmi3EnterInitializationMode and fmi3ExitInitializationMode first"
                                   : "call fmi2SetupExperiment, fmi2EnterInitializationMode and fmi2ExitInitializationMode first";
  char hint[160];
  if (state == FMU_TERMINATED)
    snprintf(hint, sizeof hint, "the instance was terminated: fmi%dReset returns it to Instantiated", version);
  else if (mask & FMU_B(FMU_STEP)) snprintf(hint, sizeof hint, "%s", start);
  else if ((mask & FMU_B(FMU_EVENT)) && state == FMU_CONTINUOUS) snprintf(hint, sizeof hint, "call fmi%dEnterEventMode first", version);
  else if ((mask & FMU_B(FMU_CONTINUOUS)) && state == FMU_EVENT)
    snprintf(hint, sizeof hint, "call fmi%dEnterContinuousTimeMode first", version);
  else if ((mask & running) && !(FMU_B(state) & running)) snprintf(hint, sizeof hint, "%s", start);
  else if (mask & FMU_B(FMU_INIT)) snprintf(hint, sizeof hint, "call fmi%dEnterInitializationMode first", version);
  else snprintf(hint, sizeof hint, "only fmi%dReset returns an instance to Instantiated", version);
  snprintf(msg, size, "%s is not allowed in state %s: it is allowed in %s only (%s); nothing was done", call,
           names[state], where, hint);
  return 1;
}

static inline int fmu_refusal(char *msg, size_t size, const char *call, int state, int mask) {
  return fmu_refusal_v(msg, size, call, state, mask, 2);
}

/* -- numbers in messages ----------------------------------------------------------------------------- */
/* Python's repr of a float: the shortest digits that read back as v, in fixed notation for
 * 1e-4 <= |v| < 1e16 (with ".0" when integral), else d.ddde+XX: 0.5, 0.0, -1.0, 1e-05, 1e+16, nan, inf */
static inline const char *fmu_repr(char out[40], double v) {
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
    if (*p >= '0' && *p <= '9' && nd < 23) digits[nd++] = *p;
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

/* the message as the logger's format string (many hosts format it): no '%' in it */
static inline void fmu_no_percent(char *msg, size_t size, const char *raw) {
  size_t k = 0;
  for (const char *q = raw; *q && k + 1 < size; ++q) msg[k++] = *q == '%' ? '#' : *q;
  msg[k] = '\0';
}

/* -- FMU-state handles ------------------------------------------------------------------------------- */
typedef struct fmu_handle {
  struct fmu_handle *next;
  uintptr_t id;  /* what the master holds as its fmi2FMUstate: a serial number, never reused */
  int fmi_state; /* the FMI state saved with it */
  void *data;    /* what the owner keeps: the layer's snapshot, or pythonfmu's state */
} fmu_handle_t;

/* the next state's id: a serial number (odd, never 0), so a freed state's id is never a live one's */
static inline uintptr_t fmu_next_id(void) {
  static uintptr_t serial = 0;
  return (__atomic_add_fetch(&serial, 1, __ATOMIC_RELAXED) << 4) | 0x9;
}

static inline fmu_handle_t *fmu_find(fmu_handle_t *list, const void *s) {
  for (fmu_handle_t *h = list; h; h = h->next)
    if ((const void *)h->id == s) return h;
  return NULL;
}

static inline void fmu_unlink(fmu_handle_t **list, fmu_handle_t *h) {
  for (fmu_handle_t **p = list; *p; p = &(*p)->next)
    if (*p == h) { *p = h->next; return; }
}

#define FMU_LIVE_MESSAGE "%s: FMUstate %p is not a live FMU state of this instance (freed, of another instance, or not an " \
  "FMU state at all); nothing was done"

/* -- the serialized envelope ------------------------------------------------------------------------- */
enum { FMU_ENVELOPE_VERSION = 1, FMU_GUID_BYTES = 64, FMU_HEADER = 8 + 4 + 4 + 8 + 8 + FMU_GUID_BYTES };

static inline uint64_t fmu_fnv1a(const unsigned char *p, size_t n, uint64_t h) {
  for (size_t i = 0; i < n; ++i) { h ^= p[i]; h *= 1099511628211ull; }
  return h;
}

static inline uint64_t fmu_checksum(const char *guid, const unsigned char *payload, size_t n, uint32_t fmi_state) {
  uint64_t h = fmu_fnv1a((const unsigned char *)guid, strlen(guid), 14695981039346656037ull);
  h = fmu_fnv1a((const unsigned char *)&fmi_state, sizeof fmi_state, h);
  return fmu_fnv1a(payload, n, h);
}

/* write the header in front of the n payload bytes already at b + FMU_HEADER */
static inline void fmu_seal(char *b, const char magic[8], const char *guid, uint32_t fmi_state, size_t n) {
  uint32_t version = FMU_ENVELOPE_VERSION;
  uint64_t len = n, sum = fmu_checksum(guid, (const unsigned char *)b + FMU_HEADER, n, fmi_state);
  char g[FMU_GUID_BYTES] = {0};
  strncpy(g, guid, FMU_GUID_BYTES - 1);
  memcpy(b, magic, 8); memcpy(b + 8, &version, 4); memcpy(b + 12, &fmi_state, 4); memcpy(b + 16, &len, 8);
  memcpy(b + 24, &sum, 8); memcpy(b + 32, g, FMU_GUID_BYTES);
}

/* check the envelope of `size` bytes: 0 with the FMI state and the payload's length, or 1 and why not
 * (`expect`: the payload's length the owner needs, 0 for any; `max_state`: the last FMI state it saves) */
static inline int fmu_unseal(const char *call, const char *b, size_t size, const char magic[8], const char *guid,
                             size_t expect, uint32_t max_state, uint32_t *fmi_state, size_t *n, char *msg, size_t msize) {
  if (!b || size < FMU_HEADER || memcmp(b, magic, 8) != 0) {
    snprintf(msg, msize, "%s: the %zu bytes are not a serialized state of this FMU (no %.8s header); "
             "nothing was done", call, b ? size : (size_t)0, magic);
    return 1;
  }
  uint32_t version, fs;
  uint64_t len, sum;
  char g[FMU_GUID_BYTES + 1] = {0};
  memcpy(&version, b + 8, 4); memcpy(&fs, b + 12, 4); memcpy(&len, b + 16, 8); memcpy(&sum, b + 24, 8);
  memcpy(g, b + 32, FMU_GUID_BYTES);
  if (strcmp(g, guid) != 0) {
    snprintf(msg, msize, "%s: the state is of another build (GUID %.64s, this FMU's is %s); nothing "
             "was done", call, g, guid);
    return 1;
  }
  if (version != FMU_ENVELOPE_VERSION || fs < FMU_INSTANTIATED || fs > max_state || len != size - FMU_HEADER ||
      (expect && len != expect)) {
    snprintf(msg, msize, "%s: the state's header is damaged or truncated (%zu bytes, %llu announced); "
             "nothing was done", call, size - FMU_HEADER, (unsigned long long)len);
    return 1;
  }
  if (fmu_checksum(guid, (const unsigned char *)b + FMU_HEADER, (size_t)len, fs) != sum) {
    snprintf(msg, msize, "%s: the state's bytes are corrupted (checksum mismatch); nothing was done", call);
    return 1;
  }
  *fmi_state = fs;
  *n = (size_t)len;
  return 0;
}

/* -- what an FMU of this project does not provide in co-simulation ------------------------------------ */
/* fmi2Get*Status (4.2.3): allowed in stepComplete and Terminated; no status is ever available */
static inline int fmu_status_inquiry(char *msg, size_t size, const char *call, int state, int kind, const void *value) {
  if (state != FMU_STEP && state != FMU_TERMINATED) {
    snprintf(msg, size, "%s: not allowed in state %s: it is allowed after fmi2ExitInitializationMode only; nothing was done",
             call, FMU_STATE_NAME[state]);
    return 3;
  }
  if (!value) {
    snprintf(msg, size, "%s: the value argument is NULL", call);
    return 3;
  }
  if (kind < 0 || kind > 3) {
    snprintf(msg, size, "%s: status kind %d is invalid: it must be fmi2DoStepStatus (0), fmi2PendingStatus (1), "
             "fmi2LastSuccessfulTime (2) or fmi2Terminated (3)", call, kind);
    return 3;
  }
  snprintf(msg, size, "%s: status kind %d is not available: this FMU steps synchronously (fmi2DoStep never returns "
           "fmi2Pending or fmi2Discard)", call, kind);
  return 2;
}

#define FMU_CANCEL_MESSAGE "fmi2CancelStep: not allowed in state %s: it is allowed while an asynchronous step is in progress " \
  "only, and this FMU's fmi2DoStep never returns fmi2Pending (it steps synchronously); nothing was done"
#define FMU_INPUT_DERIVATIVES_MESSAGE "fmi2SetRealInputDerivatives in state %s: not provided by this FMU (canInterpolateInputs " \
  "is false: inputs are held constant over a step); nothing was done"
#define FMU_OUTPUT_DERIVATIVES_MESSAGE "fmi2GetRealOutputDerivatives in state %s: not provided by this FMU " \
  "(maxOutputDerivativeOrder is 0); nothing was done"
#define FMU_READABLE_MESSAGE "%s: not allowed in state Instantiated: variables can be read from Initialization Mode on (call " \
  "fmi2EnterInitializationMode first); nothing was done"
#define FMU_ARRAYS_MESSAGE "%s: nvr = %zu but the value reference or value array is NULL; nothing was done"

#endif
