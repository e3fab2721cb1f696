"""Parameter sweeps (miura_fmu.studies.sweep, `miura sweep`): rows equal direct simulate() calls, failed
points are recorded, resume computes only the missing points, a Dask cluster gives the same rows.

Tolerance: none, with ``batch=1``: every point runs the same compiled library with the same inputs, so a sweep row
must be bit-identical to a direct `simulate()` of that point (the CSV stores floats with repr, which round-trips
exactly); only `wall_time` and `point_time` differ. The batched (lockstep) rows, the default, are checked against
these in tests/test_lockstep.py.
"""
import csv
import math

import pytest

from miura_fmu import cli
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import simulate
from miura_fmu.studies.sweep import (INDEX_COLUMNS, SweepError, make_points, parse_grid, parse_values, point_key,
                                     read_points_csv, sweep)
from miura_fmu.tables import read_csv

C0 = [0.002, 0.005, 0.01, 0.02]
FIXED = {"t_end": 1.0}
TIMING = ("wall_time", "point_time")
FLOATS = ("settling_time_x", "settling_time_y", "overshoot_x", "overshoot_y_plus", "overshoot_y_minus",
          "x_tip_final", "y_tip_final", "max_theta")


def _same(a, b):
    return (math.isnan(a) and math.isnan(b)) if isinstance(a, float) and math.isnan(a) else a == b


def _by_key(rows, names):
    out = {}
    for r in rows:
        k = point_key(r, names)
        assert k not in out, f"point {k} appears twice"
        out[k] = r
    return out


@pytest.fixture(scope="module")
def scene():
    return load_scene("paper-nominal")


@pytest.fixture(scope="module")
def direct(scene):
    """Direct simulate() summaries of the C0 points."""
    return {c0: simulate(scene.with_overrides({"c0": c0, **FIXED})).summary() for c0 in C0}


@pytest.fixture(scope="module")
def local_csv(tmp_path_factory, scene):
    out = tmp_path_factory.mktemp("sweep") / "local.csv"
    res = sweep(scene, {"c0": C0}, fixed=FIXED, out=out, workers=2, progress=False, batch=1)
    assert (res.total, res.computed, res.failed, res.skipped) == (4, 4, 0, 0)
    return out


