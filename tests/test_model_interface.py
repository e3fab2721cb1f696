"""The compiled model's C interface (miura_fmu/runtime/csrc/miura_model.h), which every compiled run evaluates the
tube through, over a stand-in model with known answers (tests/model_interface_check.c): the statuses of the mass
matrix (not positive definite, a value that is not finite anywhere the factorization reads), the acceleration
a = M^-1 f and the blocks of dF/dx = [0, I; M^-1 A, M^-1 B]; and the right-hand side F(x) = (q', a) from the one
generated call of mass, force and power (miura_dynamics), with the same statuses and acceleration."""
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


def compile_check(folder: Path, rank: int, n: int = N) -> Path:
    """The stand-in check compiled for M's form ``rank`` and n DOF."""
    cc = tool("gcc", "cc", package="gcc")
    src = folder / f"check_{n}.c"
    src.write_text((HERE / "model_interface_check.c").read_text().replace(f"#define MIURA_N {N}", f"#define MIURA_N {n}"))
    exe = folder / f"check_rank{rank}_{n}"
    subprocess.run([cc, "-O2", "-std=c99", *C_WARNINGS, f"-DMIURA_MASS_RANK={rank}", f"-I{CSRC}", "-o", str(exe),
                    str(src), "-lm"], check=True)
    return exe


@pytest.fixture(scope="module")
def check(tmp_path_factory) -> Path:
    """The stand-in with M dense (the rigid-folding model's form)."""
    return compile_check(tmp_path_factory.mktemp("model_interface"), 0)


@pytest.fixture(scope="module")
def check_ss(tmp_path_factory) -> Path:
    """The stand-in with M semiseparable of rank 2 (the form of every model with a fold angle per half-cell)."""
    return compile_check(tmp_path_factory.mktemp("model_interface_ss"), 2)


def dense(G: np.ndarray) -> np.ndarray:
    """M from its semiseparable form [diag, U, V] (n x 5): M_jk = u_j . v_k for j < k."""
    M = np.diag(G[:, 0])
    for j in range(G.shape[0]):
        for k in range(j + 1, G.shape[0]):
            M[j, k] = M[k, j] = G[j, 1:3] @ G[k, 3:5]
    return M


def run(check: Path, cases: list[tuple[np.ndarray, np.ndarray]], form=lambda M: M) -> list[list[float]]:
    """Per case (M's form, f): miura_mass's row (status, a, dF/dx's blocks); miura_dynamics checked against it.
    ``form`` turns the case's M's form into the dense M."""
    text = "\n".join(" ".join(repr(float(v)) for v in [*M.flatten(order="F"), *f]) for M, f in cases) + "\n"
    out = subprocess.run([str(check)], input=text, capture_output=True, text=True, check=True).stdout
    lines = [[float(v) for v in line.split()] for line in out.splitlines()]
    mass_rows, dyn_rows = lines[0::2], lines[1::2]
    for (M, f), row, dyn in zip(cases, mass_rows, dyn_rows):  # the fused call: the same status and acceleration
        assert dyn[0] == row[0], (M, f)
        if row[0] == 0:
            assert dyn[1:1 + N] == list(range(N, 2 * N))
            np.testing.assert_allclose(dyn[1 + N:], np.linalg.solve(form(M), f), rtol=1e-14, atol=1e-15)
    return mass_rows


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


#: a semiseparable M of rank 2 ([diag, U, V], n x 5), positive definite
SS = np.array([[5.0, 1.0, 0.5, 0.3, -0.2], [4.0, -0.5, 1.0, 0.7, 0.4], [3.0, 0.25, -0.75, -0.6, 0.9]])


def test_semiseparable_form_is_positive_definite_as_used():
    assert np.all(np.linalg.eigvalsh(dense(SS)) > 0)


def test_semiseparable_solve_and_jacobian_blocks_against_numpy(check_ss):
    f = np.array([1.0, -2.0, 0.5])
    (row,) = run(check_ss, [(SS, f)], dense)
    assert row[0] == STATUSES.index("ok")
    M = dense(SS)
    a, J = np.array(row[1:1 + N]), np.array(row[1 + N:]).reshape(2 * N, 2 * N, order="F")
    np.testing.assert_allclose(a, np.linalg.solve(M, f), rtol=1e-14, atol=1e-15)
    Minv = np.linalg.inv(M)
    np.testing.assert_allclose(J, np.block([[np.zeros((N, N)), np.eye(N)], [Minv, 2 * Minv]]), rtol=1e-13, atol=1e-15)


def test_semiseparable_solve_of_a_larger_random_matrix(tmp_path):
    """The O(n) factor against numpy at n = 40 and a spread of scales (the generators of a 20-cell tube)."""
    rng = np.random.default_rng(3)
    n, r = 40, 2
    U, V = rng.standard_normal((n, r)), rng.standard_normal((n, r))
    low = np.tril(V @ U.T, -1)
    d = np.abs(low).sum(axis=0) + np.abs(low).sum(axis=1) + rng.uniform(0.5, 2.0, n)  # diagonally dominant
    exe = compile_check(tmp_path, 2, n)
    G = np.column_stack([d, U, V])
    M = np.diag(d) + low + low.T
    f = rng.standard_normal(n)
    text = " ".join(repr(float(v)) for v in [*G.flatten(order="F"), *f]) + "\n"
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True).stdout.splitlines()
    row = [float(v) for v in out[0].split()]
    assert row[0] == 0
    a = np.linalg.solve(M, f)
    assert np.max(np.abs(np.array(row[1:1 + n]) - a)) <= 1e-13 * np.linalg.cond(M) * np.max(np.abs(a))


@pytest.mark.parametrize("where, value, expected", [
    ((0, 0), np.inf, "non_finite"),      # a diagonal entry
    ((2, 3), np.nan, "non_finite"),      # a generator of the last row: read by every solve
    ((1, 1), -np.inf, "non_finite"),
    ((2, 0), -1.0, "singular"),          # finite, not positive definite
    ((0, 0), 0.0, "singular"),
], ids=lambda v: str(v))
def test_semiseparable_statuses(check_ss, where, value, expected):
    G = SS.copy()
    G[where] = value
    (row,) = run(check_ss, [(G, np.ones(N))], dense)
    assert STATUSES[int(row[0])] == expected
