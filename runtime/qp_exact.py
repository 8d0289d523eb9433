"""The exact solution of the safety QP (eq. QP_otptimization) from an active set.

    min 1/2 z^T P z + c^T z   s.t.   G z >= h,   x_l <= z <= x_u        (P positive definite)

Why: PIQP stops at a point that satisfies its tolerances, not at the optimum.  On the safety QP
the curvature of the cost spans 2e-3 .. 1e9 (the output weights against the null-space
regulariser eps), so PIQP's point is off the optimum by up to 17 N m in the torque directions
the outputs do not see (measured on 3796 QPs of the `obstacles` scenario: median 0.26 N m),
and any change of how it is called (setup vs update, other rows, a warm start, other
tolerances) moves it there.  The exact optimum is unique (P > 0) and does not depend on how it
was found: with the working set W of the rows that hold with equality it is the solution of

    [P  -A_W^T] [z]   [-c ]
    [A_W    0 ] [y] = [b_W],      y >= 0,  A z >= b off W                         (KKT)

so every path (PIQP's point polished, the previous tick's active set, a dual active-set solve)
ends in `kkt_point` on the same sorted W and returns the same bits.

Rows are numbered canonically: the rows of G, then the finite lower bounds, then the finite
upper bounds (as -z_j >= -x_u_j).

Every sum here is written out in a fixed order and the KKT system is solved by one LU with partial
pivoting in numpy (no BLAS product, no LAPACK), so that the compiled twin of `Rows.load`, `kkt_point`,
`verify` and `from_working_set` (codegen/library/qp_kernels.c, runtime/qp_kernels.py: the fast path)
gives the same bits (tests/test_qp_kernels.py).  Only the guesses of an active set (PIQP's point,
the dual method) use BLAS: the point itself always comes from `from_working_set`.
"""
from __future__ import annotations

import numpy as np

from .ordered_sums import matvec, row_abs_sum

PRIMAL_TOL = 1e-9  # relative: a row holds when A_i z - b_i >= -PRIMAL_TOL (1 + |b_i| + |A_i| |z|_inf)
DUAL_TOL = 1e-9  # relative to max(1, |y|_inf): a multiplier may be this negative (degenerate rows)
ACTIVE_TOL = 1e-7  # relative slack below which a row of PIQP's point is taken as active
WARM_ITER = 24  # changes of the working set tried from the previous tick's active set before PIQP (measured on the
#                 `obstacles` run, 25 s: of the 257 guesses that 8 changes did not verify, 155 verify within 9-20,
#                 each on the set PIQP's point polishes to; the other 99 cycle, adding and dropping one row)
CONDITION_LIMIT = 1e6  # a multiplier times its row's size beyond this times the cost gradient's size: the active
#                        rows are (nearly) dependent -- a nearly infeasible QP, not an optimum (measured on 2166 QPs
#                        of the obstacle field: at most 5.9; a primal-infeasible one: 7.9e9)


class Rows:
    """The inequality rows A z >= b of one QP: G, h and the finite bounds, canonically numbered.
    `load` refills the same buffers for the next QP with as many rows of G (no allocation)."""

    __slots__ = ("A", "b", "scale", "rowabs", "n_g", "_sig")

    def __init__(self, G: np.ndarray, h: np.ndarray, x_l: np.ndarray, x_u: np.ndarray) -> None:
        n = G.shape[1]
        lo, up = np.flatnonzero(np.isfinite(x_l)), np.flatnonzero(np.isfinite(x_u))
        eye = np.eye(n)
        self.A = np.vstack([G, eye[lo], -eye[up]])
        self.b = np.concatenate([h, x_l[lo], -x_u[up]])
        self.scale = 1.0 + np.abs(self.b)
        self.rowabs = np.ones(self.b.size)  # the bounds' rows: 1
        row_abs_sum(G, self.rowabs[:G.shape[0]])
        self.n_g = G.shape[0]
        self._sig = (self.n_g, n, x_l.tobytes(), x_u.tobytes())

    def fits(self, G: np.ndarray, x_l: np.ndarray, x_u: np.ndarray) -> bool:
        return self._sig[0] == G.shape[0] and self._sig[1] == G.shape[1] and self._sig[2] == x_l.tobytes() \
            and self._sig[3] == x_u.tobytes()

    def load(self, G: np.ndarray, h: np.ndarray) -> "Rows":
        """The rows of another QP with the same shape and bounds (see `fits`)."""
        r = self.n_g
        self.A[:r] = G
        self.b[:r] = h
        np.abs(h, out=self.scale[:r])
        self.scale[:r] += 1.0
        row_abs_sum(G, self.rowabs[:r])
        return self

    def slack(self, z: np.ndarray) -> np.ndarray:
        return self.A @ z - self.b

    def tolerance(self, z: np.ndarray) -> np.ndarray:
        return PRIMAL_TOL * (self.scale + self.rowabs * float(np.max(np.abs(z))))


