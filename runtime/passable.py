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


def _moved(a: np.ndarray, s: int, fill) -> np.ndarray:
    """a moved by s cells along its last axis (out[..., j + s] = a[..., j]), `fill` where nothing moved in."""
    out = np.full_like(a, fill)
    if s > 0:
        out[..., s:] = a[..., :-s]
    elif s < 0:
        out[..., :s] = a[..., -s:]
    else:
        out[...] = a
    return out


def sweep(obstacles, offsets, x0: float, x1: float, y0: float = 0.0, limits: PairLimits | None = None,
          keep: list | None = None) -> dict:
    """Sweep the reachable set from (x0, y0, psi = 0) to x1 (module docstring).

    obstacles: [[x, y, radius], ...] (m); offsets: the critical points' (alpha, rho) offsets from
    the base in the heading frame, both agents' ((k, 2), m), optionally with a third column: that
    point's clearance beyond h_min (m; e.g. a margin for the person's lag, `plan`).  Returns {"passable": bool,
    "blocked_x": x where nothing was reachable any more (None when passable), "y_range":
    [lowest, highest] y reachable at x1 (None when blocked, or when a path got beyond every
    obstacle, which leaves it free to the end)}.  `keep`: a list that receives the reachable set
    of every step and the grid (for `plan`); the sweep then runs to x1 inside a corridor 0.5 m
    beyond the outermost disc instead of stopping when a path gets beyond every disc."""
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
    # beyond every disc by `out` a path is free for good: from the outermost heading it turns
    # parallel within psi_max^2 v / (2 omega_max) (6 cm at the defaults)
    out = lim.psi_max ** 2 * lim.speed / (2 * lim.omega_max) + 2 * dy
    y_lo, y_hi = float(np.min(cy - cr)) - out, float(np.max(cy + cr)) + out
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
    for k in range(1, steps + 1):
        x = x0 + k * lim.dx
        moved = np.array([_moved(reach[i], s, False) for i, s in enumerate(shift)])  # y += dx psi: row i by s cells
        reach[...] = moved
        reach[1:] |= moved[:-1]  # psi changes by at most one cell per step
        reach[:-1] |= moved[1:]
        if lim.half_width is not None:
            reach[:, :w_lo] = False
            reach[:, w_hi:] = False
        if x - x0 < lim.straight:
            reach[:n_psi] = False
            reach[n_psi + 1:] = False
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


def plan(obstacles, offsets, x0: float, x1: float, y0: float = 0.0, limits: PairLimits | None = None,
         margins=(0.3, 0.2, 0.15, 0.1, 0.05, 0.0, -0.05, -0.1), w_y: float = 0.01) -> dict | None:
    """A path through the field within the limits, for the heading layer to follow (`[safety.heading]
    plan`): the largest of `margins` (m, added to every point's clearance beyond h_min: the offsets'
    third column, none below h_min) at which the sweep passes inside its corridor, then, among the
    paths of reachable cells that reach x1, the one of least

        J = sum_k (psi_k^2 + w_y (y_k - y0)^2) dx

    (small headings: early, gentle manoeuvres that a person lagging behind the dog can follow; the
    line y0 preferred), by a backward pass of the cost-to-go over the reachable cells.  Returns
    {"margin", "x", "y", "psi", "dy"} (arrays every dx from x0), or None when the field is
    impassable even without a margin."""
    lim = limits or PairLimits()
    if len(np.asarray(obstacles, float).reshape(-1, 3)) == 0:
        n = int(np.ceil((x1 - x0) / lim.dx)) + 1
        return {"margin": margins[0], "x": x0 + lim.dx * np.arange(n), "y": np.full(n, float(y0)), "psi": np.zeros(n),
                "dy": 0.0}
    off = np.asarray(offsets, float)
    off = off.reshape(-1, off.shape[-1] if off.ndim > 1 else 2)
    extra = off[:, 2] if off.shape[1] > 2 else np.zeros(len(off))
    for m in margins:
        keep: list = []
        om = np.column_stack([off[:, :2], np.maximum(extra + m, 0.0)])
        if not sweep(obstacles, om, x0, x1, y0, lim, keep)["passable"]:
            continue
        g, sets = keep[0], keep[1:]
        yc, shift = g["yc"], g["shift"]
        n_psi = (len(shift) - 1) // 2
        psi = (np.arange(len(shift)) - n_psi) * lim.omega_max * lim.dx / lim.speed
        cost = (psi[:, None] ** 2 + w_y * (yc[None, :] - y0) ** 2) * lim.dx
        J = np.where(sets[-1], cost, np.inf)
        choice = []  # per step k: the psi change (-1, 0, +1) from each cell toward k + 1
        for r in sets[-2::-1]:
            best = np.full_like(J, np.inf)
            arg = np.zeros(J.shape, np.int8)
            for d in (0, -1, 1):  # successor psi row i + d, reached at y + shift[i]
                Jd = np.full_like(J, np.inf)
                lo_, hi_ = max(0, -d), len(shift) - max(0, d)
                Jd[lo_:hi_] = J[lo_ + d:hi_ + d]
                for i, sft in enumerate(shift):  # J at (i + d, j + shift[i]) for every j
                    row = _moved(Jd[i], -int(sft), np.inf)
                    better = row < best[i]
                    best[i, better] = row[better]
                    arg[i, better] = d
            J = np.where(r, cost + best, np.inf)
            choice.append(arg)
        choice.reverse()
        i, j = n_psi, int(np.argmax(sets[0][n_psi]))  # the start cell
        if not np.isfinite(J[i, j]):
            raise RuntimeError("passable.plan: the start cell does not reach the end")  # cannot happen: passable
        path = [(i, j)]
        for arg in choice:
            i, j = i + int(arg[i, j]), j + int(shift[i])
            path.append((i, j))
        idx = np.array(path)
        return {"margin": m, "x": x0 + lim.dx * np.arange(len(path)), "y": yc[idx[:, 1]], "psi": psi[idx[:, 0]],
                "dy": float(yc[1] - yc[0])}
    return None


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
