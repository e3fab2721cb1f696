"""The compiled model's C interface (miura_fmu/runtime/csrc/miura_model.h), which every compiled run evaluates the
tube through, over a stand-in model with known answers (tests/model_interface_check.c): the statuses of the mass
matrix (not positive definite, a value that is not finite anywhere the factorization reads), the acceleration
a = M^-1 f and the blocks of dF/dx = [0, I; M^-1 A, M^-1 B]."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fmu_helpers import tool
from miura_fmu.runtime import C_WARNINGS, CSRC

HERE = Path(__file__).resolve().parent
N = 3
SPD = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.25], [0.5, 0.25, 2.0]])


@pytest.fixture(scope="module")
def check(tmp_path_factory) -> Path:
    cc = tool("gcc", "cc", package="gcc")
    exe = tmp_path_factory.mktemp("model_interface") / "check"
    subprocess.run([cc, "-O2", "-std=c99", *C_WARNINGS, f"-I{CSRC}", "-o", str(exe), str(HERE / "model_interface_check.c"),
                    "-lm"], check=True)
    return exe


def run(check: Path, cases: list[tuple[np.ndarray, np.ndarray]]) -> list[list[float]]:
    text = "\n".join(" ".join(repr(float(v)) for v in [*M.flatten(order="F"), *f]) for M, f in cases) + "\n"
    out = subprocess.run([str(check)], input=text, capture_output=True, text=True, check=True).stdout
    return [[float(v) for v in line.split()] for line in out.splitlines()]


#: the statuses by code (miura_shared.h's MIURA_STATUSES, which the model library's miura_layout reports)
STATUSES = re.findall(r'X\(ST_\w+, "(\w+)"\)', (CSRC / "miura_shared.h").read_text())


def test_the_statuses_are_read():
    assert STATUSES[:1] == ["ok"] and {"non_finite", "singular"} <= set(STATUSES)


def test_acceleration_and_jacobian_blocks_against_numpy(check):
    f = np.array([1.0, -2.0, 0.5])
    (row,) = run(check, [(SPD, f)])
    assert row[0] == STATUSES.index("ok")
    a, J = np.array(row[1:1 + N]), np.array(row[1 + N:]).reshape(2 * N, 2 * N, order="F")
    np.testing.assert_allclose(a, np.linalg.solve(SPD, f), rtol=1e-15, atol=1e-15)
    Minv = np.linalg.inv(SPD)
    expected = np.block([[np.zeros((N, N)), np.eye(N)], [Minv, 2 * Minv]])
    np.testing.assert_allclose(J, expected, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("where, value, expected", [
    ((0, 0), np.inf, "non_finite"),      # an infinite diagonal: the factorization succeeds, its diagonal tells
    ((2, 2), np.inf, "non_finite"),
    ((1, 0), np.inf, "non_finite"),      # below the diagonal: minus an infinite square on a later diagonal
    ((2, 1), -np.inf, "non_finite"),
    ((0, 0), np.nan, "non_finite"),
    ((2, 0), np.nan, "non_finite"),
    ((2, 2), -1.0, "singular"),          # finite, not positive definite
    ((0, 0), 0.0, "singular"),
], ids=lambda v: str(v))
def test_mass_matrix_statuses(check, where, value, expected):
    M = SPD.copy()
    M[where] = value
    M[where[::-1]] = value
    (row,) = run(check, [(M, np.ones(N))])
    assert STATUSES[int(row[0])] == expected
