"""Simulate several scenes of one compiled model at once, in lockstep: how a sweep runs its points in batches.

Up to `LANES` = 4 scenes that share the compiled model, the output grid, constant inputs and the solver options, and
that their options (or ``auto``) run by ``cvode``, are integrated as one system: CVODE over their stacked states
(miura_fmu/runtime/csrc/miura_cvode_lanes.h), whose right-hand side evaluates the four in one vector call
(``miura_rhs4``: ``mz_dynamics4``, casadi_model/lanes.py; AVX2 with glibc's vector math). The lanes do not couple:
dF/dx is block diagonal and each block is factored alone, and the error weights are sqrt(L) / (rtol |x| + atol), so
CVODE's error test over the whole holds every lane to the tolerances of its own run. The lanes share the step size:
each takes the steps the hardest of its group needs, so a sweep groups neighbouring points.

`simulate_many(scenes)` returns what `simulate` returns for each scene, in order. A group falls back to `simulate` one
scene at a time where a lane fails (a non-finite value, the end of the fold-angle domain, too many steps), where the
model library has no lanes code (`lanes_available`), or where the scenes cannot share a run (`can_share`); each
result's ``stats["lanes"]`` says how many scenes its run integrated (1: alone). A lockstep result's ``wall_time``
is its share of the group's integration (1/L) plus its own outputs; its work counts are the group's, but for the RHS
evaluations, which are the lane's own.
"""
from __future__ import annotations

import ctypes
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from .runtime.library import CompiledModel, as_pointer, monitor_columns
from .scenes import Scene
from .simulate import Prepared, SimulationResult, prepare, result, run

#: the scenes one lockstep run integrates at most (the width of the vector right-hand side)
LANES = 4
_dp = ctypes.POINTER(ctypes.c_double)


def lanes_available(model: CompiledModel) -> bool:
    """Whether this model library runs scenes in lockstep here: cvode runs it with the generated Jacobian
    (`miura_fmu.cvode.cheaper_jacobian`: the lanes' Jacobian is one lane's at a time), and it has the four-lane
    right-hand side (`CompiledModel.ensure_lanes`: its library built on first use) and the processor AVX2."""
    from .cvode import cheaper_jacobian

    if cheaper_jacobian(model) != "analytic" or not model.ensure_lanes():
        return False
    return int(model.lib.miura_lanes()) == LANES


def can_share(a: Prepared, b: Prepared) -> bool:
    """Whether two prepared scenes can be lanes of one run: one model library, one output grid without breakpoints
    of the inputs, the same inputs and solver options, both run by cvode."""
    return (a.model is b.model and a.opts == b.opts and a.opts.method_info.runs_in == "sundials"
            and len(a.segs) == len(b.segs) == 1 and a.tt is a.t and b.tt is b.t and np.array_equal(a.t, b.t)
            and np.array_equal(a.segs[0][1], b.segs[0][1]))


def _lockstep(group: Sequence[Prepared]) -> list[SimulationResult] | None:
    """The results of one lockstep run of the group (2..LANES scenes that `can_share`), or None where it failed."""
    from .cvode import SETTINGS, glue, glue_layout, option_vector, session_stats

    first = group[0]
    model, t, opts, u = first.model, first.t, first.opts, first.segs[0][1]
    L, nx = len(group), model.n_state
    if SETTINGS["jacobian"] == "dq":  # `cvode.settings(jacobian="dq")`: the lanes' Jacobian is the generated one
        return None
    lib = glue()
    model.ensure_jacobian()
    fn = lambda name: ctypes.cast(getattr(model.lib, name), ctypes.c_void_p)  # noqa: E731
    ws = [model.lib.miura_new() for _ in range(L)]
    session = None
    try:
        if not all(ws):
            raise MemoryError("could not allocate the model workspaces")
        session = lib.mcv_new_lanes(L, (ctypes.c_void_p * L)(*ws), fn("miura_rhs4"), fn("miura_jac"), nx, model.n_dof)
        if not session:
            return None
        lib.mcv_configure(session, SETTINGS["max_order"], int(SETTINGS["stability_detection"]))
        X = np.empty((L, t.size, nx))
        P = [np.ascontiguousarray(g.p, dtype=float) for g in group]
        for k, g in enumerate(group):
            X[k, 0] = g.x0
        uu = np.ascontiguousarray(u, dtype=float) if model.n_input else np.zeros(1)
        layout = glue_layout(lib)
        ov = option_vector(opts, layout["option"])
        reached = ctypes.c_int(0)
        t0 = time.perf_counter()
        st = lib.mcv_simulate_lanes(session, as_pointer(t), int(t.size), (_dp * L)(*[as_pointer(v) for v in P]),
                                    as_pointer(uu), as_pointer(ov), as_pointer(X), ctypes.byref(reached))
        wall = (time.perf_counter() - t0) / L
        if st or reached.value != t.size - 1:
            return None
        mon_names = layout["monitor"]
        mon = np.zeros(L * model.n_dof * len(mon_names))
        lib.mcv_monitors(session, as_pointer(mon))
        mon = mon.reshape(L, model.n_dof, len(mon_names))
        stats = [session_stats(lib, session, model, w) | {"lanes": L} for w in ws]
    finally:
        if session:
            lib.mcv_free(session)
        for w in ws:
            if w:
                model.lib.miura_free(w)
    out = []
    ev = model.instance()
    try:
        for k, g in enumerate(group):
            t1 = time.perf_counter()
            Y, D, post_status, _ = ev.post(X[k], g.p, u, ev.reference(g.x0, g.p))
            if post_status:
                return None
            w_out = time.perf_counter() - t1
            out.append(result(g, Y, D, 0, t.size - 1, stats[k], monitor_columns(mon[k], mon_names), "",
                              wall + w_out, w_out))
    finally:
        ev.close()
    return out


def simulate_many(scenes: Sequence[Scene | str | Path], library: str | Path | None = None,
                  lanes: int = LANES) -> list[SimulationResult]:
    """`simulate` of every scene, in order, consecutive scenes that can share a run in lockstep groups of up to
    `lanes` (module docstring; 1: every scene alone). ``library``: the compiled model of all of them (as for
    `simulate`)."""
    if isinstance(lanes, bool) or not isinstance(lanes, int) or not 1 <= lanes <= LANES:
        raise ValueError(f"`lanes` = {lanes!r} is invalid: it must be a whole number from 1 to {LANES}")
    prepared = [prepare(s, library=library) for s in scenes]
    results: list[SimulationResult | None] = [None] * len(prepared)
    i = 0
    while i < len(prepared):
        j = i + 1
        if lanes > 1 and prepared[i].opts.method_info.runs_in == "sundials" and lanes_available(prepared[i].model):
            while j < len(prepared) and j - i < lanes and can_share(prepared[i], prepared[j]):
                j += 1
        got = _lockstep(prepared[i:j]) if j - i > 1 else None
        for k in range(i, j):
            results[k] = got[k - i] if got else _alone(prepared[k])
        i = j
    return results  # type: ignore[return-value]


def _alone(pr: Prepared) -> SimulationResult:
    r = run(pr)
    r.stats["lanes"] = 1
    return r


__all__ = ["LANES", "can_share", "lanes_available", "simulate_many"]
