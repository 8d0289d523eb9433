"""The passability sweep and the planner of obstacle fields (runtime/passable.py), re-checked
independently: a single obstacle is passable iff the hardest dodge to one side (turn at the
largest rate, then hold the largest heading: it maximises |y| at every x) clears it, computed
here in closed form on the sweep's steps; a planned path keeps every critical point h_min + its
margin from every obstacle's edge (distances computed here from the path and the offsets) and
keeps the heading and rate limits.  Cases within two y cells (1.7 mm) of the boundary are left
out: the sweep starts from the grid cell nearest y0."""
from __future__ import annotations

import numpy as np

from runtime.passable import PairLimits, plan, sweep

OFF = np.array([[0.32, 0.157], [0.32, -0.157], [-0.32, 0.157], [-0.32, -0.157], [0.0, 0.09], [0.0, -0.09]])


def _dodge_clears(ob, lim: PairLimits, side: float) -> tuple[bool, float]:
    """Whether the hardest dodge to `side` (+1 left, -1 right) clears obstacle ob = (x, y, r),
    and by how much at worst (m; negative: inside)."""
    dpsi = lim.omega_max * lim.dx / lim.speed
    n_psi = int(np.floor(lim.psi_max / dpsi + 1e-9))
    xs, ys, y, worst = [], [], 0.0, np.inf
    for k in range(int(np.ceil((ob[0] + 2.0) / lim.dx)) + 1):
        xs.append(k * lim.dx)
        ys.append(y)
        y += lim.dx * side * min(k, n_psi) * dpsi  # y_{k+1} = y_k + dx psi_k, psi_k = min(k, n) dpsi
    for x, y in zip(xs[1:], ys[1:]):
        for a, rho in OFF:
            cx, cy, r = ob[0] - a, ob[1] - rho, ob[2] + lim.h_min
            if abs(x - cx) < r:
                w = np.sqrt(r * r - (x - cx) ** 2)
                worst = min(worst, side * (y - cy) - w)
    return worst > 0.0, worst


def test_empty_field_passes_and_a_wall_blocks_where_it_stands():
    assert sweep([], OFF, 0.0, 30.0)["passable"]
    wall = [[10.0, y, 0.1] for y in np.arange(-6.0, 6.01, 0.2)]
    r = sweep(wall, OFF, 0.0, 30.0)
    assert not r["passable"] and 10.0 - 0.35 - 0.32 - 0.1 <= r["blocked_x"] <= 10.0 - 0.32 + 0.1


def test_single_obstacle_against_the_hardest_dodge():
    rng = np.random.default_rng(11)
    lim = PairLimits()
    dy = lim.dx * lim.omega_max * lim.dx / lim.speed
    seen = {True: 0, False: 0}
    for _ in range(60):
        ob = (rng.uniform(1.0, 7.0), rng.uniform(-0.4, 0.4), rng.uniform(0.0, 0.15))
        (up, wu), (down, wd) = _dodge_clears(ob, lim, 1.0), _dodge_clears(ob, lim, -1.0)
        if min(abs(wu), abs(wd)) < 2 * dy:
            continue
        got = sweep([list(ob)], OFF, 0.0, ob[0] + 3.0, 0.0, lim)["passable"]
        assert got == (up or down), (ob, wu, wd, got)
        seen[got] += 1
    assert seen[True] >= 5 and seen[False] >= 5  # both outcomes were checked


def test_a_planned_path_keeps_its_margin_and_the_limits():
    rng = np.random.default_rng(4)
    lim = PairLimits(half_width=1.2)
    dpsi = lim.omega_max * lim.dx / lim.speed
    for _ in range(3):
        ob = np.array([[rng.uniform(5.0, 40.0), rng.uniform(-0.7, 0.7), rng.uniform(0.0, 0.15)] for _ in range(8)])
        p = plan(ob, OFF, 0.0, 45.0, 0.0, lim)
        assert p is not None
        x, y, psi = p["x"], p["y"], p["psi"]
        assert np.all(np.abs(psi) <= lim.psi_max + 1e-12) and np.all(np.abs(np.diff(psi)) <= dpsi + 1e-12)
        assert np.allclose(np.diff(y), lim.dx * psi[:-1], atol=1e-9)  # y_{k+1} = y_k + dx psi_k
        assert np.all(np.abs(y) <= lim.half_width + p["dy"])
        for a, rho in OFF:  # every critical point, at every step, from every obstacle's edge
            d = np.hypot(x[:, None] + a - ob[None, :, 0], y[:, None] + rho - ob[None, :, 1]) - ob[None, :, 2]
            assert d.min() >= lim.h_min + p["margin"] - 1e-9, (a, rho, d.min())
