"""The planned path made optimal for the lagging person (`[safety.heading] plan_refine`): with the
side on which every critical point passes every obstacle fixed (the sweep's plan's sides,
runtime/passable.py: plan, or the whole field on the left or on the right), keeping a margin t
is a set of linear inequalities in the dog's path y = (y_0 .. y_{n-1}) (every dx along x), and
the person's predicted path is linear in y too, so the largest margin the lag model allows and
the gentlest path that keeps it are convex programs; the sides with the largest margin are taken.

Model (passable's, small headings).  psi_k = (y_{k+1} - y_k) / dx, |psi_k| <= psi_max,
|psi_k - psi_{k-1}| <= omega_max dx / v (psi_{-1} = 0), psi_k = 0 over the first `straight`
metres, |y_k - y_0| <= half_width, y_0 the start.  The person's track is y_h = L y with L the
exact linear map of `passable.person_offsets` (the filter integrated with a first-order hold,
read when the person passes x_k; `lag_matrix`).  A critical point c (offset (alpha_c, rho_c)
from its agent's base, clearance beyond h_min e_c) passing obstacle j (centre (x_j, y_j),
radius R_j) on the side s_jc in {+1, -1} keeps the margin t at every sample with
|x_k + alpha_c - x_j| < r = R_j + h_min + e_c + t iff

    s_jc (track_k + rho_c - y_j) >= sqrt(r^2 - (x_k + alpha_c - x_j)^2),

linear in y for a fixed t (track = y for the dog, L y for the person).  `best_margin` finds the
largest t by bisection on the feasibility of these rows (scipy's HiGHS LP); `refine` then takes
the largest of the plan's margins that is at most that t and, at it, the path of least

    J = sum_k (psi_k^2 + w_y (y_k - y_0)^2) dx,

the sweep's cost (a QP, PIQP's dense solver), and keeps it when the person where the filter puts
it keeps more than on the sweep's path (`passable.clearance`, checked on the samples).

The straight start (psi_k = 0 over the first `straight` metres: the pair's start transient, when
the leash first takes up the person's lag) is the row that binds in most tight fields: they need
the pair well to one side by their first obstacles.  Given shorter `straights` (descending),
`refine` tries them in turn while the largest margin stays below `target`: the longest straight
start that reaches it is taken, else the longest with the highest plan margin (a shorter one only
where it raises the margin taken, the largest of `margins` below the largest margin).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .passable import PairLimits, PersonLag, lag_transition, predicted_margin


def lag_matrix(n: int, dx: float, lag: PersonLag, speed: float) -> np.ndarray:
    """L (n x n): the person's lateral position when it passes x_k is (L y)_k for the dog's path y
    (n samples every dx, walked at `speed`, held beyond its end; the person at rest sideways at
    y_0): `passable.person_offsets(x, y) + y` for every y at once (the same filter, first-order
    hold, read at the person's times)."""
    dt = dx / speed
    n_lag = int(np.ceil(lag.leash / speed / dt)) + 1
    Phi = lag_transition(lag, dt)
    m = n + n_lag + 1
    E = np.zeros((m, n))  # the dog's samples, held beyond the end
    E[:n] = np.eye(n)
    E[n:, n - 1] = 1.0
    s0, s1 = E[0].copy(), np.zeros(n)  # the person's (y_h, dy_h) per unit of each y_j
    Y = np.empty((m, n))
    Y[0] = s0
    for k in range(m - 1):
        slope = (E[k + 1] - E[k]) / dt
        s0, s1 = (Phi[0, 0] * s0 + Phi[0, 1] * s1 + Phi[0, 2] * E[k] + Phi[0, 3] * slope,
                  Phi[1, 0] * s0 + Phi[1, 1] * s1 + Phi[1, 2] * E[k] + Phi[1, 3] * slope)
        Y[k + 1] = s0
    t_h = np.arange(n) * dt + lag.leash / speed  # when the person passes x_k
    i = np.minimum((t_h / dt).astype(int), m - 2)
    f = (t_h - i * dt) / dt
    return Y[i] * (1.0 - f)[:, None] + Y[i + 1] * f[:, None]


def sides(obstacles, offsets, person: np.ndarray, x: np.ndarray, y: np.ndarray, L: np.ndarray) -> np.ndarray:
    """s[j, c]: the side (+1: left, -1: right) on which point c passes obstacle j along the path y
    (the person where L puts it), at the sample nearest the obstacle's x."""
    ob = np.asarray(obstacles, float).reshape(-1, 3)
    track = np.where(person[None, :], (L @ y)[:, None], y[:, None])  # (n, c)
    k = np.abs(x[None, :, None] + offsets[None, None, :, 0] - ob[:, None, None, 0]).argmin(axis=1)  # (j, c)
    c = np.arange(len(offsets))
    return np.where(track[k, c[None, :]] + offsets[None, :, 1] >= ob[:, 1:2], 1.0, -1.0)


def obstacle_rows(obstacles, offsets, person, x, L, lim: PairLimits, t: float, s: np.ndarray):
    """(G, h) with G y <= h the rows of the module docstring at the margin t (sides s)."""
    ob = np.asarray(obstacles, float).reshape(-1, 3)
    n = len(x)
    G, h = [], []
    for j, (xo, yo, R) in enumerate(ob):
        for c, (alpha, rho, extra) in enumerate(offsets):
            r = R + lim.h_min + max(extra + t, -lim.h_min)
            d = x + alpha - xo
            k = np.flatnonzero(np.abs(d) < r)
            if not len(k):
                continue
            if person[c]:
                rows = L[k]
            else:  # the dog's track is y itself: unit rows
                rows = np.zeros((len(k), n))
                rows[np.arange(len(k)), k] = 1.0
            G.append(-s[j, c] * rows)
            h.append(-np.sqrt(r * r - d[k] ** 2) + s[j, c] * (rho - yo))
    if not G:
        return np.zeros((0, n)), np.zeros(0)
    return np.vstack(G), np.concatenate(h)


def heading_matrix(n: int, dx: float) -> np.ndarray:
    """D ((n - 1) x n): psi = D y, psi_k = (y_{k+1} - y_k) / dx."""
    return (np.eye(n, k=1) - np.eye(n))[:-1] / dx


def kinematic_rows(x: np.ndarray, lim: PairLimits, y0: float):
    """(G, h, A, b, lower, upper): the heading and rate bounds (G y <= h), the start and the
    straight start (A y = b) and the half-width (bounds) of the module docstring."""
    n = len(x)
    D = heading_matrix(n, lim.dx)
    DD = np.vstack([D[:1], D[1:] - D[:-1]])  # psi_k - psi_{k-1}, psi_{-1} = 0
    rate = lim.omega_max * lim.dx / lim.speed
    G = np.vstack([D, -D, DD, -DD])
    h = np.concatenate([np.full(2 * (n - 1), lim.psi_max), np.full(2 * (n - 1), rate)])
    A, b = [np.eye(1, n, 0)], [np.array([y0])]
    if lim.straight > 0.0:
        k = np.flatnonzero(x[:-1] - x[0] < lim.straight)
        A.append(D[k])
        b.append(np.zeros(len(k)))
    w = np.inf if lim.half_width is None else lim.half_width
    return G, h, np.vstack(A), np.concatenate(b), np.full(n, y0 - w), np.full(n, y0 + w)


def _feasible(obstacles, offsets, person, x, L, lim, t, s, K):
    """A path keeping the margin t with the sides s (HiGHS LP, no objective), or None."""
    from scipy import sparse
    from scipy.optimize import linprog

    G, h = obstacle_rows(obstacles, offsets, person, x, L, lim, t, s)
    Gk, hk, A, b, lo, hi = K
    bounds = list(zip(np.where(np.isfinite(lo), lo, None), np.where(np.isfinite(hi), hi, None)))
    r = linprog(np.zeros(len(x)), A_ub=sparse.csr_array(np.vstack([Gk, G])), b_ub=np.concatenate([hk, h]),
                A_eq=sparse.csr_array(A), b_eq=b, bounds=bounds, method="highs")
    return r.x if r.status == 0 else None


def best_margin(obstacles, offsets, person, x, L, lim: PairLimits, y0: float, s: np.ndarray,
                lo: float = -0.3, hi: float = 0.5, tol: float = 0.005) -> tuple[float | None, np.ndarray | None]:
    """The largest margin t in [lo, hi] (to tol) that a path with the sides s keeps, and that path
    (None, None: infeasible even at lo)."""
    K = kinematic_rows(x, lim, y0)
    y = _feasible(obstacles, offsets, person, x, L, lim, lo, s, K)
    if y is None:
        return None, None
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        ym = _feasible(obstacles, offsets, person, x, L, lim, mid, s, K)
        if ym is None:
            hi = mid
        else:
            lo, y = mid, ym
    return lo, y


def gentlest(obstacles, offsets, person, x, L, lim: PairLimits, y0: float, s: np.ndarray, t: float,
             w_y: float = 0.01) -> np.ndarray | None:
    """The path of least J (module docstring) that keeps the margin t with the sides s (None when
    PIQP does not solve it)."""
    import piqp

    n = len(x)
    G, h = obstacle_rows(obstacles, offsets, person, x, L, lim, t, s)
    Gk, hk, A, b, lo, hi = kinematic_rows(x, lim, y0)
    D = heading_matrix(n, lim.dx)
    P = 2.0 * lim.dx * (D.T @ D + w_y * np.eye(n))
    c = np.full(n, -2.0 * lim.dx * w_y * y0)
    Gall = np.vstack([Gk, G])
    solver = piqp.DenseSolver()
    solver.settings.verbose = False
    solver.setup(np.asfortranarray(P), c, np.asfortranarray(A), b, np.asfortranarray(Gall),
                 np.full(len(Gall), -np.inf), np.concatenate([hk, h]), lo, hi)
    if solver.solve() != piqp.PIQP_SOLVED:
        return None
    return np.array(solver.result.x)


def predicted(obstacles, offsets, person, path: dict, L: np.ndarray, lim: PairLimits) -> float:
    """What every point keeps beyond h_min and its own margin along the path, the person where
    L puts it (passable.predicted_margin, as passable.plan reports it)."""
    y = path["y"]
    return float(predicted_margin(obstacles, offsets, person, path, L @ y - y,
                                  lim.h_min + np.maximum(offsets[:, 2], -lim.h_min)))


def best_sides(obstacles, offsets, person, x, L, lim: PairLimits, y0: float, s_sweep: np.ndarray,
               floor: float) -> tuple[float | None, np.ndarray | None, str | None]:
    """The largest margin above `floor` over the candidate sides (the sweep's, the whole field on
    the left, on the right): (t, sides, name), or (None, None, None) when none keeps `floor`.  After
    the first, a single LP at the best margin so far rules out sides that keep less."""
    s, t_best, which = None, None, None
    for name, cand in (("sweep", s_sweep), ("left", np.ones_like(s_sweep)), ("right", -np.ones_like(s_sweep))):
        lo = floor if t_best is None else t_best + 0.005
        t, _ = best_margin(obstacles, offsets, person, x, L, lim, y0, cand, lo=lo)
        if t is not None and (t_best is None or t > t_best + 1e-9):
            s, t_best, which = cand, t, name
    return t_best, s, which


def straight_ladder(straight: float, shortest: float | None, step: float = 0.5) -> tuple[float, ...]:
    """The shorter straight starts `refine` may try (`[safety.heading] plan_straight_min`): straight
    - step, straight - 2 step, ... down to `shortest` (included); () when `shortest` is None or not
    shorter."""
    if shortest is None or shortest >= straight:
        return ()
    k = int(np.floor((straight - shortest) / step + 1e-9))
    out = [straight - step * (i + 1) for i in range(k)]
    if not out or out[-1] > shortest + 1e-9:
        out.append(float(shortest))
    return tuple(round(v, 9) for v in out)


def refine(obstacles, offsets, person, path: dict, lim: PairLimits, lag: PersonLag,
           margins=(0.3, 0.2, 0.15, 0.1, 0.05, 0.0, -0.05, -0.1, -0.15, -0.2), w_y: float = 0.01,
           straights: tuple = (), target: float = 0.1) -> dict:
    """The sweep's plan `path` (passable.plan with `lag`) refined (module docstring): a new path
    dict (x, y, psi, margin, person_offset, predicted_margin, refined_from, best_margin, sides,
    straight) when it predicts more for every point, else `path` itself with refined_from = None.
    `straights`: shorter straight starts (m) tried while the largest margin is below `target`."""
    off = np.asarray(offsets, float)
    person = np.asarray(person, bool)
    x, y_sweep = path["x"], path["y"]
    if len(x) < 3:
        return dict(path, refined_from=None)
    L = lag_matrix(len(x), lim.dx, lag, lim.speed)
    y0 = float(y_sweep[0])
    before = predicted(obstacles, off, person, path, L, lim)
    s_sweep = sides(obstacles, off, person, x, y_sweep, L)

    def rung(t: float) -> float:  # the plan margin taken for a largest margin t: the largest of `margins` <= t
        return next((m for m in margins if m <= t + 1e-9), t)

    t_best, s, which, lim_t = None, None, None, lim
    for straight in (lim.straight, *sorted((v for v in straights if v < lim.straight), reverse=True)):
        if t_best is not None and rung(t_best) >= target:
            break
        lim_k = replace(lim, straight=straight)
        floor = min(before, 0.0) - 0.3 if t_best is None else t_best + 0.005
        t, s_k, which_k = best_sides(obstacles, off, person, x, L, lim_k, y0, s_sweep, floor)
        # (a shorter straight start only for a higher plan margin)
        if t is not None and (t_best is None or rung(t) > rung(t_best)):
            t_best, s, which, lim_t = t, s_k, which_k, lim_k
    if t_best is None or t_best <= before:
        return dict(path, refined_from=None)
    t = rung(t_best)
    y = gentlest(obstacles, off, person, x, L, lim_t, y0, s, t, w_y)
    if y is None:
        return dict(path, refined_from=None)
    new = {"x": x, "y": y, "psi": np.r_[np.diff(y) / lim.dx, 0.0], "dy": path.get("dy", 0.0)}
    got = predicted(obstacles, off, person, new, L, lim)
    if got <= before + 1e-3:
        return dict(path, refined_from=None)
    new.update(margin=t, person_offset=L @ y - y, predicted_margin=got, lag_iterations=path.get("lag_iterations"),
               refined_from=float(before), best_margin=float(t_best), sides=which, straight=float(lim_t.straight))
    return new
