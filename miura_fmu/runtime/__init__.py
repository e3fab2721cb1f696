"""The casadi-free run time of the Miura tube: everything that runs a compiled model.

It imports numpy and ctypes, never casadi nor any other part of
the project; the pythonfmu FMU ships this package as it is (``resources/miura_fmu/runtime/``).

- `declaration`: what an effect declares (parameters, inputs, outputs, energy accounts), as data;
- `params`: `TubeParameters`, the one validated parameter object;
- `methods`: the one table of solver methods; `solver_options`: `SolverOptions` and its rules;
- `library`: `CompiledModel`, the ctypes loader of a compiled model (``libmiura.so`` + ``meta.json``);
- `variables`: the FMU's variable tables (units, descriptions, tunability);
- `fmu_engine`: the pythonfmu FMU's slave side, every FMI call forwarded through ctypes to the FMU
  engine in C (``miura_fmu/fmu/engine/``, the same engine the native FMU exports);
- ``csrc/``: the C every binary shares (the model's C interface ``miura_model.h``, the integrators, the CVODE
  glue, ``miura_shared.h``).

`casadi_model` (the symbolic model) imports `declaration`, `params` and `variables` from here, and
its code generation compiles ``csrc/miura_solvers.c`` into every model library.
"""
from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from .library import CompiledModel, SolverError, SolverLayout
from .params import TubeParameters
from .solver_options import SolverOptionError, SolverOptions

PACKAGE_DIR = Path(__file__).resolve().parent
CSRC = PACKAGE_DIR / "csrc"
#: the warnings every hand-written C file of the project compiles clean at (the integrators, the CVODE glue, the
#: FMI layers and models, the design's runs); CasADi's generated units add casadi_model.codegen.UNIT_WARNINGS' two
C_WARNINGS = ("-Wall", "-Wextra", "-Werror")


@functools.lru_cache(maxsize=None)
def digest(folder: str | Path | None = None) -> str:
    """A hash of the Python code of the run-time package in `folder` (default: this one) and of
    ``miura_fmu/__init__.py`` beside it: what an FMU records at build time and checks at run time
    (computed once per process and folder: the code does not change while it runs)."""
    root = Path(folder) if folder is not None else PACKAGE_DIR
    h = hashlib.sha256()
    for path in [root.parent / "__init__.py", *sorted(root.rglob("*.py"))]:
        if "__pycache__" in path.parts:
            continue
        h.update(path.relative_to(root.parent).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:20]


__all__ = ["CSRC", "CompiledModel", "SolverError", "SolverLayout", "SolverOptionError", "SolverOptions",
           "TubeParameters", "digest"]
