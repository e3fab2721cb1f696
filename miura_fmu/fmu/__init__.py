"""The builders of the FMI 2.0 FMU (co-simulation; Model Exchange natively) and of the SSP system around it.

`builder` (what ``miura build-fmu`` / `build_fmu.py` call: the native FMU, or the pythonfmu FMU with
the run-time package and the scene staged), `variable_table` (the FMU's variables, one table),
`model_description` (both FMUs' modelDescription.xml from it), `native` (the FMU's binary per
platform: the FMI 2.0 layer ``engine/fmi2_layer.c`` over the model files ``engine/tube_model.c`` and
``engine/bus_model.c``), `script` (the thin slave pythonfmu executes per instance; it forwards to the engine through
`miura_fmu.runtime.fmu_engine`), `documentation`
(index.html, model.png, the reference result), `units` (FMI unit definitions), `shim.c` (the
status shim in front of pythonfmu's library), `bus` (the spacecraft bus FMU's script), `ssp` (the
SSP system) and `cli` (``miura build-fmu``).

It may import anything below it: `casadi_model` (to build the model), `miura_fmu.runtime`, the
scenes and simulate (for the reference result).
"""