def rows_for(cache: dict, G: np.ndarray, h: np.ndarray, x_l: np.ndarray, x_u: np.ndarray) -> Rows:
    """Rows of (G, h, bounds), reusing the buffers kept in `cache` for this shape."""
    r = cache.get(G.shape[0])
    if r is not None and r.fits(G, x_l, x_u):
        return r.load(G, h)
    r = cache[G.shape[0]] = Rows(G, h, x_l, x_u)
    return r


def lu_solve(K: np.ndarray, s: np.ndarray) -> bool:
    """K s = rhs in place (s holds rhs): LU with partial pivoting (the first row of largest |K_ik|),
    elimination, back substitution column by column; False when a pivot is zero or not finite.
    The operations of codegen/library/qp_kernels.c: lu_solve, elementwise."""
    N = s.size
    for k in range(N):
        col = np.abs(K[k:, k])
        if np.isnan(col).any():
            return False
        p = k + int(np.argmax(col))
        piv = K[p, k]
        if piv == 0.0 or not np.isfinite(piv):
            return False
        if p != k:
            K[[k, p]] = K[[p, k]]
            s[k], s[p] = s[p], s[k]
        lk = K[k + 1:, k] / K[k, k]
        K[k + 1:, k + 1:] -= np.multiply.outer(lk, K[k, k + 1:])
        s[k + 1:] -= lk * s[k]
    for k in range(N - 1, -1, -1):
        s[k] /= K[k, k]
        s[:k] -= K[:k, k] * s[k]
    return True


def kkt_point(P: np.ndarray, c: np.ndarray, rows: Rows, W: list[int]) -> tuple[np.ndarray, np.ndarray] | None:
    """(z, y) of eq. KKT with the rows W (sorted canonical indices) as equalities; None if singular.
    One LU solve of the (n + |W|) system (`lu_solve`): the same bits for the same (P, c, rows, W)."""
    n = c.size
    k = len(W)
    K = np.zeros((n + k, n + k))
    K[:n, :n] = P
    rhs = np.empty(n + k)
    np.negative(c, out=rhs[:n])
    if k:
        A = rows.A[W]
        K[n:, :n] = A
        np.negative(A.T, out=K[:n, n:])
        rhs[n:] = rows.b[W]
    if not (np.isfinite(K).all() and np.isfinite(rhs).all()) or not lu_solve(K, rhs) \
            or not np.isfinite(rhs).all():
        return None
    return rhs[:n], rhs[n:]


