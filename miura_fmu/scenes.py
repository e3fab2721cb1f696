"""Scenes: TOML files under `scenes/` that describe one situation to simulate.

A scene has the tables (all optional but `name`; SI units, angles in rad)::

    name, description
    [tube]        N, a_A, b, gamma_A, gamma_B
    [parameters]  k, mu, lambda, c0, rho, theta0  (c0: a number, or a list of 2N: one per half-cell)
    [initial]     theta, theta_dot      (a number for all half-cells, or a list of 2N)
    [effects]     <effect> = true/false, or [effects.<effect>] with its options (below)
    [simulation]  t_end, dt_out
    [solver]      method, rtol, atol, h, h_max, max_steps, dense (true: interpolate the outputs),
                  fmu_method (the method of the FMU built from the scene, when `method` runs in process
                  only, as cvode does; default: `method`)

Effect options (``enabled`` = true/false in every table; SI units)::

    [effects.contact]      angle (rad), stiffness (N m/rad^3), damping (N m s/rad^3)
    [effects.gravity]      g = [gx, gy, gz] (m/s^2)
    [effects.tip_load]     force_x, force_y (N)
    [effects.base_motion]  acc_x, acc_y (m/s^2)

An input (force_x, force_y, acc_x, acc_y) is a number (constant) or a piecewise-constant schedule
``[[t0, v0], [t1, v1], ...]`` (v_k from t_k on; 0 before t0), e.g. a load pulse
``force_y = [[0.0, 0.2], [0.05, 0.0]]``.

Unknown keys are errors with a "did you mean" hint; every value is validated.
"""
from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from miura_fmu.runtime.params import EFFECT_PARAMETERS as EFFECT_PARAMETER_DECLARATIONS
from miura_fmu.runtime.params import PAPER_EFFECT_PARAMETERS, PARAMETER_INFO, TubeParameters, start_problem
from .runtime.methods import FMU_METHODS
from .runtime.solver_options import SolverOptions
from casadi_model.effects import EFFECTS, declarations, normalize_effects

#: the shipped scenes: the top-level scenes/ folder, linked into the package so that a wheel ships it
SCENES_DIR = Path(__file__).resolve().parent / "scene_files"
DEFAULT_SCENE = "paper-nominal"

_TABLES = {
    "tube": ("N", "a_A", "b", "gamma_A", "gamma_B"),
    "parameters": ("k", "mu", "lambda", "c0", "rho", "theta0"),
    "initial": ("theta", "theta_dot"),
    "effects": None,  # validated against casadi_model.effects
    "simulation": ("t_end", "dt_out"),
    "solver": ("method", "rtol", "atol", "h", "h_max", "max_steps", "dense", "fmu_method"),
}
_TOP = ("name", "description") + tuple(_TABLES)

def _effect_options() -> tuple[dict, dict]:
    """From the effects' declarations: {effect: {option: parameter name, or a tuple for a vector
    option}} and {effect: {option: input name}}."""
    params: dict[str, dict] = {}
    inputs: dict[str, dict] = {}
    for d in declarations():
        opts: dict = {}
        for prm in d.parameters:
            if prm.option is None:
                continue
            if prm.option_index is None:
                opts[prm.option] = prm.name
            else:
                vec = list(opts.get(prm.option, ()))
                vec[prm.option_index:prm.option_index + 1] = [prm.name]
                opts[prm.option] = tuple(vec)
        if opts:
            params[d.name] = opts
        ins = {i.option: i.name for i in d.inputs if i.option}
        if ins:
            inputs[d.name] = ins
    return params, inputs


#: effect options that are model parameters: option -> parameter name (a tuple: a vector option)
#: effect options that are inputs: option -> input name
EFFECT_PARAMETERS, EFFECT_INPUTS = _effect_options()

#: names accepted by `Scene.with_overrides` (the CLI's --set): the model's parameters, t_end and
#: dt_out, then the parameters of the further effects
OVERRIDES = (tuple(n for n in PARAMETER_INFO if n not in EFFECT_PARAMETER_DECLARATIONS or n in PAPER_EFFECT_PARAMETERS)
             + ("t_end", "dt_out")
             + tuple(n for n in PARAMETER_INFO if n in EFFECT_PARAMETER_DECLARATIONS and n not in PAPER_EFFECT_PARAMETERS))


class SceneError(ValueError):
    """A scene file or a scene value is invalid."""


def _unknown(where: str, key: str, known) -> SceneError:
    hint = difflib.get_close_matches(key, list(known), n=1)
    extra = f" (did you mean `{hint[0]}`?)" if hint else ""
    return SceneError(f"{where}: unknown key `{key}`{extra}; known keys: {', '.join(known)}")


