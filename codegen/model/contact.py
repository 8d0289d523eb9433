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


def _dense_ldl_solve(S: list[list], rhs: list[list]) -> list[list]:
    """Solve S X = R for symmetric positive definite S (k x k) by LDL^T; rhs is a list of columns."""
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