def verify(rows: Rows, W: list[int], z: np.ndarray, y: np.ndarray, gscale: float = np.inf) -> tuple[bool, int, int]:
    """KKT check of (z, y): (optimal, index into W of the most negative multiplier or -1, most
    violated row off W or -1).  gscale bounds |P z + c|: multipliers far beyond it (CONDITION_LIMIT)
    mean dependent active rows, and the point is not accepted."""
    drop = -1
    if y.size:
        ya = np.abs(y)
        j = int(y.argmin())
        if y[j] < -DUAL_TOL * max(1.0, float(ya.max())):
            drop = j
        elif float((ya * rows.rowabs[W]).max()) > CONDITION_LIMIT * gscale:
            return False, -1, -1
    v = matvec(rows.A, z)
    v -= rows.b
    tol = rows.rowabs * (PRIMAL_TOL * float(np.abs(z).max()))
    tol += PRIMAL_TOL * rows.scale
    v += tol
    v /= rows.scale
    if W:
        v[W] = np.inf
    i = int(v.argmin())
    add = i if v[i] < 0.0 else -1
    return drop < 0 and add < 0, drop, add


def from_working_set(P, c, rows: Rows, W: list[int], max_iter: int = 4) -> tuple[np.ndarray, list[int]] | None:
    """The optimum from a guess of its active set (PIQP's point, the previous tick): the KKT
    point of W, then at most max_iter changes (drop the most negative multiplier, else add the
    most violated row); None when that does not verify (the caller solves from scratch)."""
    W = sorted(W)
    pmax, cmax = float(np.abs(P).max()), float(np.abs(c).max())
    for _ in range(max_iter + 1):
        sol = kkt_point(P, c, rows, W)
        if sol is None:
            return None
        z, y = sol
        ok, drop, add = verify(rows, W, z, y, pmax * c.size * float(np.abs(z).max()) + cmax)
        if ok:
            return z, W
        if drop < 0 and add < 0:  # dependent active rows
            return None
        if drop >= 0:
            W = W[:drop] + W[drop + 1:]
        else:
            W = sorted(W + [add])
    return None


def active_rows(rows: Rows, z: np.ndarray) -> list[int]:
    """Rows (nearly) holding with equality at z (a guess of the working set from PIQP's point)."""
    return np.flatnonzero(rows.slack(z) < ACTIVE_TOL * rows.scale).tolist()


def dual_active_set(P: np.ndarray, c: np.ndarray, rows: Rows, start: list[int] | None = None,
                    max_iter: int = 200, kkt=None) -> list[int] | None:
    """Active set of the optimum by Goldfarb and Idnani's dual method (strictly convex QP): from
    the unconstrained minimum, or from the optimum on the rows `start` (after dropping the rows
    whose multipliers are negative there, it is dual feasible), adding the most violated row each
    time; None if infeasible.  Only the set matters: the caller recomputes the point by `kkt_point`."""
    with np.errstate(all="ignore"):
        return _dual_active_set(P, c, rows, start, max_iter, kkt or kkt_point)


def _dual_active_set(P, c, rows, start, max_iter, kkt):
    try:
        Pinv = np.linalg.inv(P)
    except np.linalg.LinAlgError:
        return None
    A, b = rows.A, rows.b
    Z = Pinv @ A.T  # P^-1 a_i for every row
    W: list[int] = sorted(start) if start else []
    z, u = -Pinv @ c, np.zeros(0)
    while W:
        sol = kkt(P, c, rows, W)
        if sol is None:
            W = W[:-1]
            continue
        zz, y = sol
        j = int(np.argmin(y))
        if y[j] < 0.0:
            W.pop(j)
            continue
        z, u = zz, y.copy()
        break
    for _ in range(max_iter):
        s = (A @ z - b + rows.tolerance(z)) / rows.scale
        if W:
            s[W] = np.inf
        p = int(np.argmin(s))
        if s[p] >= 0.0:
            return sorted(W)
        up = 0.0
        for _ in range(max_iter):
            ap = A[p]
            if W:
                N = A[W]
                ZW = Z[:, W]
                M = N @ ZW
                try:
                    r = np.linalg.solve(M, ZW.T @ ap)
                except np.linalg.LinAlgError:
                    r = np.linalg.lstsq(M, ZW.T @ ap, rcond=None)[0]
                d = Z[:, p] - ZW @ r
            else:
                r = np.zeros(0)
                d = Z[:, p].copy()
            # partial step: the largest t keeping the multipliers of W non-negative
            t1, l = np.inf, -1
            pos = np.flatnonzero(r > 1e-14 * max(1.0, float(np.max(np.abs(r))))) if r.size else r
            if pos.size:
                ratios = u[pos] / r[pos]
                j = int(np.argmin(ratios))
                t1, l = float(ratios[j]), int(pos[j])
            # full step: the t that makes row p hold
            ad = float(ap @ d)
            viol = float(b[p] - ap @ z)
            t2 = viol / ad if ad > 1e-14 * max(1.0, float(np.abs(ap) @ np.abs(d))) and viol > 0 else np.inf
            if viol <= 0:
                t2 = 0.0
            t = min(t1, t2)
            if not np.isfinite(t) or not np.all(np.isfinite(u)):
                return None  # infeasible
            if np.isfinite(t2):
                z = z + t * d
            u = u - t * r
            up += t
            if t == t2:
                W.append(p)
                u = np.append(u, up)
                break
            # partial step: row l of W leaves
            W.pop(l)
            u = np.delete(u, l)
        else:
            return None
    return None


