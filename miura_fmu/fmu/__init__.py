"""The builders of the FMI 2.0 co-simulation FMU and of the SSP system around it.

`builder` (what ``miura build-fmu`` / `build_fmu.py` call: stages the run-time package, the compiled
model and the scene for pythonfmu, post-processes the modelDescription), `script` (the thin slave
pythonfmu executes per instance; it forwards to `miura_fmu.runtime.tube_fmu`), `documentation`
(index.html, model.png, the reference result), `units` (FMI unit definitions), `shim.c` (the
status shim in front of pythonfmu's library), `bus` (the spacecraft bus FMU's script), `ssp` (the
SSP system) and `cli` (``miura build-fmu``).

It may import anything below it: `casadi_model` (to build the model), `miura_fmu.runtime`, the
scenes and simulate (for the reference result).
"""