@dataclass(frozen=True)
class Scene:
    name: str
    params: TubeParameters = field(default_factory=TubeParameters)
    effects: tuple[str, ...] = ("transverse", "damping")
    t_end: float = 6.0
    dt_out: float = 1e-3
    solver: SolverOptions = field(default_factory=SolverOptions)
    description: str = ""
    path: Path | None = None
    #: input name -> piecewise-constant schedule ((t0, v0), (t1, v1), ...)
    inputs: dict = field(default_factory=dict)
    #: the method the FMU of this scene runs (None: `solver.method`); the FMU runs the library's methods only
    fmu_method: str | None = None

    @property
    def fmu_solver(self) -> SolverOptions:
        """The solver options of the FMU built from this scene: `solver` with `fmu_method`."""
        return replace(self.solver, method=self.fmu_method) if self.fmu_method else self.solver

    def __post_init__(self):
        if self.fmu_method is not None and self.fmu_method not in FMU_METHODS:
            raise SceneError(f"`solver.fmu_method` = {self.fmu_method!r} is invalid: the FMU runs "
                             f"{', '.join(FMU_METHODS)}")

        object.__setattr__(self, "effects", normalize_effects(self.effects))
        known = {n for e in self.effects for n in EFFECTS[e].inputs}
        for name, sched in self.inputs.items():
            if name not in known:
                owner = [e for e, m in EFFECT_INPUTS.items() if name in m.values()]
                why = f"effect `{owner[0]}` is not on" if owner else "no such input"
                raise SceneError(f"input `{name}` is given but {why}; inputs of this scene: {', '.join(sorted(known)) or 'none'}")
            last = -math.inf
            for t, v in sched:
                if not (math.isfinite(t) and math.isfinite(v)):
                    raise SceneError(f"input `{name}`: schedule entry [{t!r}, {v!r}] must be finite numbers")
                if t < 0 or t <= last:
                    raise SceneError(f"input `{name}`: schedule times must be >= 0 and increasing, got {t!r} after {last!r}")
                last = t
        for name in self.params.per_half_cell:
            if "damping" not in self.effects:
                raise SceneError(f"`{name}` is given per half-cell, but the `damping` effect is off; turn it on")
            if "transverse" not in self.effects:
                raise SceneError(
                    f"a per-half-cell `{name}` needs the `transverse` effect: without it all half-cells fold alike "
                    f"and only the sum of the {2 * self.params.N} values matters; give one number (their mean, "
                    f"{sum(getattr(self.params, name)) / (2 * self.params.N):.6g}) instead")
        if (problem := start_problem(self.params, self.effects.declarations)) is not None:
            raise SceneError(problem)
        for name in ("t_end", "dt_out"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise SceneError(f"`{name}` = {v!r} is invalid: it must be a finite number of seconds > 0")
        if self.dt_out > self.t_end:
            raise SceneError(f"`dt_out` = {self.dt_out!r} is invalid: it must not exceed `t_end` = {self.t_end!r}")
        n_out = self.t_end / self.dt_out
        if n_out > 5e7:
            raise SceneError(f"`t_end` / `dt_out` = {n_out:.3g} output times is too many (at most 5e7)")

    def with_overrides(self, values: dict[str, Any]) -> "Scene":
        """A copy with --set style overrides (names in OVERRIDES)."""
        pvals: dict[str, Any] = {}
        sc: dict[str, Any] = {}
        for name, v in values.items():
            if name not in OVERRIDES:
                hint = difflib.get_close_matches(name, OVERRIDES, n=1)
                extra = f" (did you mean `{hint[0]}`?)" if hint else ""
                raise SceneError(f"cannot set `{name}`{extra}; settable names: {', '.join(OVERRIDES)}")
            if name in ("t_end", "dt_out"):
                sc[name] = v
            else:
                pvals[name] = v
        params = TubeParameters.from_mapping(pvals, base=self.params) if pvals else self.params
        return replace(self, params=params, **sc)

    def input_schedule(self, name: str) -> tuple:
        return tuple(self.inputs.get(name, ()))

    @property
    def grid_size(self) -> int:
        return int(round(self.t_end / self.dt_out)) + 1


def scene_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise SceneError(f"scene file {p} does not exist")
        return p
    cand = SCENES_DIR / f"{name_or_path}.toml"
    if cand.exists():
        return cand
    names = list_scenes()
    hint = difflib.get_close_matches(str(name_or_path), names, n=1)
    extra = f" (did you mean `{hint[0]}`?)" if hint else ""
    raise SceneError(f"no scene `{name_or_path}`{extra}; shipped scenes: {', '.join(names)}; or give a path to a .toml file")


def list_scenes() -> list[str]:
    return sorted(p.stem for p in SCENES_DIR.glob("*.toml"))


def load_scene(name_or_path: str | Path = DEFAULT_SCENE) -> Scene:
    """Load and validate a scene by name (under scenes/) or path."""
    path = scene_path(name_or_path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{path}: malformed TOML: {e}") from None
    return scene_from_dict(data, path)


def _number(path, key, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SceneError(f"{path}: `{key}` = {v!r} has the wrong type: expected a number, got {type(v).__name__}")
    return v


def _schedule(path, where, v) -> tuple:
    """A number (constant from t = 0) or [[t, value], ...] -> ((t, value), ...)."""
    if isinstance(v, list):
        out = []
        for e in v:
            if not (isinstance(e, list) and len(e) == 2):
                raise SceneError(f"{path}: `{where}` entries must be [time, value] pairs, got {e!r}")
            out.append((float(_number(path, where, e[0])), float(_number(path, where, e[1]))))
        if not out:
            raise SceneError(f"{path}: `{where}` is an empty schedule; give a number or [[time, value], ...]")
        return tuple(out)
    return ((0.0, float(_number(path, where, v))),)


def scene_from_dict(data: dict, path: Path | str = "<scene>") -> Scene:
    for key in data:
        if key not in _TOP:
            raise _unknown(str(path), key, _TOP)
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise SceneError(f"{path}: `name` must be a non-empty string")
    for t, keys in _TABLES.items():
        if t in data and not isinstance(data[t], dict):
            raise SceneError(f"{path}: `{t}` must be a table ([{t}])")
        if keys is not None:
            for key in data.get(t, {}):
                if key not in keys:
                    raise _unknown(f"{path} [{t}]", key, keys)
    pvals: dict[str, Any] = {}
    for t in ("tube", "parameters"):
        for key, v in data.get(t, {}).items():
            if key == "c0" and isinstance(v, list):  # per-half-cell damping
                pvals[key] = [_number(path, f"{t}.{key}", e) for e in v]
            else:
                pvals[key] = _number(path, f"{t}.{key}", v)
    init = data.get("initial", {})
    for key, pname in (("theta", "theta_init"), ("theta_dot", "theta_dot_init")):
        if key in init:
            v = init[key]
            if isinstance(v, list):
                v = [_number(path, f"initial.{key}", e) for e in v]
            else:
                v = _number(path, f"initial.{key}", v)
            pvals[pname] = v

    effects = []
    inputs: dict[str, tuple] = {}
    for key, v in data.get("effects", {}).items():
        if key not in EFFECTS:
            raise _unknown(f"{path} [effects]", key, EFFECTS)
        if isinstance(v, bool):
            on = v
        elif isinstance(v, dict):
            on = v.get("enabled", True)
            if not isinstance(on, bool):
                raise SceneError(f"{path}: `effects.{key}.enabled` must be true or false")
            popts = EFFECT_PARAMETERS.get(key, {})
            iopts = EFFECT_INPUTS.get(key, {})
            allowed = ("enabled", *popts, *iopts)
            for opt, val in v.items():
                where = f"effects.{key}.{opt}"
                if opt == "enabled":
                    continue
                if opt not in allowed:
                    raise _unknown(f"{path} [effects.{key}]", opt, allowed)
                target = popts.get(opt) or iopts.get(opt)
                if isinstance(target, tuple):  # a vector option
                    if not isinstance(val, list) or len(val) != len(target):
                        raise SceneError(f"{path}: `{where}` = {val!r} must be a list of {len(target)} numbers")
                    for pname, comp in zip(target, val):
                        pvals[pname] = _number(path, where, comp)
                elif opt in popts:
                    pvals[target] = _number(path, where, val)
                else:
                    inputs[target] = _schedule(path, where, val)
        else:
            raise SceneError(f"{path}: `effects.{key}` = {v!r} must be true, false or a table of options")
        if on:
            effects.append(key)
    try:
        params = TubeParameters.from_mapping(pvals)
    except (ValueError, TypeError) as e:
        raise SceneError(f"{path}: {e}") from None
    for iname in list(inputs):  # inputs of a disabled effect are validated, then dropped
        owner = next(e for e, m in EFFECT_INPUTS.items() if iname in m.values())
        if owner not in effects:
            del inputs[iname]
    if "effects" not in data:
        effects = ["transverse", "damping"]
    sim = data.get("simulation", {})
    skw = {k: _number(path, f"simulation.{k}", v) for k, v in sim.items()}
    solver_kw = dict(data.get("solver", {}))
    fmu_method = solver_kw.pop("fmu_method", None)
    if fmu_method is not None and not isinstance(fmu_method, str):
        raise SceneError(f"{path}: `solver.fmu_method` = {fmu_method!r} must be a string")
    for k, v in solver_kw.items():
        if k == "method":
            if not isinstance(v, str):
                raise SceneError(f"{path}: `solver.method` = {v!r} must be a string")
        elif k == "max_steps":
            if isinstance(v, bool) or not isinstance(v, int):
                raise SceneError(f"{path}: `solver.max_steps` = {v!r} must be a whole number")
        elif k == "dense":
            if not isinstance(v, bool):
                raise SceneError(f"{path}: `solver.dense` = {v!r} must be true or false")
        else:
            _number(path, f"solver.{k}", v)
    try:
        solver = SolverOptions(**solver_kw)
        return Scene(name=name, params=params, effects=tuple(effects), solver=solver, fmu_method=fmu_method,
                     description=str(data.get("description", "")), path=Path(path), inputs=inputs, **skw)
    except SceneError as e:
        raise SceneError(f"{path}: {e}") from None
    except (ValueError, TypeError) as e:
        raise SceneError(f"{path}: {e}") from None
