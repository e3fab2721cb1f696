"""The lanes code (casadi_model/lanes.py): a generated function over four evaluations at once (AVX2, glibc's
libmvec), against CasADi's scalar code of the same function; and what it refuses."""
from __future__ import annotations

import ctypes
import subprocess

import casadi as ca
import numpy as np
import pytest

from casadi_model.codegen import CODEGEN_OPTIONS
from casadi_model.lagrangian import build_model
from casadi_model.lanes import LANES_FLAGS, LANES_LINK, NotVectorizable, lanes_available, lanes_c
from fmu_helpers import tool
from miura_fmu.scenes import load_scene

needs_lanes = pytest.mark.skipif(not lanes_available(), reason="the lanes code needs x86-64 Linux with glibc >= 2.35")

DP = ctypes.POINTER(ctypes.c_double)


def ptr(a: np.ndarray):
    return a.ctypes.data_as(DP)


def compiled(tmp_path, f: ca.Function):
    cc = tool("gcc", "cc", package="gcc")
    (tmp_path / "f4.c").write_text(lanes_c(f, "f4"))
    cg = ca.CodeGenerator("f1.c", CODEGEN_OPTIONS)
    cg.add(f)
    cg.generate(str(tmp_path) + "/")
    subprocess.run([cc, "-O2", "-fPIC", "-shared", *LANES_FLAGS, "-o", str(tmp_path / "lib4.so"), str(tmp_path / "f4.c"),
                    *LANES_LINK, "-lm"], check=True)
    subprocess.run([cc, "-O2", "-fPIC", "-shared", "-o", str(tmp_path / "lib1.so"), str(tmp_path / "f1.c"), "-lm"],
                   check=True)
    return ctypes.CDLL(str(tmp_path / "lib4.so")), ctypes.CDLL(str(tmp_path / "lib1.so"))


def evaluate(f: ca.Function, lib4, lib1, inputs: list[list[np.ndarray]]):
    """Each output for each of the 4 lanes, by the lanes code and by CasADi's code (inputs[lane][i])."""
    outs4 = [[np.zeros(f.size1_out(o)) for o in range(f.n_out())] for _ in range(4)]
    outs1 = [[np.zeros(f.size1_out(o)) for o in range(f.n_out())] for _ in range(4)]
    arg = (DP * (4 * f.n_in()))(*[ptr(inputs[lane][i]) for i in range(f.n_in()) for lane in range(4)])
    res = (DP * (4 * f.n_out()))(*[ptr(outs4[lane][o]) for o in range(f.n_out()) for lane in range(4)])
    lib4.f4(arg, res)
    w = np.zeros(max(int(f.sz_w()), 1))
    for lane in range(4):
        a = (DP * f.n_in())(*[ptr(inputs[lane][i]) for i in range(f.n_in())])
        r = (DP * f.n_out())(*[ptr(outs1[lane][o]) for o in range(f.n_out())])
        assert getattr(lib1, f.name())(a, r, None, ptr(w), 0) == 0
    return outs4, outs1


@needs_lanes
def test_the_outputs_of_four_states_agree_with_the_scalar_code(tmp_path):
    """``mz_post`` of the nominal tube (atan2, asin, acos, sin, cos, tan, sqrt) at four different states: every
    output within 1e-13 of its size, the arithmetic lanes the same operations as the scalar code."""
    m = build_model(6, ("transverse", "damping"))
    f = m.functions["post"]
    lib4, lib1 = compiled(tmp_path, f)
    rng = np.random.default_rng(7)
    sizes = [f.size1_in(i) for i in range(f.n_in())]
    inputs = []
    p = np.array(load_scene("paper-nominal").params.values_for(m.param_names))
    for lane in range(4):  # fold angles over the range the tube moves through, both signs
        x = np.concatenate([rng.uniform(-1.3, 1.5, 12), rng.normal(0, 3, 12), rng.uniform(0, 1, sizes[0] - 24)])
        inputs.append([x, p, np.zeros(sizes[2]), rng.normal(0, 0.1, sizes[3])])
    outs4, outs1 = evaluate(f, lib4, lib1, inputs)
    for lane in range(4):
        for a, b in zip(outs4[lane], outs1[lane]):
            assert np.all(np.isfinite(a))
            assert np.max(np.abs(a - b)) <= 1e-13 * max(np.max(np.abs(b)), 1e-300)


@needs_lanes
def test_arithmetic_is_the_scalar_codes_bit_for_bit(tmp_path):
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    out = ca.vertcat(x[0] * y[0] - x[1] / y[1], ca.sqrt(x[2] * x[2] + 1) - x[0], -x[1] + 2 * x[2], 1 / y[0])
    f = ca.Function("fa", [x, y], [out], {"cse": True})
    lib4, lib1 = compiled(tmp_path, f)
    rng = np.random.default_rng(1)
    outs4, outs1 = evaluate(f, lib4, lib1, [[rng.normal(size=3), rng.normal(size=2)] for _ in range(4)])
    for lane in range(4):
        np.testing.assert_array_equal(outs4[lane][0], outs1[lane][0])


@needs_lanes
def test_comparisons_selections_and_signs_are_the_scalar_codes_bit_for_bit(tmp_path):
    """What the contact effect's functions use (fabs, fmax, if_else_zero, <, <=, not, sign) and the rest of the
    logic, at values that hit every branch: negative, zero, positive, equal pairs, NaN."""
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    outs = [ca.fabs(x), ca.fmax(x, y), ca.fmin(x, y), ca.if_else(x < y, x * y, 0), x <= y, x == y, x != y,
            ca.logic_not(x), ca.logic_and(x, y), ca.logic_or(x, y), ca.sign(x), ca.sign(x) * ca.fmax(x - y, 0)]
    near = [ca.exp(x), ca.log(ca.fabs(y) + 1)]  # libmvec's: within 4 ulp
    f = ca.Function("fc", [x, y], [ca.vertcat(*outs), ca.vertcat(*near)])
    lib4, lib1 = compiled(tmp_path, f)
    values = [(-1.5, 2.0), (0.0, 0.0), (3.0, -1.0), (2.0, 2.0), (-0.0, 1.0), (np.nan, 1.0), (1.0, np.nan), (0.0, -2.0)]
    for k in range(0, len(values), 4):
        lanes = [[np.array([a]), np.array([b])] for a, b in values[k:k + 4]]
        outs4, outs1 = evaluate(f, lib4, lib1, lanes)
        for lane in range(4):
            np.testing.assert_array_equal(outs4[lane][0], outs1[lane][0], err_msg=str(values[k + lane]))
            np.testing.assert_allclose(outs4[lane][1], outs1[lane][1], rtol=1e-15, atol=0)


def test_what_the_lanes_code_refuses():
    x = ca.SX.sym("x", 2)
    with pytest.raises(NotVectorizable, match="operation"):
        lanes_c(ca.Function("g", [x], [ca.tanh(x[0])]), "g4")
    with pytest.raises(NotVectorizable, match="not an SX function"):
        xm = ca.MX.sym("x", 2)
        lanes_c(ca.Function("h", [xm], [2 * xm]), "h4")
    with pytest.raises(NotVectorizable, match="sparse"):
        lanes_c(ca.Function("s", [x], [ca.SX(ca.Sparsity.lower(2))]), "s4")