def test_local_sweep_rows_equal_direct_simulate(local_csv, direct):
    with open(local_csv, newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["c0", "t_end", *INDEX_COLUMNS]
    rows = read_csv(local_csv)
    assert sorted(r["c0"] for r in rows) == C0
    for r in rows:
        s = direct[r["c0"]]
        assert r["t_end"] == 1.0
        for c in FLOATS + ("settled", "status", "status_code", "message", "rhs_evaluations", "steps"):
            assert _same(r[c], s[c]), f"c0 = {r['c0']}: `{c}` = {r[c]!r} in the sweep, {s[c]!r} directly"
        assert r["warnings"] == " | ".join(s["warnings"])
        assert r["wall_time"] > 0 and r["point_time"] >= r["wall_time"]
    # the points differ: damping changes the settling time
    assert len({r["settling_time_x"] for r in rows}) == 4


def test_failed_point_is_recorded_and_others_complete(tmp_path, scene, direct):
    out = tmp_path / "fail.csv"
    res = sweep(scene, points=[{"c0": 0.005, "k": 0.02}, {"c0": 0.005, "k": -1.0}, {"c0": 0.01, "k": 0.02}],
                fixed=FIXED, out=out, workers=2, progress=False, batch=1)
    assert (res.computed, res.failed) == (3, 1)
    rows = {(r["k"], r["c0"]): r for r in read_csv(out)}
    bad = rows[(-1.0, 0.005)]
    assert bad["status"] == "error" and bad["status_code"] == -1
    assert "`k`" in bad["message"] and "-1" in bad["message"] and "> 0" in bad["message"]
    assert math.isnan(bad["settling_time_x"]) and bad["steps"] == 0
    for c0 in (0.005, 0.01):
        good = rows[(0.02, c0)]
        assert good["status"] == "success"
        assert good["settling_time_x"] == direct[c0]["settling_time_x"]


def test_cli_exit_code_is_1_when_a_point_fails(tmp_path, capsys):
    out = tmp_path / "cli.csv"
    rc = cli.main(["sweep", "--grid", "k=-1,0.02", "--set", "t_end=0.2", "--out", str(out), "--workers", "1",
                   "--no-progress"])
    text = capsys.readouterr().out
    assert rc == 1
    assert "done 2 (1 failed)" in text and "parameter `k` = -1.0" in text
    assert len(read_csv(out, parse=False)) == 2


def test_resume_computes_only_missing_points(tmp_path, scene):
    out = tmp_path / "resume.csv"
    grid = {"c0": [0.005, 0.01, 0.02], "mu": [5.0, 20.0]}
    fixed = {"t_end": 0.5}
    first = sweep(scene, grid, fixed=fixed, out=out, workers=2, progress=False, batch=1)
    assert (first.total, first.computed, first.skipped) == (6, 6, 0)
    names = ["c0", "mu", "t_end"]
    full = _by_key(read_csv(out, parse=False), names)

    # delete two rows and tear the last one as if the run had been killed while writing it
    lines = out.read_text().splitlines(keepends=True)
    removed = [lines[2], lines[4]]
    kept = [ln for i, ln in enumerate(lines) if i not in (2, 4)]
    torn = kept[-1]
    out.write_text("".join(kept[:-1]) + torn[: len(torn) // 2])
    missing = {point_key(r, names) for r in csv.DictReader([lines[0], *removed, torn])}

    second = sweep(scene, grid, fixed=fixed, out=out, workers=2, progress=False, batch=1)
    assert (second.total, second.computed, second.skipped) == (6, 3, 3)
    assert {point_key(r, names) for r in second.rows} == missing

    final = _by_key(read_csv(out, parse=False), names)  # _by_key asserts each point once
    assert set(final) == set(full)
    for k, r in final.items():
        for c in FLOATS + ("steps", "rhs_evaluations", "status"):
            assert r[c] == full[k][c], f"{k}: `{c}` changed on recomputation"

    third = sweep(scene, grid, fixed=fixed, out=out, workers=2, progress=False, batch=1)
    assert (third.computed, third.skipped) == (0, 6)
    assert len(read_csv(out, parse=False)) == 6


def test_resume_refuses_a_file_of_another_sweep(tmp_path, scene, local_csv):
    out = tmp_path / "other.csv"
    out.write_text(local_csv.read_text())
    with pytest.raises(SweepError, match=r"parameter columns .*'c0', 't_end'.*\['mu', 't_end'\]"):
        sweep(scene, {"mu": [5.0]}, fixed=FIXED, out=out, workers=1, progress=False)


def test_point_key_is_robust_to_float_noise():
    assert point_key({"mu": 0.1 + 0.2}, ["mu"]) == point_key({"mu": 0.3}, ["mu"])
    assert point_key({"N": 6}, ["N"]) == point_key({"N": "6.0"}, ["N"])
    assert point_key({"mu": 0.3}, ["mu"]) != point_key({"mu": 0.3000001}, ["mu"])
    lin = parse_values("mu", "1:50:50")
    assert len(lin) == 50 and point_key({"mu": lin[16]}, ["mu"]) == point_key({"mu": 17}, ["mu"])


def test_grid_and_list_specifications(tmp_path):
    assert parse_values("k", "0.005:0.05:3") == pytest.approx([0.005, 0.0275, 0.05], rel=1e-15)
    assert parse_values("k", "1e-3:1e-1:3:log") == pytest.approx([1e-3, 1e-2, 1e-1], rel=1e-12)
    assert parse_values("N", "2,4") == [2, 4] and all(isinstance(v, int) for v in parse_values("N", "2,4"))
    pts = make_points(parse_grid(["mu=1,2", "k=0.01,0.02,0.03"]), fixed={"t_end": 2})
    assert len(pts) == 6 and pts[1] == {"mu": 1.0, "k": 0.02, "t_end": 2.0}
    f = tmp_path / "points.csv"
    f.write_text("c0,rho\n0.005,1.95\n# a comment\n0.01,2.5\n")
    listed = read_points_csv(f)
    assert listed == [{"c0": 0.005, "rho": 1.95}, {"c0": 0.01, "rho": 2.5}]
    crossed = make_points({"mu": [1, 2]}, listed)
    assert len(crossed) == 4 and crossed[0] == {"c0": 0.005, "rho": 1.95, "mu": 1.0}


@pytest.mark.parametrize("call,words", [
    (lambda: parse_grid(["muu=1:2:3"]), ["`muu`", "did you mean `mu`", "sweepable parameters"]),
    (lambda: parse_grid(["mu="]), ["mu", "empty grid"]),
    (lambda: parse_grid(["mu=1:x:3"]), ["`mu`", "'x'", "not a number"]),
    (lambda: parse_grid(["mu=1:2:0"]), ["n = '0'", "whole number >= 1"]),
    (lambda: parse_grid(["mu=1:2:2.5"]), ["n = '2.5'", "whole number >= 1"]),
    (lambda: parse_grid(["mu=0:2:3:log"]), ["log range", "a = 0.0"]),
    (lambda: parse_grid(["mu=1:2:3:lin"]), ["a:b:n:log", "'1:2:3:lin'"]),
    (lambda: parse_grid(["mu=a,b"]), ["`mu`", "'a'", "not a number"]),
    (lambda: parse_grid(["mu=1,,2"]), ["empty value", "'1,,2'"]),
    (lambda: parse_grid(["mu=inf"]), ["`mu`", "'inf'", "finite"]),
    (lambda: parse_grid(["N=2,6.0"]), ["`N`", "'6.0'", "whole number"]),
    (lambda: parse_grid(["k=[0.01, 0.02]"]), ["`k`", "not a list"]),
    (lambda: parse_grid(["mu=1", "mu=2"]), ["`mu`", "twice"]),
    (lambda: parse_grid(["mu"]), ["NAME=VALUES", "'mu'"]),
    (lambda: make_points({"mu": []}), ["`mu`", "empty grid"]),
    (lambda: make_points({}), ["nothing to sweep"]),
    (lambda: make_points({"mu": [1]}, fixed={"mu": 2}), ["both set mu"]),
    (lambda: make_points({"k": [True]}), ["`k`", "True", "not a number", "bool"]),
    (lambda: make_points(points=[]), ["list of points is empty"]),
    (lambda: make_points(points=[{"mu": 1}, {"k": 1}]), ["point 2", "same parameters"]),
], ids=lambda x: x if isinstance(x, str) else None)
def test_invalid_specifications_name_parameter_value_and_rule(call, words):
    with pytest.raises(SweepError) as e:
        call()
    for w in words:
        assert w in str(e.value), f"{w!r} not in {str(e.value)!r}"


def test_invalid_list_files(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("c0,rhoo\n0.005,1.95\n")
    with pytest.raises(SweepError, match=r"`rhoo` \(did you mean `rho`\?\)"):
        read_points_csv(f)
    f.write_text("c0,rho\n0.005,heavy\n")
    with pytest.raises(SweepError, match=r"row 2: `rho` = 'heavy' is not a number"):
        read_points_csv(f)
    f.write_text("c0,rho\n0.005\n")
    with pytest.raises(SweepError, match=r"row 2: 1 values for 2 columns"):
        read_points_csv(f)
    with pytest.raises(SweepError, match="does not exist"):
        read_points_csv(tmp_path / "nope.csv")
    with pytest.raises(SweepError, match=r"`workers` = 0"):
        sweep(None, {"mu": [1]}, workers=0, progress=False)
    with pytest.raises(SweepError, match=r"`batch` = 5 is invalid: it must be a whole number from 1 to 4"):
        sweep(None, {"mu": [1]}, batch=5, progress=False)


def test_dask_cluster_gives_the_same_rows_as_local(tmp_path, local_csv, capsys):
    import dask.distributed as distributed
    out = tmp_path / "dask.csv"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        rc = cli.main(["sweep", "--grid", "c0=" + ",".join(map(str, C0)), "--set", "t_end=1.0",
                       "--scheduler", address, "--out", str(out), "--no-progress", "--batch", "1"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "done 4 (0 failed)" in text and "2 Dask workers" in text
    assert out.read_text().splitlines()[0] == local_csv.read_text().splitlines()[0]
    names = ["c0", "t_end"]
    remote, local = _by_key(read_csv(out, parse=False), names), _by_key(read_csv(local_csv, parse=False), names)
    assert set(remote) == set(local)
    for k in local:
        for c in local[k]:
            if c not in TIMING:
                assert remote[k][c] == local[k][c], f"{k}: `{c}` differs between Dask and local"


def test_every_build_happens_before_the_progress_bar(tmp_path):
    """A cold sweep of a rodas4 scene builds the model and its Jacobian once, in the parent, before the
    bar: every build message is a line of its own (the workers used to build the Jacobian each, and
    their messages ran into the bar's line). At N = 1 (2 DOF) the Jacobian is linked into the model library
    (`casadi_model.codegen.links_jacobian`): one build, no second library."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "MIURA_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.run([sys.executable, "-m", "miura_fmu.cli", "sweep", "stiff-creases", "--grid", "c0=0.01,0.02",
                           "--set", "N=1", "--set", "t_end=0.2", "--out", str(tmp_path / "s.csv"), "--workers", "2"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.replace("\r", "\n").splitlines()
    builds = [ln for ln in lines if "miura:" in ln]
    assert builds and all(ln.startswith("miura: ") for ln in builds), builds
    assert sum("compiled model" in ln for ln in builds) == 1, builds
    assert sum("compiled the Jacobian" in ln for ln in builds) == 0, builds
    first_bar = next(i for i, ln in enumerate(lines) if ln.startswith("sweep:"))
    assert all(lines.index(ln) < first_bar for ln in builds), lines
