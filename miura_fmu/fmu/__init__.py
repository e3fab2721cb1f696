"""The builders of the FMI 2.0 co-simulation FMU and of the SSP system around it.

`builder` (what ``miura build-fmu`` / `build_fmu.py` call: the native FMU, or the pythonfmu FMU with
the run-time package and the scene staged), `variable_table` (the FMU's variables, one table),
`model_description` (both FMUs' modelDescription.xml from it), `native` (the FMU engine's binary per
platform: ``engine/miura_engine.c`` over the model, with ``engine/fmi2_native.c`` for the native
FMU), `script` (the thin slave pythonfmu executes per instance; it forwards to the engine through
`miura_fmu.runtime.fmu_engine`), `documentation`
(index.html, model.png, the reference result), `units` (FMI unit definitions), `shim.c` (the
status shim in front of pythonfmu's library), `bus` (the spacecraft bus FMU's script), `ssp` (the
SSP system) and `cli` (``miura build-fmu``).

It may import anything below it: `casadi_model` (to build the model), `miura_fmu.runtime`, the
scenes and simulate (for the reference result).
"""
