"""The passability sweep and the planner of obstacle fields (runtime/passable.py), re-checked
independently: a single obstacle is passable iff the hardest dodge to one side (turn at the
largest rate, then hold the largest heading: it maximises |y| at every x) clears it, computed
here in closed form on the sweep's steps; a planned path keeps every critical point h_min + its
margin from every obstacle's edge (distances computed here from the path and the offsets) and
keeps the heading and rate limits.  Cases within two y cells (1.7 mm) of the boundary are left
out: the sweep starts from the grid cell nearest y0."""
from __future__ import annotations

import numpy as np

from runtime.passable import PairLimits, PersonLag, person_offsets, plan, sweep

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


def test_person_offsets_are_the_filter_of_the_dogs_path():
    """person_offsets against scipy's lsim of w^2 / (s^2 + 2 z w s + w^2) on the same piecewise-linear
    input, read at the time the person passes each x (leash / speed after the dog)."""
    from scipy.signal import TransferFunction, lsim

    lag = PersonLag(w=0.4, z=0.3, leash=1.8)
    x = np.arange(0.0, 40.0, 0.2)
    y = 0.4 * np.sin(x / 6.0) + 0.1 * (x > 12.0)
    e = person_offsets(x, y, lag, 1.2)
    t = np.arange(0.0, 80.0, 0.2 / 1.2 / 8)  # a finer grid: lsim's own interpolation of the input
    yd = np.interp(t * 1.2, x, y)
    yh = lsim(TransferFunction([lag.w ** 2], [1.0, 2 * lag.z * lag.w, lag.w ** 2]), yd - y[0], t)[1] + y[0]
    want = np.interp(x / 1.2 + lag.leash / 1.2, t, yh) - y
    assert np.max(np.abs(e - want)) < 2e-3, np.max(np.abs(e - want))
    assert np.max(np.abs(e)) > 0.1  # (the person does lag: the check is not of zeros)


def test_sweep_with_a_constant_lag_is_the_sweep_of_moved_points():
    rng = np.random.default_rng(5)
    lim = PairLimits(half_width=1.2)
    person = np.array([False] * 4 + [True] * 2)
    seen = set()
    for _ in range(40):
        ob = [[rng.uniform(3.0, 15.0), rng.uniform(-0.5, 0.5), rng.uniform(0.0, 0.15)] for _ in range(4)]
        e = rng.uniform(-0.3, 0.3)
        moved = OFF.copy()
        moved[person, 1] += e
        a = sweep(ob, OFF, 0.0, 20.0, 0.0, lim, [], lag=(person, np.full(100, e)))
        b = sweep(ob, moved, 0.0, 20.0, 0.0, lim, [])
        assert a["passable"] == b["passable"] and a["blocked_x"] == b["blocked_x"]
        if a["y_range"] is not None:  # (the grids' ends differ: the lag widens the first one's)
            assert np.allclose(a["y_range"], b["y_range"], atol=3 * lim.dx * lim.omega_max * lim.dx / lim.speed)
        seen.add(a["passable"])
    assert seen == {True, False}


def _kept_with_lsim(p: dict, ob: np.ndarray, off: np.ndarray, person: np.ndarray, lim: PairLimits,
                    lag: PersonLag) -> float:
    """What the path p keeps beyond h_min and each point's margin (the offsets' third column), the
    person's points where scipy's lsim of the lag filter puts them (independent of the planner's
    integration), the dog's on the path."""
    from scipy.signal import TransferFunction, lsim

    t = np.arange(0.0, 120.0, 0.02)
    yd = np.interp(t * lim.speed, p["x"], p["y"])
    yh = lsim(TransferFunction([lag.w ** 2], [1.0, 2 * lag.z * lag.w, lag.w ** 2]), yd, t)[1]
    y_person = np.interp(p["x"] / lim.speed + lag.leash / lim.speed, t, yh)
    worst = np.inf
    for (a, rho, extra), is_p in zip(off, person):
        py = (y_person if is_p else p["y"]) + rho
        d = np.hypot(p["x"][:, None] + a - ob[None, :, 0], py[:, None] - ob[None, :, 1]) - ob[None, :, 2]
        worst = min(worst, d.min() - lim.h_min - extra)
    return worst


