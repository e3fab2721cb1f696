"""The scenarios of a design evaluated together, in this process or spread over worker processes.

A robust design needs, at each point w IPOPT asks for, J_i and the limits g_ij of every scenario i, and
their gradients: S independent compiled runs (a forward pass each; a forward and an adjoint pass for the
gradients). `Scenarios(probs, workers)` gives them in the order of the NLP's rows::

    values(w)   = [J_0 .. J_{S-1}, g_01 .. g_0L, g_11 .. g_1L, ..]
    jacobian(w) = the gradients (1 x n each) of the same outputs

With ``workers`` = W > 1, scenario i runs in slot i mod W: slot 0 is this process, slots 1 .. W-1 are
worker processes forked after the problems are built (they inherit them, compiled libraries loaded, and
build nothing), each answering for its scenarios over a pipe. This process sends every worker its
request, computes its own scenarios, then collects the answers: a point costs the slowest slot, not
the sum. The runs are the same code on the same inputs, so the results do not depend on W.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import traceback

import numpy as np


def default_workers(n_scenarios: int) -> int:
    """One slot per scenario, up to the machine's cores (this process is one of them); 1 where processes
    cannot fork (Windows)."""
    if "fork" not in mp.get_all_start_methods():
        return 1
    return max(1, min(n_scenarios, os.cpu_count() or 1))


class _Local:
    """The outputs (J, limits) of some scenarios' problems and their gradients, in this process."""

    def __init__(self, probs: list):
        self.probs = probs
        self.jacs = [p.fg.jacobian() for p in probs]
        self._w: np.ndarray | None = None
        self._values: list = []

    def values(self, w: np.ndarray) -> list[list[float]]:
        """The outputs at w (the last point's kept: the gradient there takes them as its inputs, and the
        CasADi path would integrate again)."""
        if self._w is None or not np.array_equal(w, self._w):
            out = []
            for p in self.probs:
                v = p.fg(w)
                out.append([float(x) for x in (v if isinstance(v, (list, tuple)) else [v])])
            self._w, self._values = np.array(w, dtype=float), out
        return self._values

    def jacobian(self, w: np.ndarray) -> list[list[np.ndarray]]:
        out = []
        for p, jac, y in zip(self.probs, self.jacs, self.values(w)):
            d = jac(w, *y)
            out.append([np.array(v, dtype=float) for v in (d if isinstance(d, (list, tuple)) else [d])])
        return out

    def work(self, w=None) -> list[dict]:
        """Each problem's work counts (``w`` unused: every request carries a point)."""
        return [dict(getattr(p.integrator, "work", {})) for p in self.probs]


def _serve(conn, local: _Local) -> None:
    """A worker's loop: (op, w) -> ("ok", answer) or ("error", text), until None or the pipe closes."""
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        if msg is None:
            return
        op, w = msg
        try:
            conn.send(("ok", getattr(local, op)(w)))
        except RuntimeError as e:  # a failed run: IPOPT treats the point as one it cannot evaluate
            conn.send(("error", str(e)))
        except Exception:
            conn.send(("error", traceback.format_exc()))


class Scenarios:
    """J and the limits of every scenario at w, and their gradients (see the module doc)."""

    def __init__(self, probs: list, workers: int = 1):
        self.S, self.L = len(probs), len(probs[0].limits)
        self.workers = max(1, min(int(workers), self.S))
        self.slots = [list(range(k, self.S, self.workers)) for k in range(self.workers)]
        self._local = _Local([probs[i] for i in self.slots[0]])
        self._remote: list = []  # (process, pipe) of slots 1 .. W-1
        if self.workers > 1:
            if "fork" not in mp.get_all_start_methods():
                raise ValueError(f"`workers` = {workers}: the scenario workers are forked processes, which this "
                                 "platform does not have; use workers=1")
            ctx = mp.get_context("fork")  # the workers inherit the built problems
            for k in range(1, self.workers):
                mine, theirs = ctx.Pipe()
                proc = ctx.Process(target=_serve, args=(theirs, _Local([probs[i] for i in self.slots[k]])),
                                   name=f"design-scenarios-{k}", daemon=True)
                proc.start()
                theirs.close()
                self._remote.append((proc, mine))

    def _gather(self, op: str, w) -> list:
        """Every scenario's answer to op, in scenario order."""
        for _, conn in self._remote:
            conn.send((op, w))
        errors: list = []
        try:
            per_slot = [getattr(self._local, op)(w)]
        except RuntimeError as e:  # the workers' answers are still read: the next request must find none waiting
            errors.append(str(e))
            per_slot = [None]
        for k, (proc, conn) in enumerate(self._remote, start=1):
            try:
                status, answer = conn.recv()
            except EOFError:
                raise RuntimeError(f"the design's worker process {k} (scenarios {self.slots[k]}) died "
                                   f"(exit code {proc.exitcode}); rerun with workers=1 to see why") from None
            if status == "error":
                errors.append(answer)
            per_slot.append(answer)
        if errors:
            raise RuntimeError(errors[0])
        out: list = [None] * self.S
        for slot, answers in zip(self.slots, per_slot):
            for i, a in zip(slot, answers):
                out[i] = a
        return out

    def _rows(self, op: str, w) -> list:
        """op's answers in the NLP's row order: every scenario's J, then every scenario's limits."""
        per = self._gather(op, np.asarray(w, dtype=float))
        return [o[0] for o in per] + [o[1 + j] for o in per for j in range(self.L)]

    def values(self, w: np.ndarray) -> list[float]:
        return self._rows("values", w)

    def jacobian(self, w: np.ndarray) -> list[np.ndarray]:
        return self._rows("jacobian", w)

    def work(self) -> list[dict]:
        """Each scenario's work counts (its compiled runs'; empty for CasADi's integrator)."""
        return self._gather("work", None)

    def close(self) -> None:
        for proc, conn in self._remote:
            try:
                conn.send(None)
                conn.close()
            except OSError:
                pass
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
        self._remote = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        if getattr(self, "_remote", None):
            self.close()


__all__ = ["Scenarios", "default_workers"]
