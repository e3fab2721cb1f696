"""The Section IV studies (miura_fmu.studies) in their --quick form: CSV columns, valid PNGs, spot values."""
from __future__ import annotations

import csv
import math

import pytest

from miura_fmu.reference import MU_CRIT_PAPER
from miura_fmu.studies import paper as studies
from miura_fmu.studies.paper import STUDY_COLUMNS, POINT_COLUMNS
from miura_fmu.tables import read_csv

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    d = tmp_path_factory.mktemp("studies")
    out = {}
    for name, fn in studies.STUDIES.items():
        out[name] = fn(quick=True, workers=2, results_dir=d, figures_dir=d)
    return out


def _header(path):
    with open(path, newline="") as fh:
        return next(csv.reader(fh))


def _png_ok(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    w, h = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert w > 300 and h > 200
    from matplotlib.image import imread

    img = imread(path)
    assert img.ndim == 3 and img.std() > 0.01  # not blank


@pytest.mark.parametrize("name, params", [
    ("fig7", ("lambda", "method")), ("fig8", ("k", "mu")), ("fig9", ("c0",)),
    ("fig10", ("a_A_over_b", "a_A", "gamma_A")), ("fig11", ("N",)),
])
def test_csv_columns_and_png(quick, name, params):
    res = quick[name]
    assert _header(res.csv) == list(params) + list(STUDY_COLUMNS)
    rows = read_csv(res.csv)
    assert rows and all(r["status"] == "success" for r in rows)
    for r in rows:
        for c in ("settling_time_x", "settling_time_y", "overshoot_x", "x_tip_final"):
            assert math.isfinite(r[c])
        assert r["overshoot_y_plus"] >= 0 >= r["overshoot_y_minus"]
    _png_ok(res.png)
    assert res.png.name.startswith(name + "_")


def test_configurations(quick):
    res = quick["fig12"]
    rows = read_csv(res.csv)
    assert [r["configuration"] for r in rows] == ["nested-in", "bulged-out"]
    assert {"settling_time_x", "overshoot_x", "x_tip_final"} <= set(rows[0])
    # the two configurations deploy to the same length (mirror images in theta)
    assert rows[0]["x_tip_final"] == pytest.approx(rows[1]["x_tip_final"], rel=0.05)
    _png_ok(res.png)


def test_named_points(quick, tmp_path):
    p = studies.named_points_csv(quick.values(), tmp_path / "points.csv")
    assert _header(p) == list(POINT_COLUMNS)
    pts = {(r["study"], r["point"]) for r in read_csv(p)}
    assert {("fig8", "Q1"), ("fig8", "Q2"), ("fig10", "S1"), ("fig10", "S2"), ("fig12", "bulged-out")} <= pts
    assert ("fig7", "P5") in pts  # the stiff point goes through rodas4
    p5 = next(r for r in read_csv(p) if r["point"] == "P5")
    assert p5["method"] == "rodas4" and p5["status"] == "success"


def test_histories_written(quick):
    for name in ("fig7", "fig8", "fig9", "fig10", "fig12"):
        h = quick[name].extra["histories"]
        cols = _header(h)
        assert cols[0] == "time" and len(cols) == 1 + 2 * len(quick[name].points)
        assert h.stat().st_size < 300_000


def test_c0_settling_time_decreases(quick):
    rows = {round(r["c0"], 6): r for r in read_csv(quick["fig9"].csv)}
    assert rows[0.001]["settling_time_x"] > rows[0.005]["settling_time_x"] > rows[0.02]["settling_time_x"]
    # more damping, less overshoot
    assert rows[0.001]["overshoot_x"] > rows[0.02]["overshoot_x"]


def test_stability_map_k_mu(quick):
    rows = read_csv(quick["fig8"].extra["stability"])
    ks = sorted({r["k"] for r in rows})
    assert len(ks) >= 2
    for k in ks:
        by_mu = {r["mu"]: r for r in rows if r["k"] == k}
        assert by_mu[5.0]["bistable"] is False and math.isnan(by_mu[5.0]["energy_barrier"])
        assert by_mu[20.0]["bistable"] is True and by_mu[20.0]["energy_barrier"] > 0
    assert quick["fig8"].extra["mu_crit"] == pytest.approx(MU_CRIT_PAPER, abs=0.01)
    # the barrier scales with k: the direct computation equals the scaled one
    for k, mu, direct, scaled in quick["fig8"].extra["checks"]:
        assert direct == pytest.approx(scaled, rel=1e-9)


def test_stability_geometry(quick):
    rows = read_csv(quick["fig10"].extra["stability"])
    assert rows and all(r["gamma_A"] < 75 * math.pi / 180 for r in rows)
    for r in rows:  # bistable at mu = 10 exactly when mu_crit < 10
        if math.isfinite(r["mu_crit"]) and abs(r["mu_crit"] - 10) > 0.05:
            assert r["bistable"] == (r["mu_crit"] < 10)


def test_lambda_stiff_points_use_rodas4(quick):
    from miura_fmu.scenes import load_scene

    assert load_scene("paper-nominal").solver.method == "auto"
    default = "cvode"  # what the scene's auto runs below STIFF_LAMBDA (tests/test_stiffness.py)
    rows = read_csv(quick["fig7"].csv)
    for r in rows:
        assert r["method"] == ("rodas4" if r["lambda"] >= studies.STIFF_LAMBDA else default)
