"""The layers, checked on the source: who may import whom, no private names across modules, no import cycle,
no module over 400 lines, one C interface of the compiled model under every compiled run, and a run time that
works with casadi made unimportable.

    miura_fmu.runtime   casadi-free; imports nothing else of the project
    casadi_model        the symbolic model; imports only the runtime's declarations, parameter
                        object and variable tables (codegen.RUNTIME_SOURCES, which its cache key
                        hashes) and the library loader's hook, nothing else of miura_fmu
    the rest            miura_fmu's other modules, fmu/, studies/, benchmarks: anything below
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from casadi_model.codegen import RUNTIME_SOURCES
from fmu_helpers import run_without

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("casadi_model", "miura_fmu")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path, top_level_only: bool = False) -> list[tuple[str, str | None, int]]:
    """(module imported, name imported from it or None, line) for every import in the file."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    out = []
    for node in nodes:
        if isinstance(node, ast.Import):
            out += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            for a in node.names:
                sub = f"{mod}.{a.name}"
                out.append((sub, None, node.lineno) if sub in MODULES else (mod, a.name, node.lineno))
    return out


def _project(mod: str) -> bool:
    return mod.split(".")[0] in PACKAGES


def test_the_runtime_imports_nothing_above_it():
    bad = []
    for name, path in MODULES.items():
        if name == "miura_fmu.runtime" or name.startswith("miura_fmu.runtime."):
            for mod, _, line in _imports(name, path):
                allowed = mod in ("miura_fmu", "miura_fmu.runtime") or mod.startswith("miura_fmu.runtime.")
                if mod.split(".")[0] == "casadi" or (_project(mod) and not allowed):
                    bad.append(f"{path.relative_to(ROOT)}:{line} imports {mod}")
    assert not bad, "\n".join(bad)


def test_casadi_model_imports_only_the_runtime_below_it():
    shaping = {f"miura_fmu.runtime.{Path(n).stem}" for n in RUNTIME_SOURCES if n.endswith(".py")}
    hooks = {"miura_fmu.runtime", "miura_fmu.runtime.library"}  # paths and the Jacobian builder's hook
    bad = []
    for name, path in MODULES.items():
        if name.split(".")[0] != "casadi_model":
            continue
        for mod, _, line in _imports(name, path):
            if mod.split(".")[0] == "miura_fmu" and mod not in shaping | hooks:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {mod} (casadi_model may import "
                           f"{', '.join(sorted(shaping | hooks))})")
    assert not bad, "\n".join(bad)


def test_no_private_name_is_imported_from_another_module():
    bad = []
    for name, path in MODULES.items():
        for mod, imported, line in _imports(name, path):
            if _project(mod) and imported and imported.startswith("_") and mod != name:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {mod}.{imported}")
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    graph = {name: {mod for mod, _, _ in _imports(name, path, top_level_only=True) if mod in MODULES and mod != name}
             for name, path in MODULES.items()}
    # a package's __init__ is imported with each of its modules: an edge to it is an edge to the package
    state: dict[str, int] = {}
    cycles = []

    def visit(n: str, stack: list[str]) -> None:
        state[n] = 1
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                cycles.append(" -> ".join(stack[stack.index(m):] + [m]))
            elif m not in state:
                visit(m, stack + [m])
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n, [n])
    assert not cycles, "\n".join(cycles)


def test_no_module_is_over_400_lines():
    files = [*MODULES.values(), *sorted((ROOT / "benchmarks").glob("*.py")), *sorted((ROOT / "tests").glob("*.py")),
             ROOT / "build_fmu.py"]
    long = [f"{p.relative_to(ROOT)}: {n} lines" for p in files if (n := len(p.read_text().splitlines())) > 400]
    assert not long, "\n".join(long)


