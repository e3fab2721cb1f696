/*
 * The native FMU: the FMI 2.0 co-simulation functions, each the engine's function of the same signature
 * (miura_engine.c). Nothing else is here: no Python, no resources, only the C library and libm.
 */
#include "miura_engine.h"

#define MFE_FORWARD(name, ret, params, args) MFE_EXPORT ret fmi2##name params { return mfe_fmi2##name args; }
MFE_FUNCTIONS(MFE_FORWARD)

MFE_EXPORT const char *fmi2GetTypesPlatform(void) { return mfe_fmi2GetTypesPlatform(); }
MFE_EXPORT const char *fmi2GetVersion(void) { return mfe_fmi2GetVersion(); }
MFE_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                         const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
  return mfe_fmi2Instantiate(name, type, guid, resources, cb, visible, loggingOn);
}
MFE_EXPORT void fmi2FreeInstance(fmi2Component c) { mfe_fmi2FreeInstance(c); }
