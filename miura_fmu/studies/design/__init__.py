"""The damping design: optimal (per-half-cell, co-designed, robust) crease damping by IPOPT over CVODES.

- `settings`: `DesignSettings` (validated) and `DesignResult`;
- `derivative_library`: the compiled right-hand side and its Jacobian the design integrates (CasADi
  externals built from `casadi_model`'s generated partial derivatives);
- `problem`: the CVODES problem over them, the KS aggregates, the objective;
- `optimize`: the NLP and `optimize_damping`; `cli`: ``miura optimize-damping``.

A study: it may import anything below it (`casadi_model`, the runtime, scenes, simulate).
"""
