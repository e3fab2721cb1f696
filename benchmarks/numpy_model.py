"""An independent plain-NumPy implementation of the tube model, for the work-precision baseline.

Written from the paper (Eq. 1-17, S1-S5) and the conventions of docs/model.md only: it imports nothing of
`casadi_model`'s symbolic code (only the validated `TubeParameters`), so it is both the baseline a
researcher would write by hand (NumPy + `scipy.integrate.solve_ivp`) and an independent check of the
compiled model.

Structure. Every external dimension of half-cell i depends on its own fold angle theta_i only::

    d_i(theta_i) = (L_i, u_i, W_i, H_iA, H_iB),   u_i = (-1)^(i-1) S_i   (the signed offset)

The kinetic energy (Eq. 8-12, signed form) is a constant quadratic form in the dimension rates,
T = 1/2 r^T K r with r = d'(theta) * theta_dot (5 rates per half-cell), so with the block-diagonal
D = dd/dtheta (5 x 1 per half-cell) and the convective rates c = d''(theta) theta_dot^2::

    M(theta) = D^T K D,    M theta'' = -dV/dtheta - C(theta) theta_dot - D^T K c

(Lagrange's equations of a quadratic form in the rates of coordinates d(theta)). V (Eq. 13-17) and
the damping coefficient C_ii (S5, the form of docs/model.md) are sums of per-half-cell angle functions
(phi_k1, phi_k2, phi_C, xi_A, xi_B) and their neighbours' averages. All first and second
derivatives with respect to theta_i come from a small second-order Taylor ("jet") arithmetic below,
exactly (no finite differences). State x = (theta (2N), theta_dot (2N), E_dissipated), SI units.
The rigid-folding limit (no `transverse` effect) is the one-DOF restriction theta_i = q.
"""
from __future__ import annotations

import numpy as np


class Jet:
    """Value and first/second derivative w.r.t. one scalar seed (elementwise arrays)."""

    __slots__ = ("v", "d", "dd")

    def __init__(self, v, d=0.0, dd=0.0):
        self.v, self.d, self.dd = np.asarray(v, float), np.asarray(d, float), np.asarray(dd, float)

    @staticmethod
    def _j(o):
        return o if isinstance(o, Jet) else Jet(o)

    def __add__(self, o):
        o = self._j(o)
        return Jet(self.v + o.v, self.d + o.d, self.dd + o.dd)

    __radd__ = __add__

    def __neg__(self):
        return Jet(-self.v, -self.d, -self.dd)

    def __sub__(self, o):
        return self + (-self._j(o))

    def __rsub__(self, o):
        return self._j(o) - self

    def __mul__(self, o):
        o = self._j(o)
        return Jet(self.v * o.v, self.v * o.d + self.d * o.v, self.v * o.dd + 2 * self.d * o.d + self.dd * o.v)

    __rmul__ = __mul__

    def _unary(self, f, f1, f2):
        return Jet(f, f1 * self.d, f2 * self.d ** 2 + f1 * self.dd)

    def recip(self):
        r = 1.0 / self.v
        return self._unary(r, -r * r, 2 * r ** 3)

    def __truediv__(self, o):
        return self * self._j(o).recip()

    def __rtruediv__(self, o):
        return self._j(o) * self.recip()


def sqrt(a: Jet) -> Jet:
    s = np.sqrt(a.v)
    return a._unary(s, 0.5 / s, -0.25 / (s * a.v))


def sin(a: Jet) -> Jet:
    return a._unary(np.sin(a.v), np.cos(a.v), -np.sin(a.v))


def cos(a: Jet) -> Jet:
    return a._unary(np.cos(a.v), -np.sin(a.v), -np.cos(a.v))


def asin(a: Jet) -> Jet:
    w = 1.0 - a.v ** 2
    return a._unary(np.arcsin(a.v), 1 / np.sqrt(w), a.v / w ** 1.5)


def acos(a: Jet) -> Jet:
    w = 1.0 - a.v ** 2
    return a._unary(np.arccos(a.v), -1 / np.sqrt(w), -a.v / w ** 1.5)