def solve(P: np.ndarray, c: np.ndarray, rows: Rows, guess: list[int] | None, z_guess: np.ndarray | None = None) \
        -> tuple[np.ndarray, list[int]] | None:
    """The exact optimum and its sorted active set: from the working-set guess, else from the
    rows active at PIQP's point z_guess, else by the dual active-set method (started from the
    guess, then from the unconstrained minimum); None if none verifies (an infeasible QP)."""
    if guess is not None:
        res = from_working_set(P, c, rows, guess, max_iter=WARM_ITER)
        if res is not None:
            return res
    return polish(P, c, rows, z_guess, guess)


POLISH_ITER = 16  # changes of the working set tried from each guess of PIQP's active rows
POLISH_TOLS = (ACTIVE_TOL, 1e-5, 1e-4, 1e-3, 1e-2, 3e-2, 1e-1)  # relative slacks of those guesses, in turn


def polish(P: np.ndarray, c: np.ndarray, rows: Rows, z_piqp: np.ndarray | None, guess: list[int] | None = None,
           fws=None, kkt=None) -> tuple[np.ndarray, list[int]] | None:
    """After PIQP: guesses of the active set from its point (the rows whose relative slack there is
    below each of POLISH_TOLS in turn, at most POLISH_ITER changes of the set from each), else the
    dual active-set method (from `guess`, then from the unconstrained minimum).  fws, kkt: other
    implementations of `from_working_set` and `kkt_point` with the same bits (runtime/qp_kernels.py:
    the compiled twins).

    Only the set is guessed: the point is the KKT point of the set that verifies, whichever guess
    led there (module docstring).  Measured on the `obstacles` run (25 s, 249 polished QPs): the one
    guess with 4 changes of the set verified on 10 % of them and the dual method (numpy, ~0.9 ms each)
    ran on the rest; this ladder verifies on 95 % (1e-7 with 16 changes 66 %, the larger slacks 29 %),
    each ending in the set and the bits of the dual method's (measured on all 249; the reference
    path's `obstacles` run is bitwise the same as before), ~0.17 ms per polish in all."""
    fws = fws or from_working_set
    if z_piqp is not None:
        slack = rows.slack(z_piqp)
        last = None
        for tol in POLISH_TOLS:  # ever more rows of PIQP's point taken as active (the first: active_rows)
            W = np.flatnonzero(slack < tol * rows.scale).tolist()
            if W == last:
                continue
            last = W
            res = fws(P, c, rows, W, max_iter=POLISH_ITER)
            if res is not None:
                return res
    for start in ([guess] if guess else []) + [None]:
        W = dual_active_set(P, c, rows, start, kkt=kkt)
        if W is not None:
            res = fws(P, c, rows, W, max_iter=8)
            if res is not None:
                return res
    return None
