"""Whether an obstacle field can be passed at all by the leashed pair within its heading limits
(issue 13, the robustness campaign's fields): a reachability sweep of the planar model that the
heading layer steers (runtime/heading.py), with no controller in it.

Model.  The dog's base walks along +x at the speed v with the heading psi, |psi| <= psi_max and
|dpsi/dt| <= omega_max (the bounds of `[safety.heading]`: what the leashed pair can follow,
measured, README "The safety layer"), and the person walks exactly in the dog's track.  A
critical point c of either agent sits at the offset (alpha_c, rho_c) from its base in the
heading frame; at small headings its path is the base's path shifted by (alpha_c, rho_c), so the
point keeps h_min from obstacle j (centre o_j, radius R_j) iff the base's path keeps R_j + h_min
from o_j - (alpha_c, rho_c).  With x as the independent variable and small angles (tan psi = psi:
0.34 % at 0.1 rad),

    dy/dx = psi,    dpsi/dx = omega / v,    |omega| <= omega_max,    |psi| <= psi_max,

swept over a grid of (y, psi) cells: the x step dx, one psi cell dpsi = omega_max dx / v (the
largest heading change per step) and one y cell dy = dx dpsi, so that a step at the heading
i dpsi moves the path by exactly i cells (nothing is rounded, nothing accumulates).  The set of
reachable cells is advanced step by step (shift each psi row by its own cells, let psi move by at
most one cell, remove the cells inside an obstacle's disc) from the dog's start (y_0, psi = 0);
the field is passable when a cell is still reachable at the end of the path.

What it certifies.  The person in the dog's track is the best case for the pair (measured: it
walks 5-15 cm aside and lags the dog's lateral motion by about 1.5 s), the model has no margin
and the sweep is exact on its grid up to one y cell (0.8 mm at the defaults), so a field it calls
**impassable** cannot be walked by any controller that keeps these heading limits without a
critical point coming inside h_min; a field it calls passable may still be too hard for ours.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PairLimits:
    """The planar limits of the pair (defaults: `[safety.heading]` and the trot's speed)."""

    speed: float = 1.2  # m/s
    psi_max: float = 0.1  # rad
    omega_max: float = 0.1  # rad/s
    h_min: float = 0.25  # m, clearance of every critical point from an obstacle's edge
    dx: float = 0.1  # m, the sweep's step along the path
    half_width: float | None = None  # m, the base keeps |y - y0| <= half_width (a sidewalk); None: no bound
    straight: float = 0.0  # m, the heading stays 0 over the first `straight` metres (the gait's start)


def sweep(obstacles, offsets, x0: float, x1: float, y0: float = 0.0, limits: PairLimits | None = None,
          keep: list | None = None, lag: tuple | None = None) -> dict:
    """Sweep the reachable set from (x0, y0, psi = 0) to x1 (module docstring).

    obstacles: [[x, y, radius], ...] (m); offsets: the critical points' (alpha, rho) offsets from
    the base in the heading frame, both agents' ((k, 2), m), optionally with a third column: that
    point's clearance beyond h_min (m; e.g. a margin for the person's lag, `plan`).  Returns {"passable": bool,
    "blocked_x": x where nothing was reachable any more (None when passable), "y_range":
    [lowest, highest] y reachable at x1 (None when blocked, or when a path got beyond every
    obstacle, which leaves it free to the end)}.  `keep`: a list that receives the reachable set
    of every step and the grid (for `plan`); the sweep then runs to x1 inside a corridor 0.5 m
    beyond the outermost disc instead of stopping when a path gets beyond every disc.  `lag`: (mask
    over the offsets' rows, e) with e[k] (m) the lateral offset at x0 + k dx of the masked points
    from where the base's track puts them (the person's predicted lag behind the dog's sideways
    motion, `plan`); the masked points' discs move by -e[k] at step k (e held at its last value
    beyond its end)."""
    lim = limits or PairLimits()
    ob = np.asarray(obstacles, float).reshape(-1, 3)
    off = np.asarray(offsets, float)
    off = off.reshape(-1, off.shape[-1] if off.ndim > 1 else 2)
    extra = off[:, 2] if off.shape[1] > 2 else np.zeros(len(off))
    dpsi = lim.omega_max * lim.dx / lim.speed
    dy = lim.dx * dpsi
    n_psi = int(np.floor(lim.psi_max / dpsi + 1e-9))
    # discs of the base's forbidden region: each obstacle seen from each critical point
    cx = (ob[:, None, 0] - off[None, :, 0]).ravel()
    cy = (ob[:, None, 1] - off[None, :, 1]).ravel()
    cr = (ob[:, None, 2] + lim.h_min + np.maximum(extra[None, :], -lim.h_min)).ravel()
    if not len(cx):
        return {"passable": True, "blocked_x": None, "y_range": None}
    lagged, e_lag = None, None
    if lag is not None:
        lagged = np.tile(np.asarray(lag[0], bool), len(ob))  # (disc order: obstacle-major, as cx)
        e_lag = np.asarray(lag[1], float)
        e_max = float(np.max(np.abs(e_lag))) if len(e_lag) else 0.0
        cy_base = cy.copy()
    # beyond every disc by `out` a path is free for good: from the outermost heading it turns
    # parallel within psi_max^2 v / (2 omega_max) (6 cm at the defaults)
    out = lim.psi_max ** 2 * lim.speed / (2 * lim.omega_max) + 2 * dy
    y_lo, y_hi = float(np.min(cy - cr)) - out, float(np.max(cy + cr)) + out
    if lag is not None:
        y_lo, y_hi = y_lo - e_max, y_hi + e_max
    if (y0 < y_lo or y0 > y_hi) and keep is None:
        return {"passable": True, "blocked_x": None, "y_range": None}
    y_lo, y_hi = min(y_lo, y0), max(y_hi, y0)
    lo, hi = y_lo - 0.5, y_hi + 0.5
    if lim.half_width is not None:  # the grid covers the sidewalk
        lo, hi = min(lo, y0 - lim.half_width - dy), max(hi, y0 + lim.half_width + dy)
    ny = int(np.ceil((hi - lo) / dy)) + 1
    yc = lo + dy * np.arange(ny)
    i_lo, i_hi = int(np.searchsorted(yc, y_lo)), int(np.searchsorted(yc, y_hi, "right"))
    if lim.half_width is not None:  # the sidewalk's edges; no escape beyond the discs then (swept to the end)
        w_lo, w_hi = int(np.searchsorted(yc, y0 - lim.half_width)), int(np.searchsorted(yc, y0 + lim.half_width, "right"))
        i_lo, i_hi = 0, len(yc)
    reach = np.zeros((2 * n_psi + 1, ny), bool)  # row i: psi = (i - n_psi) dpsi
    reach[n_psi, int(round((y0 - lo) / dy))] = True
    steps = int(np.ceil((x1 - x0) / lim.dx))
    shift = np.arange(-n_psi, n_psi + 1)
    if keep is not None:
        keep += [{"x0": x0, "dx": lim.dx, "yc": yc, "shift": shift}, reach.copy()]
    # y += dx psi: row i moves by shift[i] cells (moved[i, j] = reach[i, j - shift[i]], False from off the grid)
    src_col = np.arange(ny)[None, :] - shift[:, None]
    on_grid = (src_col >= 0) & (src_col < ny)
    src_flat = np.arange(len(shift))[:, None] * ny + np.clip(src_col, 0, ny - 1)
    for k in range(1, steps + 1):
        x = x0 + k * lim.dx
        moved = reach.ravel()[src_flat] & on_grid
        reach[...] = moved
        reach[1:] |= moved[:-1]  # psi changes by at most one cell per step
        reach[:-1] |= moved[1:]
        if lim.half_width is not None:
            reach[:, :w_lo] = False
            reach[:, w_hi:] = False
        if x - x0 < lim.straight:
            reach[:n_psi] = False
            reach[n_psi + 1:] = False
        if lagged is not None:
            cy = np.where(lagged, cy_base - e_lag[min(k, len(e_lag) - 1)], cy_base) if len(e_lag) else cy_base
        near = np.abs(cx - x) < cr
        for j in np.flatnonzero(near):
            w = np.sqrt(cr[j] ** 2 - (cx[j] - x) ** 2)
            a, b = np.searchsorted(yc, cy[j] - w, "right"), np.searchsorted(yc, cy[j] + w, "left")
            reach[:, a:b] = False
        rows = reach.any(axis=0)
        if keep is not None:
            keep.append(reach.copy())
        if not rows.any():
            return {"passable": False, "blocked_x": round(float(x), 3), "y_range": None}
        if keep is None and (rows[:i_lo].any() or rows[i_hi:].any()):  # beyond every disc: free to the end
            return {"passable": True, "blocked_x": None, "y_range": None}
    ys = yc[reach.any(axis=0)]
    return {"passable": True, "blocked_x": None, "y_range": [round(float(ys.min()), 4), round(float(ys.max()), 4)]}


# the filter fitted per leash kind (w rad/s, z), with no delay: over kept campaign runs of the planned
# path (README "What a field leaves the pair": rigid, 7.3 cm rms; "1000 runs of the path made optimal
# for the person's lag": cable, 8 runs of 50 s, 8.6 cm rms); `[safety.heading] plan_lag_w / _z` default
LAG_FITS = {"rigid": (0.314, 0.32), "cable": (0.212, 0.252)}


@dataclass
class PersonLag:
    """The person's sideways motion as a second-order filter of the dog's (what `plan` predicts):
    y_h = w^2 / (s^2 + 2 z w s + w^2) y_d in time, the person `leash` metres behind the dog along
    the path.  Defaults: the fit over kept runs of the planned-path campaign (README "What a field
    leaves the pair": w = 0.314 rad/s, z = 0.32, no delay; 7.3 cm rms against 17.4 cm for the person
    in the dog's track), leash 1.75 m (the leash's length in the steady walk)."""

    w: float = LAG_FITS["rigid"][0]  # rad/s
    z: float = LAG_FITS["rigid"][1]
    leash: float = 1.75  # m


def lag_transition(lag: PersonLag, dt: float) -> np.ndarray:
    """Phi = expm(A dt) of the state (y_h, dy_h, y_d, dy_d/dt): the filter of `PersonLag` driven by
    the dog's y ramping between samples dt apart (first-order hold)."""
    from scipy.linalg import expm

    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[1, 0], A[1, 1], A[1, 2] = -lag.w ** 2, -2.0 * lag.z * lag.w, lag.w ** 2
    A[2, 3] = 1.0
    return expm(A * dt)


def person_offsets(x: np.ndarray, y: np.ndarray, lag: PersonLag, speed: float, y_h0: float | None = None) -> np.ndarray:
    """e[k] = y_h(at x[k]) - y[k]: where the person passes x[k] (in time: the dog's time there plus
    leash / speed) less the dog's path there, for the dog's path y(x) (uniform x, walked at `speed`
    from x[0]) and the person at rest sideways at y_h0 (default y[0]) when the dog is at x[0].  The
    filter is integrated exactly for a piecewise-linear y_d(t) (held beyond the path's end)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 2:
        return np.zeros(len(x))
    dt = float(x[1] - x[0]) / speed
    n_lag = int(np.ceil(lag.leash / speed / dt)) + 1
    yd = np.concatenate([y, np.full(n_lag + 1, y[-1])])
    Phi = lag_transition(lag, dt)
    s = np.array([y[0] if y_h0 is None else y_h0, 0.0])
    yh = np.empty(len(yd))
    yh[0] = s[0]
    for k in range(len(yd) - 1):
        full = Phi @ np.array([s[0], s[1], yd[k], (yd[k + 1] - yd[k]) / dt])
        s = full[:2]
        yh[k + 1] = s[0]
    t_h = np.arange(len(x)) * dt + lag.leash / speed  # when the person passes x[k]
    return np.interp(t_h, np.arange(len(yd)) * dt, yh) - y


def _cheapest(sets: list, grid: dict, lim: PairLimits, y0: float, w_y: float) -> dict:
    """Among the paths of reachable cells (`sweep(keep=...)`) that reach the end, the one of least
    J = sum_k (psi_k^2 + w_y (y_k - y0)^2) dx, by a backward pass of the cost-to-go (on the columns
    that some step reaches: the others are never on a path)."""
    yc_all, shift = grid["yc"], grid["shift"]
    used = np.flatnonzero(np.any([s.any(axis=0) for s in sets], axis=0))
    c0, c1 = int(used[0]), int(used[-1]) + 1
    yc = yc_all[c0:c1]
    n_rows, ny = len(shift), len(yc)
    n_psi = (n_rows - 1) // 2
    psi = (np.arange(n_rows) - n_psi) * lim.omega_max * lim.dx / lim.speed
    cost = (psi[:, None] ** 2 + w_y * (yc[None, :] - y0) ** 2) * lim.dx
    # from cell (i, j) a step at the heading row i reaches column j + shift[i], in row i + d: the
    # successors' flat indices and whether they are on the grid, per d (0 first: it wins ties)
    col = np.arange(ny)[None, :] + shift[:, None]
    rows = np.arange(n_rows)[:, None]
    succ = []
    for d in (0, -1, 1):
        ok = (col >= 0) & (col < ny) & (rows + d >= 0) & (rows + d < n_rows)
        succ.append((d, np.where(ok, np.clip(rows + d, 0, n_rows - 1) * ny + np.clip(col, 0, ny - 1), 0), ok))
    J = np.where(sets[-1][:, c0:c1], cost, np.inf)
    choice = []  # per step k: the psi change (-1, 0, +1) from each cell toward k + 1
    for r in sets[-2::-1]:
        flat = J.ravel()
        best = np.full_like(J, np.inf)
        arg = np.zeros(J.shape, np.int8)
        for d, idx, ok in succ:
            Jd = np.where(ok, flat[idx], np.inf)
            better = Jd < best
            best[better] = Jd[better]
            arg[better] = d
        J = np.where(r[:, c0:c1], cost + best, np.inf)
        choice.append(arg)
    choice.reverse()
    i, j = n_psi, int(np.argmax(sets[0][n_psi])) - c0  # the start cell
    if not np.isfinite(J[i, j]):
        raise RuntimeError("passable.plan: the start cell does not reach the end")  # cannot happen: passable
    path = [(i, j)]
    for arg in choice:
        i, j = i + int(arg[i, j]), j + int(shift[i])
        path.append((i, j))
    idx = np.array(path)
    return {"x": grid["x0"] + lim.dx * np.arange(len(path)), "y": yc[idx[:, 1]], "psi": psi[idx[:, 0]],
            "dy": float(yc_all[1] - yc_all[0]), "straight": float(lim.straight)}


def clearance(obstacles, offsets, path: dict, shift: np.ndarray | None = None) -> float:
    """The least distance (m) from an obstacle's edge of the critical points at `offsets` (their
    first two columns: along x and y from the base, the sweep's small-heading model) along a path
    {x, y}, each point moved sideways by shift[k] at sample k when given (the person's predicted
    offset from the dog's track); checked exactly on the path's samples."""
    ob = np.asarray(obstacles, float).reshape(-1, 3)
    off = np.asarray(offsets, float).reshape(len(offsets), -1)
    if not len(ob):
        return np.inf
    px = path["x"][:, None] + off[None, :, 0]
    py = path["y"][:, None] + off[None, :, 1] + (0.0 if shift is None else np.asarray(shift)[:, None])
    d = np.hypot(px[:, :, None] - ob[None, None, :, 0], py[:, :, None] - ob[None, None, :, 1]) - ob[None, None, :, 2]
    return float(d.min())


def predicted_margin(obstacles, offsets, person: np.ndarray, path: dict, e: np.ndarray, base: np.ndarray) -> float:
    """What every critical point keeps along the path beyond its clearance `base` (h_min and its own
    margin, per point), the person's points (mask `person`) moved sideways by its predicted offset e,
    the dog's where the path puts them (each group measured against its largest base)."""
    got = clearance(obstacles, offsets[person], path, e) - base[person].max()
    if (~person).any():
        got = min(got, clearance(obstacles, offsets[~person], path) - base[~person].max())
    return got


def plan(obstacles, offsets, x0: float, x1: float, y0: float = 0.0, limits: PairLimits | None = None,
         margins=(0.3, 0.2, 0.15, 0.1, 0.05, 0.0, -0.05, -0.1), w_y: float = 0.01, person=None,
         lag: PersonLag | None = None, iterations: int = 8) -> dict | None:
    """A path through the field within the limits, for the heading layer to follow (`[safety.heading]
    plan`): the largest of `margins` (m, added to every point's clearance beyond h_min: the offsets'
    third column, none below h_min) at which the sweep passes inside its corridor, then, among the
    paths of reachable cells that reach x1, the one of least

        J = sum_k (psi_k^2 + w_y (y_k - y0)^2) dx

    (small headings: early, gentle manoeuvres that a person lagging behind the dog can follow; the
    line y0 preferred), by a backward pass of the cost-to-go over the reachable cells.

    With `lag` (and `person`: a mask over the offsets' rows, the person's points) the person does
    not walk in the dog's track but follows it through the filter of `PersonLag`: the plan is
    iterated to a fixed point of path -> the person's predicted offsets e (`person_offsets`) ->
    the sweep with the person's discs moved by e -> path, accepted at a margin when the person's
    points, where the filter puts them, keep that margin (`clearance`); a margin at which no
    iterate does is given up for the next; when none holds at any margin, the iterate (the first
    of each margin being the plan of the person in the dog's track) whose points keep the most.
    Returns {"margin", "x", "y", "psi", "dy", "straight"} (arrays every dx from x0, the straight
    start kept; with `lag` also
    "person_offset": e, "lag_iterations" and "predicted_margin": what every point keeps beyond
    h_min and its own margin with the person where the filter puts it), or None when the field is
    impassable even without a margin."""
    lim = limits or PairLimits()
    if len(np.asarray(obstacles, float).reshape(-1, 3)) == 0:
        n = int(np.ceil((x1 - x0) / lim.dx)) + 1
        return {"margin": margins[0], "x": x0 + lim.dx * np.arange(n), "y": np.full(n, float(y0)), "psi": np.zeros(n),
                "dy": 0.0, "straight": float(lim.straight)}
    off = np.asarray(offsets, float)
    off = off.reshape(-1, off.shape[-1] if off.ndim > 1 else 2)
    extra = off[:, 2] if off.shape[1] > 2 else np.zeros(len(off))
    mask = None
    if lag is not None:
        mask = np.zeros(len(off), bool) if person is None else np.asarray(person, bool)
        if mask.shape != (len(off),):
            raise ValueError(f"passable.plan: person must mask the {len(off)} offsets, got shape {mask.shape}")
        if not mask.any():
            lag = None
    best = None  # with lag: the iterate whose points keep the most beyond h_min + the offsets' own margins
    base = lim.h_min + np.maximum(extra, -lim.h_min)
    for m in margins:
        om = np.column_stack([off[:, :2], np.maximum(extra + m, 0.0)])
        e = None
        for it in range(iterations if lag is not None else 1):
            keep: list = []
            if not sweep(obstacles, om, x0, x1, y0, lim, keep, None if e is None else (mask, e))["passable"]:
                break
            path = _cheapest(keep[1:], keep[0], lim, y0, w_y)
            path["margin"] = m
            if lag is None:
                return path
            e_new = person_offsets(path["x"], path["y"], lag, lim.speed)
            # the person's points where the filter puts them, the dog's where the path does (each
            # group has one margin of its own: the offsets' third column)
            got = predicted_margin(obstacles, om, mask, path, e_new, base)
            path["person_offset"], path["lag_iterations"], path["predicted_margin"] = e_new, it + 1, got
            if got >= m - 2.0 * path["dy"] - 1e-9:  # it keeps this margin (to the sweep's grid: a cell or two)
                return path
            if best is None or got > best["predicted_margin"]:
                best = path
            e = e_new if e is None else 0.5 * (e + e_new)  # (damped: the path moves with e)
    return best


def margin(obstacles, offsets, x0: float, x1: float, y0: float = 0.0, limits: PairLimits | None = None,
           margins=(0.5, 0.4, 0.3, 0.25, 0.2, 0.15, 0.1, 0.05, 0.0)) -> float | None:
    """The largest of `margins` (m) that every critical point can keep beyond h_min along some path
    within the limits (the sweep at each, largest first), or None: impassable even at h_min."""
    off = np.asarray(offsets, float).reshape(-1, 2)
    for m in margins:
        if sweep(obstacles, np.column_stack([off, np.full(len(off), m)]), x0, x1, y0, limits)["passable"]:
            return m
    return None


def field_margin(built, obstacles, x1: float) -> float | None:
    """`margin` for a built scenario (runtime/scenario.py: Built) and a fixed obstacle field along
    +x up to x1: the limits of its `[safety.heading]` (psi_max, omega_max, plan_half_width) and
    h_min, its critical points' offsets, the dog's designed speed, from the dog's start."""
    qp = built.safety
    hp = qp.p.heading
    off_d, off_h, speed = qp.pair_points()
    x = built.initial[qp.dog.name].x
    lim = PairLimits(speed=speed, psi_max=hp.psi_max, omega_max=hp.omega_max, h_min=qp.p.h_min, dx=0.2,
                     half_width=hp.plan_half_width)
    return margin(obstacles, np.vstack([off_d, off_h]), float(x[0]), float(x1), float(x[1]), lim)