def test_a_lag_plan_keeps_the_person_where_the_filter_puts_it_clear():
    """The plan for a lagging person: re-checked with the person's points at lsim's prediction
    (independent of the planner's integration) and the dog's at the path; it keeps what it
    reports, and on these fields more than the plan for the person in the dog's track keeps with
    the same prediction."""
    lag = PersonLag()
    person = np.array([False] * 4 + [True] * 2)
    off = np.column_stack([OFF, np.r_[np.full(4, 0.1), np.full(2, 0.12)]])
    lim = PairLimits(half_width=1.5, dx=0.2, straight=3.0)

    def kept(p, ob):
        return _kept_with_lsim(p, ob, off, person, lim, lag)

    better = 0
    for seed in (5, 6):  # fields where the in-track plan's person comes within its margin (found by search)
        rng = np.random.default_rng(seed)
        ob = np.array([[rng.uniform(5.0, 50.0), rng.uniform(-0.7, 0.7), rng.uniform(0.0, 0.15)] for _ in range(10)])
        p = plan(ob, off, 0.0, 55.0, 0.0, lim, person=person, lag=lag)
        q = plan(ob, off, 0.0, 55.0, 0.0, lim)
        assert p is not None and "person_offset" in p
        assert kept(p, ob) >= p["predicted_margin"] - 5e-3, (kept(p, ob), p["predicted_margin"])
        better += kept(p, ob) > kept(q, ob) + 0.02
    assert better == 2


def test_refined_plan_is_the_lag_models_and_keeps_more():
    """runtime/plan_refine.py: its lag matrix is person_offsets for any path (1e-12); on fields where
    the sweep's lag plan keeps little, the refined path keeps its heading and rate limits, its
    start, the half-width and its reported margin for every point (re-checked here with lsim's
    person, independent of both), and at least what the sweep's plan keeps with the same check; its
    margin is a plan margin no larger than the largest it found."""
    from runtime.plan_refine import lag_matrix, refine

    lag = PersonLag()
    person = np.array([False] * 4 + [True] * 2)
    off = np.column_stack([OFF, np.r_[np.full(4, 0.1), np.full(2, 0.12)]])
    lim = PairLimits(half_width=1.5, dx=0.2, straight=3.0)
    rng = np.random.default_rng(0)
    x = 0.2 * np.arange(150)
    for _ in range(3):
        y = np.cumsum(rng.normal(scale=0.02, size=150))
        assert np.abs(lag_matrix(150, 0.2, lag, 1.2) @ y - y - person_offsets(x, y, lag, 1.2)).max() < 1e-12

    def kept(p, ob):
        return _kept_with_lsim(p, ob, off, person, lim, lag)

    refined = 0
    for seed in (5, 6, 7, 8):
        rng = np.random.default_rng(seed)
        ob = np.array([[rng.uniform(5.0, 50.0), rng.uniform(-0.7, 0.7), rng.uniform(0.0, 0.15)] for _ in range(10)])
        p = plan(ob, off, 0.0, 55.0, 0.0, lim, person=person, lag=lag)
        if p is None:  # impassable
            continue
        r = refine(ob, off, person, p, lim, lag)
        if r["refined_from"] is None:
            assert r["y"] is p["y"]
            continue
        refined += 1
        psi = np.diff(r["y"]) / lim.dx
        rate = lim.omega_max * lim.dx / lim.speed
        assert np.abs(psi).max() <= lim.psi_max + 1e-6 and np.abs(np.diff(np.r_[0.0, psi])).max() <= rate + 1e-6
        assert abs(r["y"][0] - p["y"][0]) < 1e-9 and np.abs(r["y"] - r["y"][0]).max() <= lim.half_width + 1e-6
        assert np.all(psi[r["x"][:-1] < lim.straight] == 0.0) or np.abs(psi[r["x"][:-1] < lim.straight]).max() < 1e-6
        assert kept(r, ob) >= r["predicted_margin"] - 5e-3 and r["predicted_margin"] >= r["margin"] - 5e-3
        assert r["predicted_margin"] > r["refined_from"] and kept(r, ob) >= kept(p, ob) - 5e-3, (kept(r, ob), kept(p, ob))
        assert r["margin"] <= r["best_margin"] + 1e-9
    assert refined >= 2