def atan2(y: Jet, x: Jet) -> Jet:
    r2 = x.v ** 2 + y.v ** 2
    num = x.v * y.d - y.v * x.d
    d = num / r2
    dnum = x.v * y.dd - y.v * x.dd
    dr2 = 2 * (x.v * x.d + y.v * y.d)
    return Jet(np.arctan2(y.v, x.v), d, (dnum * r2 - num * dr2) / r2 ** 2)


class NumpyTube:
    """x' = F(x) of the tube in plain NumPy (see the module docstring). `P`: a TubeParameters."""

    def __init__(self, P, effects=("transverse", "damping")):
        unknown = set(effects) - {"transverse", "damping"}
        if unknown:
            raise ValueError(f"the NumPy model has no effect(s) {sorted(unknown)}; it knows transverse, damping")
        self.P = P
        self.n2 = n2 = 2 * P.N
        self.transverse = "transverse" in effects
        self.damping = "damping" in effects
        self.n = n2 if self.transverse else 1
        gA, gB, aA, b = P.gamma_A, P.gamma_B, P.a_A, P.b
        self.aB = aA * np.cos(gA) / np.cos(gB)  # Eq. (1)
        self.mA, self.mB = P.rho * aA * b * np.sin(gA), P.rho * self.aB * b * np.sin(gB)
        self.sign = np.array([(-1.0) ** i for i in range(n2)])  # (-1)^(i-1), i = 1..2N
        self.K = self._kinetic_matrix()
        self.kstar = P.lambda_ * P.k * 1e-3  # k* = lambda k (1 mm)
        self.ref = self.cell(np.full(n2, P.theta0))  # stress-free angles

    # ---- per-half-cell geometry (Eq. 1-5, 17) with derivatives -------------------------------
    def cell(self, theta):
        P = self.P
        t = Jet(theta, np.ones_like(theta), np.zeros_like(theta))
        sgA, cgA, sgB, cgB = np.sin(P.gamma_A), np.cos(P.gamma_A), np.sin(P.gamma_B), np.cos(P.gamma_B)
        s, c = sin(t), cos(t)
        D = sqrt(1.0 - s * s * sgA ** 2)
        cb = c * (np.tan(P.gamma_A) / np.tan(P.gamma_B))      # cos(theta_B), Eq. (2)
        sb = sqrt(1.0 - cb * cb)                              # sin(theta_B) >= 0
        thB = atan2(sb, cb)
        out = {
            "L": P.b * sgA * c / D,
            "S": P.b * cgA / D,
            "W": P.a_A * D,
            "H_A": P.a_A * sgA * s,
            "H_B": self.aB * sgB * sb,
            "phi_A1": np.pi - 2.0 * t,
            "phi_B1": np.pi - 2.0 * thB,
            "phi_C": thB - t,
            "phi_A2": 2.0 * atan2(c, s * cgA),
            "phi_B2": 2.0 * atan2(cb, sb * cgB),
            "xi_A": asin(sgA * s),
            "xi_B": acos((cgB / cgA) * D),
            "theta_B": thB,
        }
        return out

    # ---- kinetic energy: T = 1/2 r^T K r, r = (Ldot, udot, Wdot, H_Adot, H_Bdot) per half-cell ----
    def _kinetic_matrix(self):
        n2 = self.n2
        nr = 5 * n2
        K = np.zeros((nr, nr))
        m = self.mA + self.mB

        def e(j, i):
            v = np.zeros(nr)
            v[5 * i + j] = 1.0
            return v

        def term(coef, a, b):  # coef * (a.r)(b.r) added to T
            K[:, :] += coef * (np.outer(a, b) + np.outer(b, a))

        X = np.zeros(nr)  # xdot of vertex (i-1,1) as a linear form of r
        Y = np.zeros(nr)
        for i in range(n2):
            L, u, W, HA, HB = (e(j, i) for j in range(5))
            term(m / 3, L, L); term(m, X, X); term(m, L, X)
            term(m / 3, u, u); term(4 * m / 3, W, W); term(m, Y, Y)
            term(2 * m, W, Y); term(m, u, Y); term(m, W, u)
            term(self.mA / 3, HA, HA); term(self.mB / 3, HB, HB)
            X = X + L
            Y = Y + u
        return K

    # ---- the equations of motion ------------------------------------------------------------
    def _expand(self, q, qd):
        if self.transverse:
            return q, qd
        return np.full(self.n2, q[0]), np.full(self.n2, qd[0])

    def parts(self, q, qd):
        """M, f (full 2N-DOF form), the dissipated power, the geometry."""
        P = self.P
        th, thd = self._expand(q, qd)
        g = self.cell(th)
        dims = [g["L"], Jet(self.sign * g["S"].v, self.sign * g["S"].d, self.sign * g["S"].dd),
                g["W"], g["H_A"], g["H_B"]]
        d1 = np.stack([x.d for x in dims], axis=1).reshape(-1)   # (5*2N,) ordered (i, j)
        d2 = np.stack([x.dd for x in dims], axis=1).reshape(-1)
        idx = np.repeat(np.arange(self.n2), 5)
        Dm = np.zeros((5 * self.n2, self.n2))
        Dm[np.arange(5 * self.n2), idx] = d1
        KD = self.K @ Dm
        M = Dm.T @ KD
        conv = KD.T @ (d2 * thd[idx] ** 2)
        # potential: V_b (Eq. 14), V_S (Eq. 15), V_theta (Eq. 16)
        r = self.ref
        dV = P.k * P.b * ((g["phi_A1"].v - r["phi_A1"].v) * g["phi_A1"].d
                          + (g["phi_B1"].v - r["phi_B1"].v) * g["phi_B1"].d
                          + 2 * (g["phi_C"].v - r["phi_C"].v) * g["phi_C"].d)
        for key, coef in (("phi_A2", P.k * P.a_A), ("phi_B2", P.mu * P.k * self.aB)):
            dl = g[key].v - r[key].v
            s = dl[:-1] + dl[1:]           # per shared crease j (between j and j+1)
            acc = np.zeros(self.n2)
            acc[:-1] += s
            acc[1:] += s
            dV += coef / 2 * acc * g[key].d
        if self.transverse:
            for key in ("xi_A", "xi_B"):
                e = g[key].v[:-1] - g[key].v[1:]
                acc = np.zeros(self.n2)
                acc[:-1] += e
                acc[1:] -= e
                dV += 2 * self.kstar * acc * g[key].d
        f = -dV - conv
        power = 0.0
        if self.damping:
            tB1 = g["theta_B"].d
            C = P.c0 * (P.a_A * g["phi_A2"].d ** 2 + self.aB * g["phi_B2"].d ** 2 + 4 * P.b * (1.0 + tB1 ** 2)
                        + 2 * P.b * (tB1 - 1.0) ** 2)
            f = f - C * thd
            power = float(np.sum(C * thd ** 2))
        return M, f, power, g

    def rhs(self, t, x):
        n = self.n
        q, qd = x[:n], x[n:2 * n]
        M, f, power, _ = self.parts(q, qd)
        if not self.transverse:  # theta_i = q for all i: generalized force and mass summed
            M = np.array([[M.sum()]])
            f = np.array([f.sum()])
        a = np.linalg.solve(M, f)
        return np.concatenate([qd, a, [power]] if self.damping else [qd, a])

    def x0(self):
        P = self.P
        th, thd = np.array(P.theta_init, float), np.array(P.theta_dot_init, float)
        if not self.transverse:
            th, thd = th[:1], thd[:1]
        return np.concatenate([th, thd, [0.0]] if self.damping else [th, thd])

    def tip(self, X):
        """Tip (x, y) of vertex (2N,1) for states X (nt, n_state)."""
        xs, ys = [], []
        for x in X:
            th, _ = self._expand(x[:self.n], x[self.n:2 * self.n])
            g = self.cell(th)
            xs.append(np.sum(g["L"].v))
            ys.append(np.sum(self.sign * g["S"].v))
        return np.array(xs), np.array(ys)


def solve(P, t_eval, effects=("transverse", "damping"), method="DOP853", rtol=1e-8, atol=1e-10):
    """solve_ivp over t_eval; returns (tip_x, tip_y, scipy result)."""
    from scipy.integrate import solve_ivp

    m = NumpyTube(P, effects)
    res = solve_ivp(m.rhs, (t_eval[0], t_eval[-1]), m.x0(), method=method, t_eval=t_eval, rtol=rtol, atol=atol)
    if res.status != 0 or res.y.shape[1] != len(t_eval):
        return None, None, res
    tx, ty = m.tip(res.y.T)
    return tx, ty, res
