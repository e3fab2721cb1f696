"""miura-fmu: what runs the Miura-origami tube model, above its symbolic model (`casadi_model`).

- `miura_fmu.runtime`: the casadi-free run time (parameters, effect declarations, the solver
  methods and options, the compiled library's loader, the pythonfmu FMU's calls of the FMU engine,
  with the C every binary shares); it imports nothing else of the project.
- this package's modules (scenes, simulate, indexes, plots, animate, cli, cvode, tables,
  overrides, reference), `miura_fmu.fmu` (the builders of the FMU and the SSP system) and
  `miura_fmu.studies` (sweeps, the paper's figures, the damping design) may import anything below
  them: `casadi_model` and the runtime.

This file imports nothing: the FMU ships it with the runtime.
"""