def test_every_package_says_what_it_is_for_and_what_it_may_import():
    for name, path in MODULES.items():
        if path.name == "__init__.py":
            doc = ast.get_docstring(ast.parse(path.read_text()))
            assert doc and "import" in doc, f"{path.relative_to(ROOT)} has no docstring saying what it may import"


#: what the compiled model's C interface does in one place only: (what, pattern, the one file that may hold it)
ONE_PLACE = (
    ("the Cholesky factor of M", r"\bint chol\(", "miura_chol.h"),
    ("the generated functions' work arrays allocated", r"\bmiura_work_alloc\(&", "miura_model.h"),
    ("M(q) and f evaluated", r"MIURA_CALL\([^;]*\bmz_(mass|force|inertia|dynamics)\)|\bmz_(mass|force|inertia|dynamics)\(\w+->", "miura_model.h"),
    ("dF/dx's blocks assembled", r"J\[\(n \+ r\) \+ \(n \+ c\)", "miura_model.h"),
    ("the Dormand-Prince tableau", r"35\.0 / 384", "miura_dopri5.h"),
    ("a CVODE forward problem made", r"\bCVodeCreate\((?!int )", "miura_cvode_glue.h"),
    ("the status of a failed CVODE call", r"case -8: case -9", "miura_cvode_glue.h"),
    ("the statuses' codes", r"X\(ST_OK", "miura_shared.h"),
)


@pytest.mark.parametrize("what, pattern, home", ONE_PLACE, ids=[w for w, _, _ in ONE_PLACE])
def test_every_compiled_run_shares_one_c_interface_of_the_model(what, pattern, home):
    """The model library's integrators, in-process CVODE, the FMUs' engine and the damping design's forward and
    adjoint runs do these through the same code (csrc/miura_model.h and the headers beside it), not copies."""
    files = sorted(p for ext in ("*.c", "*.h") for p in (ROOT / "miura_fmu").rglob(ext))
    found = [p.relative_to(ROOT).as_posix() for p in files if re.search(pattern, p.read_text())]
    assert found == [f"miura_fmu/runtime/csrc/{home}"], f"{what}: in {found}, expected in {home} only"


@pytest.fixture(scope="module")
def nominal_library():
    from miura_fmu.simulate import model_library

    return model_library(6, ("transverse", "damping"))


def test_the_runtime_runs_with_casadi_unimportable(tmp_path, nominal_library):
    """Every module of the run-time package imports, and a compiled model steps, in an interpreter
    where `import casadi` and `import casadi_model` fail."""
    proc = run_without(tmp_path, ("casadi", "casadi_model"), f"""
        import importlib, pkgutil, sys
        import miura_fmu.runtime as rt
        names = [m.name for m in pkgutil.walk_packages(rt.__path__, "miura_fmu.runtime.")]
        for n in names:
            importlib.import_module(n)
        import numpy as np
        from miura_fmu.runtime.params import TubeParameters
        model = rt.CompiledModel.load({str(nominal_library)!r})  # declares its effects' parameters
        P = TubeParameters()
        inst = model.instance()
        p = np.array(P.values_for(model.param_names))
        x = inst.start_state(P.start_values(model.n_dof), p)
        u, opts = np.zeros(max(model.n_input, 1)), rt.SolverOptions("dopri5").vector()
        for k in range(100):
            assert inst.advance(k * 1e-3, (k + 1) * 1e-3, x, p, u, opts, model.methods["dopri5"], 1.0) == 0
        assert not any(k.split(".")[0] in ("casadi", "casadi_model") for k, v in sys.modules.items() if v is not None)
        print(",".join(sorted(names)), float(x[0]))
    """, path=(str(ROOT),))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    names, theta1 = proc.stdout.split()
    modules = {f"miura_fmu.runtime.{f.stem}" for f in (ROOT / "miura_fmu" / "runtime").glob("*.py") if f.stem != "__init__"}
    assert set(names.split(",")) == modules and 0 < float(theta1) < 3.2  # every module of the package imported
