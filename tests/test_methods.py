"""The one table of solver methods (`miura_fmu.runtime.methods`) and the one normalization of the
effects (`casadi_model.effects.EffectSet`): every consumer reads them, nobody restates them."""
from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from casadi_model import effects as effects_pkg
from casadi_model.effects import EFFECTS, EffectSet, normalize_effects
from miura_fmu import cli
from miura_fmu.runtime.library import CompiledModel
from miura_fmu.runtime.methods import FMU_METHODS, LIBRARY_METHODS, METHODS, OPTION_DEFAULTS, method
from miura_fmu.runtime.solver_options import SolverOptionError, SolverOptions
from miura_fmu.scenes import SceneError, load_scene
from miura_fmu.simulate import model_library, simulate

ROOT = Path(__file__).resolve().parent.parent


def test_the_table_is_what_the_library_and_the_options_know():
    sc = load_scene("paper-nominal")
    model = CompiledModel.load(model_library(sc.params.N, sc.effects))
    assert model.layout.methods == LIBRARY_METHODS
    src = (ROOT / "miura_fmu" / "runtime" / "csrc" / "miura_solvers.c").read_text()
    for name in LIBRARY_METHODS:  # its C code is the row's c_name
        assert f'X({METHODS[name].c_name}, "{name}")' in src
    assert set(FMU_METHODS) <= set(LIBRARY_METHODS) and "cvode" in METHODS and "cvode" not in FMU_METHODS
    for f, v in OPTION_DEFAULTS.items():
        assert getattr(SolverOptions(), f) == v
    with pytest.raises(SolverOptionError, match="one of rk4, dopri5, rodas4, cvode"):
        SolverOptions("euler")
    with pytest.raises(ValueError, match="solver method 'euler' is unknown"):
        method("euler")


def test_the_cli_and_the_scenes_read_the_table():
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    choices = next(a for a in sub.choices["simulate"]._actions if a.dest == "method").choices
    assert list(choices) == list(METHODS)
    sc = load_scene("paper-nominal")
    with pytest.raises(SceneError, match="the FMU runs " + ", ".join(FMU_METHODS)):
        replace(sc, fmu_method="cvode")


def test_no_method_is_named_outside_the_table():
    """No `== "rodas4"` (or any other method's name) in a branch outside the table: what a method needs
    or where it runs is read from its row."""
    pattern = re.compile(r"""(==|!=|\bin)\s*\(?\s*["'](rk4|dopri5|rodas4|cvode)["']""")
    bad = []
    for pkg in ("miura_fmu", "casadi_model"):
        for path in (ROOT / pkg).rglob("*.py"):
            if path.name == "methods.py":
                continue
            for i, line in enumerate(path.read_text().splitlines(), 1):
                if pattern.search(line):
                    bad.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not bad, "\n".join(bad)


def test_the_effects_are_validated_once_on_the_way_of_a_simulation(monkeypatch):
    """A scene validates its effects once, when it is made; the functions below take the EffectSet as
    it is (before, `normalize_effects` ran ten times on one `simulate` call's way)."""
    sc = load_scene("physical-deployment")
    assert type(sc.effects) is EffectSet and tuple(sc.effects) == ("transverse", "damping", "contact")
    simulate(sc)  # compiled and cached outside the count
    made = []
    original = EffectSet.__new__

    def counting(cls, effects):
        made.append(tuple(effects))
        return original(cls, effects)

    monkeypatch.setattr(EffectSet, "__new__", counting)
    r = simulate(sc)
    assert r.success and made == []
    assert normalize_effects(sc.effects) is sc.effects
    load_scene("physical-deployment")
    assert len(made) == 1


def test_effect_sets_are_checked_and_ordered():
    assert EffectSet(["damping", "transverse"]) == ("transverse", "damping")
    with pytest.raises(ValueError, match="did you mean `damping`"):
        EffectSet(["dampng"])
    with pytest.raises(ValueError, match="twice"):
        EffectSet(["damping", "damping"])
    with pytest.raises(TypeError, match="the string"):
        EffectSet("damping")
    assert [a.name for a in EffectSet(EFFECTS).accounts] == [a.name for a in effects_pkg.accounts(list(EFFECTS))]


def test_every_account_reads_the_same_way():
    """E_drag, E_contact, W_external and E_dissipated: attributes of every result (zeros where the
    effect is not built in) and `<name>_final` in every summary."""
    r = simulate(load_scene("paper-nominal"))
    names = [a.name for a in EffectSet(EFFECTS).accounts]
    assert {"E_dissipated", "E_contact", "E_drag", "W_external"} <= set(names)
    for n in names:
        v = getattr(r, n)
        assert v.shape == r.t.shape
        assert f"{n}_final" in r.summary()
    assert r.E_dissipated[-1] > 0 and np.all(r.E_drag == 0) and np.all(r.E_contact == 0)
    assert r.E_dissipated is r.accounts["E_dissipated"][0]
    with pytest.raises(AttributeError, match="no attribute `E_nothing`"):
        r.E_nothing
