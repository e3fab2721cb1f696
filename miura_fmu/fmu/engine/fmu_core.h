/*
 * What the FMI layers (fmi2_layer.c, fmi3_layer.c) share: the instance, the services a model calls
 * (model.h), time and the communication points, the LogCategories, and the FMU states with their
 * serialized envelope. Each layer is the standard's functions of its version over this core, so a rule
 * that is the same in FMI 2.0 and FMI 3.0 is written once (fmu_core.c), and a model is written once
 * for both.
 *
 * Statuses are the standard's numbers, the same in both versions: 0 OK, 1 Warning, 2 Discard, 3 Error,
 * 4 Fatal (never returned). The interface types too: 0 Model Exchange, 1 co-simulation.
 */
#ifndef MIURA_FMU_CORE_H
#define MIURA_FMU_CORE_H

#include <stddef.h>

#include "fmi2_common.h"
#include "model.h"

/* the state masks of both layers (FMU_B of fmi2_common.h's states) */
#define ALL_STATES (FMU_B(FMU_INSTANTIATED) | FMU_B(FMU_INIT) | FMU_B(FMU_STEP) | FMU_B(FMU_TERMINATED) | \
                    FMU_B(FMU_EVENT) | FMU_B(FMU_CONTINUOUS))
#define RUNNING (FMU_B(FMU_STEP) | FMU_B(FMU_EVENT) | FMU_B(FMU_CONTINUOUS))
#define INSPECTABLE (ALL_STATES & ~FMU_B(FMU_INSTANTIATED))
#define SETTABLE (FMU_B(FMU_INSTANTIATED) | FMU_B(FMU_INIT) | RUNNING)
#define SETTABLE_DISCRETE (FMU_B(FMU_INSTANTIATED) | FMU_B(FMU_INIT) | FMU_B(FMU_STEP) | FMU_B(FMU_EVENT))
#define ME_STATES (FMU_B(FMU_EVENT) | FMU_B(FMU_CONTINUOUS))

/* the layer's instance */
struct fmu {
  int version;      /* 2 or 3: the standard the instance serves */
  const char *call; /* the call being served: the messages name it */
  /* the host's logger, called with the instance, a status, a category and the message (no '%') */
  void (*emit)(const fmu_t *f, int status, const char *category, const char *msg);
  const void *logger;                        /* the host's logging function (the layer's emit calls it) */
  void *env;                                 /* the host's componentEnvironment / instanceEnvironment */
  void *(*allocate)(size_t n, size_t size);  /* FMI 2.0's memory callbacks, or NULL (calloc and free) */
  void (*deallocate)(void *p);
  const void *intermediate_update;           /* FMI 3.0's intermediate-update callback, or NULL */
  void (*update)(fmu_t *f, double t);        /* the layer's call of it */
  int in_update;                             /* inside the host's intermediate-update callback */
  char name[256];
  int type, state;
  unsigned categories; /* the LogCategories switched on (bit i: category i of MODEL_CATEGORY_NAMES) */
  int quiet;           /* the master switched the error messages off */
  int early_return;    /* FMI 3.0 co-simulation: earlyReturnAllowed */
  double returned_at;  /* the time a step returned early at (fmu_return_early), NAN if it did not */
  double t, t0, t_stop, t_tol, snap_lo, snap_hi;
  fmu_handle_t *states;
  model_t *m;
};

/* a new instance like `probe` (callbacks, name, version, type) with the model's start values; NULL when it
 * cannot be made (reported, naming `call`) */
fmu_t *fmu_core_new(const fmu_t *probe);
void fmu_core_free(fmu_t *f);
int fmu_category_index(const char *name);
/* fmi2SetDebugLogging / fmi3SetDebugLogging */
int fmu_core_logging(fmu_t *f, int on, size_t n, const char *const cats[]);
void fmu_set_time(fmu_t *f, double t);
void fmu_set_stop(fmu_t *f, double t_stop);
/* the start time and, if defined and after it, the stop time: 0, or 3 and why not */
int fmu_core_experiment(fmu_t *f, double t0, int stop_defined, double t_stop);
void fmu_core_reset(fmu_t *f);
/* a call made in a state that does not allow it: 1 and reported (FMI 2.0 or 3.0 wording), else 0 */
int fmu_core_refused(fmu_t *f, int mask);
/* the checks of a co-simulation step from tc of h: 0 with its end t1 (stopTime within 1e-9 of it), or 3 */
int fmu_core_step_check(fmu_t *f, double tc, double h, double *t1);

/* FMU states: a handle's id is what the master holds */
int fmu_core_get_state(fmu_t *f, void **s);
int fmu_core_set_state(fmu_t *f, const void *s);
int fmu_core_free_state(fmu_t *f, void **s);
int fmu_core_state_size(fmu_t *f, const void *s, size_t *size);
int fmu_core_serialize(fmu_t *f, const void *s, char *b, size_t size);
int fmu_core_deserialize(fmu_t *f, const char *b, size_t size, void **s);

#endif
