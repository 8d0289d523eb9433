"""Contact-constrained dynamics and rigid impact maps (paper eqs. EL_equations, impact, coupled_dyn).

For a contact set v with stacked point-foot Jacobian J (3 rows per foot, world frame):

    D ddq + H = B u + s J_leash^T F + J^T lambda,      J ddq + dJ dq = 0          (EL_equations)
    D dq+ - D dq- = J^T delta_lambda,                  J dq+ = 0                  (impact)

with the leash force F of eq. coupled_dyn acting on this agent as ``s F`` at the leash point
(s = -1 for the dog's head, +1 for the human's hand).  Both KKT systems are solved inside the
generated code through D = L^T diag(d) L (`dynamics.ltdl`, no fill-in) and the Schur
complement S = J D^-1 J^T (dense LDL^T, at most 3 x #feet rows), so no general linear solver
is emitted.
"""
from __future__ import annotations

import casadi as ca

from .dynamics import ltdl, ltdl_solve_stage1, ltdl_solve_stage2


def _dense_ldl(S: list[list]) -> tuple[list[list], list]:
    """S = L diag(d) L^T (unit lower L) of a symmetric positive definite S (k x k)."""
    k = len(S)
    L = [[None] * k for _ in range(k)]
    d = [None] * k
    for j in range(k):
        dj = S[j][j]
        for m in range(j):
            dj = dj - L[j][m] * L[j][m] * d[m]
        d[j] = dj
        for i in range(j + 1, k):
            lij = S[i][j]
            for m in range(j):
                lij = lij - L[i][m] * L[j][m] * d[m]
            L[i][j] = lij / dj
    return L, d


def _ldl_solve(L: list[list], d: list, rhs: list[list]) -> list[list]:
    """X with L diag(d) L^T X = R (rhs: a list of columns)."""
    k = len(d)
    out = []
    for col in rhs:
        y = list(col)
        for i in range(k):
            for m in range(i):
                y[i] = y[i] - L[i][m] * y[m]
        y = [y[i] / d[i] for i in range(k)]
        for i in range(k - 1, -1, -1):
            for m in range(i + 1, k):
                y[i] = y[i] - L[m][i] * y[m]
        out.append(y)
    return out


def _dense_ldl_solve(S: list[list], rhs: list[list]) -> list[list]:
    """Solve S X = R for symmetric positive definite S (k x k) by LDL^T; rhs is a list of columns."""
    L, d = _dense_ldl(S)
    return _ldl_solve(L, d, rhs)


def _is_zero(x) -> bool:
    return isinstance(x, ca.SX) and x.is_zero()


def _div(a, b):
    return a if _is_zero(a) else a / b


def _dot(a: list, b: list):
    """Sum of products, skipping structural zeros (keeps the emitted code short)."""
    acc = None
    for x, y in zip(a, b):
        if _is_zero(x) or _is_zero(y):
            continue
        acc = x * y if acc is None else acc + x * y
    return ca.SX(0) if acc is None else acc


class ConstrainedSolver:
    """D^-1 and the Schur complement for one contact set, as SX expressions."""

    def __init__(self, D: ca.SX, J: ca.SX, parents: list[int]) -> None:
        self.parents = parents
        self.H, self.d = ltdl(D, parents)
        self.J = J
        self.k = J.shape[0]
        n = D.shape[0]
        # W = L^-T J^T (n x k), S = W^T diag(d)^-1 W
        self.W = [ltdl_solve_stage1(self.H, parents, [J[r, c] for c in range(n)]) for r in range(self.k)]
        self.Wd = [[_div(w[i], self.d[i]) for i in range(n)] for w in self.W]  # diag(d)^-1 W
        self.S = [[None] * self.k for _ in range(self.k)]
        for a in range(self.k):
            for b in range(a + 1):  # symmetric: build each entry once
                self.S[a][b] = self.S[b][a] = _dot(self.Wd[a], self.W[b])

    def _solve_full(self, tau_list: list, extra_rhs: list) -> tuple[list, list]:
        """Return (x, lam) with D x = tau + J^T lam and J x = extra_rhs (list of k)."""
        n = len(tau_list)
        z = ltdl_solve_stage1(self.H, self.parents, tau_list)
        if self.k == 0:
            return ltdl_solve_stage2(self.H, self.parents, self.d, z), []
        # J D^-1 tau = W^T diag(d)^-1 z
        jdt = [_dot(self.Wd[a], z) for a in range(self.k)]
        rhs = [extra_rhs[a] - jdt[a] for a in range(self.k)]
        lam = _dense_ldl_solve(self.S, [rhs])[0]
        z2 = [z[i] + _dot([self.W[a][i] for a in range(self.k)], lam) for i in range(n)]
        return ltdl_solve_stage2(self.H, self.parents, self.d, z2), lam

    def forward_dynamics(self, tau: ca.SX, dJdq: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(ddq, lambda) of eq. EL_equations for generalised force tau = B u + s J_l^T F - H."""
        n = tau.shape[0]
        x, lam = self._solve_full([tau[i] for i in range(n)], [-dJdq[a] for a in range(self.k)])
        return ca.vertcat(*x), (ca.vertcat(*lam) if lam else ca.SX(0, 1))

    def impact(self, dq_minus: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(dq+, delta_lambda) of eq. impact: D (dq+ - dq-) = J^T dl, J dq+ = 0."""
        n = dq_minus.shape[0]
        # unknown y = dq+ - dq-:  D y = J^T dl,  J y = -J dq-
        Jdq = self.J @ dq_minus
        y, lam = self._solve_full([ca.SX(0)] * n, [-Jdq[a] for a in range(self.k)])
        return dq_minus + ca.vertcat(*y), ca.vertcat(*lam)


def masked_projection(J: ca.SX, w: ca.SX, vectors: list[list]) -> tuple[list[list], ca.SX]:
    """P v = v - J_c^T (J_c J_c^T)^-1 J_c v for every v of `vectors` (lists of n entries), J_c the
    rows of J (3 per foot) of the feet with mask w_f = 1, and the LDL^T's smallest pivot.

    One expression for every contact set: with W = diag(w) repeated per row,
    M = W J J^T W + (I - W) is J_c J_c^T on the stance rows and the identity on the others, with
    no coupling (w in {0, 1}: the products are exact zeros), so c = M^-1 W J v vanishes on the
    masked rows and P v = v - J^T c; no foot down (flight): P = I, pivot 1.  The smallest pivot
    is > 0 exactly when J_c J_c^T is numerically positive definite (else the results are not
    meaningful: a singular stance Jacobian)."""
    k, n = J.shape
    rows = [[J[r, c] for c in range(n)] for r in range(k)]
    wr = [w[r // 3] for r in range(k)]
    M = [[None] * k for _ in range(k)]
    for i in range(k):
        for j in range(i + 1):
            g = _dot(rows[i], rows[j])
            if i == j:
                M[i][i] = wr[i] * g + (1 - wr[i])
            else:
                wij = wr[i] if i // 3 == j // 3 else wr[i] * wr[j]
                M[i][j] = M[j][i] = wij * g
    if k == 0:
        return [list(v) for v in vectors], ca.SX(1.0)
    L, d = _dense_ldl(M)
    cs = _ldl_solve(L, d, [[wr[i] * _dot(rows[i], v) for i in range(k)] for v in vectors])
    out = [[v[col] - _dot([rows[i][col] for i in range(k)], c) for col in range(n)] for v, c in zip(vectors, cs)]
    return out, ca.mmin(ca.vertcat(*d))