def test_a_shorter_straight_start_only_where_the_field_needs_it():
    """refine's straight-start ladder (`straights`, [safety.heading] plan_straight_min): on fields
    whose plan keeps less than `target` with the 3 m straight start, the path may turn earlier; it
    then keeps psi = 0 over the shorter start it reports, the heading and rate limits, and what it
    reports for every point (lsim's person, independent of the planner), and it is the longest start
    of the ladder with that margin (a longer one, tried alone, keeps less; below target, a shorter
    one keeps no more); a field that reaches
    `target` with the full start gets the same path as without the ladder."""
    from runtime.plan_refine import refine, straight_ladder

    assert straight_ladder(3.0, 2.0) == (2.5, 2.0) and straight_ladder(3.0, 2.2) == (2.5, 2.2)
    assert straight_ladder(3.0, None) == () and straight_ladder(3.0, 3.0) == ()
    lag = PersonLag()
    person = np.array([False] * 4 + [True] * 2)
    off = np.column_stack([OFF, np.r_[np.full(4, 0.1), np.full(2, 0.12)]])
    lim = PairLimits(half_width=1.5, dx=0.2, straight=3.0)
    rate = lim.omega_max * lim.dx / lim.speed

    def field(seed):
        rng = np.random.default_rng(seed)
        ob = np.array([[rng.uniform(6.0, 30.0), rng.uniform(-0.7, 0.7), rng.uniform(0.0, 0.15)] for _ in range(8)])
        return ob, plan(ob, off, 0.0, 35.0, 0.0, lim, person=person, lag=lag)

    def margin(r, p):  # the plan margin a refine result keeps (the sweep's when it did not refine)
        return r["margin"] if r["refined_from"] is not None else p["margin"]

    shortened = set()
    for seed in (3, 16, 27):  # fields (found by search) where the 3 m straight start binds
        ob, p = field(seed)
        full = refine(ob, off, person, p, lim, lag)
        r = refine(ob, off, person, p, lim, lag, straights=(2.5, 2.0), target=0.1)
        assert r["refined_from"] is not None and r["straight"] < lim.straight
        shortened.add(r["straight"])
        assert r["margin"] > margin(full, p) + 0.04, (r["margin"], margin(full, p))
        psi = np.diff(r["y"]) / lim.dx
        assert np.abs(psi[r["x"][:-1] < r["straight"] - 1e-9]).max(initial=0.0) < 1e-6
        assert np.abs(psi).max() <= lim.psi_max + 1e-6 and np.abs(np.diff(np.r_[0.0, psi])).max() <= rate + 1e-6
        assert _kept_with_lsim(r, ob, off, person, lim, lag) >= r["predicted_margin"] - 5e-3
        longer = tuple(v for v in (2.5,) if v > r["straight"])
        if longer:  # the longer start of the ladder alone keeps less
            q = refine(ob, off, person, p, lim, lag, straights=longer, target=0.1)
            assert margin(q, p) < r["margin"]
        if r["margin"] < 0.1 and r["straight"] > 2.0:  # below target: the shortest start keeps no more
            q = refine(ob, off, person, p, lim, lag, straights=(2.0,), target=0.1)
            assert margin(q, p) <= r["margin"]
    assert shortened == {2.0, 2.5}
    for seed in (28, 34):  # fields whose plan reaches target with the full start
        ob, p = field(seed)
        a = refine(ob, off, person, p, lim, lag)
        b = refine(ob, off, person, p, lim, lag, straights=(2.5, 2.0), target=0.1)
        assert a["margin"] >= 0.1 and b["straight"] == lim.straight and np.array_equal(a["y"], b["y"])
