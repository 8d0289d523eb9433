"""Routes and the heading layer (issue 13 parts 2 and 3): the route's geometry (runtime/route.py),
the collision-cone derivative of the heading CBF in the obstacle's relative-velocity frame
against finite differences, and the heading layer alone on the planar kinematics it is designed
for (a unicycle at the dog's speed with the person on the in-track point behind): it follows a
route's 90 deg turn within psi_max of the route's heading, and passes a crossing pedestrian that
the same unicycle without rows walks into.

Tolerances: geometry 1e-9 m (exact constructions) and 1e-3 m (the 2 cm sampling of the arcs);
dl/dt against central differences of l over 1e-5 s: 1e-6 m/s.
"""
from __future__ import annotations

import numpy as np
import pytest

from runtime.heading import HeadingParams, TrackHeadingCBF, _cross
from runtime.obstacles import MovingObstacle, ObstacleTrack
from runtime.route import Route, RouteError


def test_route_geometry():
    R = 8.0
    r = Route([[0, 0], [20, 0], [20, 20], [40, 20]], R)
    # two quarter arcs: each corner replaces 2 R of legs by pi R / 2 of arc
    assert abs(r.length - (60 - 4 * R + np.pi * R)) < 1e-3
    assert np.max(np.abs(np.diff(r.psi))) < 0.01  # the heading is continuous
    assert abs(r.psi[-1]) < 1e-12 and abs(np.max(r.psi) - np.pi / 2) < 1e-12  # left, then right again
    assert set(np.round(np.unique(r.kappa) * R, 9)) == {-1.0, 0.0, 1.0}
    mid = r.points[np.argmin(np.abs(r.s - (20 - R + np.pi * R / 4)))]  # middle of the first arc
    assert np.linalg.norm(mid - np.array([20 - R, R])) == pytest.approx(R, abs=1e-3)
    s, psi, kappa, e = r.project(np.array([5.0, 0.4]))
    assert s == pytest.approx(5.0, abs=1e-9) and psi == 0.0 and kappa == 0.0 and e == pytest.approx(0.4)
    s, psi, kappa, e = r.project(np.array([20.0 - R, R]) + (R + 0.3) * np.array([np.cos(-np.pi / 4), np.sin(-np.pi / 4)]))
    assert psi == pytest.approx(np.pi / 4, abs=0.01) and kappa == pytest.approx(1 / R) and e == pytest.approx(-0.3, abs=1e-3)
    s, psi, kappa, e = r.project(np.array([50.0, 20.5]))  # beyond the end: the last leg continues
    assert s == pytest.approx(r.length + 10.0, abs=1e-3) and e == pytest.approx(0.5, abs=1e-9)
    with pytest.raises(RouteError, match="leg 1 .* too short for turns of radius 12"):
        Route([[0, 0], [20, 0], [20, 20], [40, 20]], 12.0)


def test_collision_cone_rate_against_finite_differences():
    """l = w^ x d with w = v e - v_o, d = r_o - P: dl/dt = c1 omega + c0 (the derivation in
    runtime/heading.py, with dw/dt = v omega e_perp - a_o and, for the person's point
    P = p - L e, dd/dt = -w + L omega e_perp) against central differences along the motion."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        p0, psi0 = rng.normal(size=2), rng.normal()
        v, om, L = rng.uniform(0.5, 1.5), rng.normal(scale=0.3), rng.choice([0.0, 1.7])
        r0, v0, a0 = p0 + rng.normal(scale=3.0, size=2), rng.normal(size=2), rng.normal(size=2)

        def l_at(t):
            psi = psi0 + om * t
            e = np.array([np.cos(psi), np.sin(psi)])
            p = p0 + v * t * np.array([np.cos(psi0), np.sin(psi0)]) if om == 0 else \
                p0 + v / om * np.array([np.sin(psi) - np.sin(psi0), np.cos(psi0) - np.cos(psi)])
            P = p - L * e
            ro, vo = r0 + v0 * t + 0.5 * a0 * t * t, v0 + a0 * t
            w = v * e - vo
            return float(_cross(w / np.linalg.norm(w), ro - P))

        e = np.array([np.cos(psi0), np.sin(psi0)])
        ep = np.array([-e[1], e[0]])
        ob = np.array([[*r0, 0.0, *v0, *a0]])
        H = TrackHeadingCBF(HeadingParams(k=1.0, lookahead=1e6, a_min=1e6), ob, 0.0, 0.0, 0.0)
        c, b = H._rows(p0 if L == 0 else p0 - L * e, e, ep, np.array([50.0]), v, None if L == 0 else L, ob, 1.0)[:2]
        l0 = l_at(0.0)
        h = l0 ** 2 - 50.0 ** 2
        # rows: 2 l c1 omega >= -k |w| / a h - 2 l c0, i.e. c = 2 l c1, b = -k |w| / a h - 2 l c0
        w = v * e - v0
        a = float((r0 - (p0 - L * e)) @ w / np.linalg.norm(w))
        c1 = c[0] / (2 * l0)
        c0 = -(b[0] + H.p.k * np.linalg.norm(w) / max(a, H.p.a_min) * h) / (2 * l0)
        fd = (l_at(1e-5) - l_at(-1e-5)) / 2e-5
        assert abs(c1 * om + c0 - fd) < 1e-6 * (1 + abs(fd)), (c1 * om + c0, fd)


def _unicycle(H: TrackHeadingCBF, track: ObstacleTrack, T: float, v: float = 1.2, dt: float = 0.01, lag: float = 1.75,
              p0=(0.0, 0.0)):
    """The planar kinematics the heading layer is designed on: the dog at speed v along psi_ref,
    the person following its path `lag` metres behind; (t, dog xy, person xy, psi, psi_route)."""
    p = np.array(p0, float)
    hist = [p.copy()]
    out = []
    for k in range(int(T / dt)):
        t = k * dt
        back = np.cumsum(np.r_[0.0, np.linalg.norm(np.diff(np.array(hist[::-1]), axis=0), axis=1)])
        j = int(np.searchsorted(back, lag))
        person = hist[::-1][min(j, len(hist) - 1)] if back[-1] >= lag else p - np.array([lag, 0.0])
        psi = H(t, p, v * np.array([np.cos(H.psi), np.sin(H.psi)]), person, track.at(t))
        out.append((t, p.copy(), np.array(person, float), psi, H.psi_route))
        p = p + v * dt * np.array([np.cos(psi), np.sin(psi)])
        hist.append(p.copy())
    return out


def test_heading_layer_follows_a_route_turn_within_its_bounds():
    R = 12.0
    par = HeadingParams(route=[[0.0, 0.0], [20.0, 0.0], [20.0, 30.0]], turn_radius=R, psi_max=0.1, omega_max=0.1)
    H = TrackHeadingCBF(par, np.zeros((0, 7)), 0.25, 0.15, 0.1, rows=False)
    out = _unicycle(H, ObstacleTrack([]), 45.0)
    psi = np.array([o[3] for o in out])
    psi_r = np.array([o[4] for o in out])
    assert np.all(np.abs(psi - psi_r) <= par.psi_max + 1e-9)  # |psi_ref - psi_route| <= psi_max
    assert np.all(np.abs(np.diff(psi)) / 0.01 <= 1.2 / R + par.omega_max + 1e-9)  # rate around v kappa
    route = Route(par.route, R)
    e = np.array([route.project(o[1])[3] for o in out])
    assert np.max(np.abs(e)) < 0.05  # the turn's rate is fed forward: the dog stays on the route
    assert abs(psi[-1] - np.pi / 2) < 0.01 and out[-1][1][0] == pytest.approx(20.0, abs=0.05)


def test_heading_layer_steers_behind_a_crossing_pedestrian():
    """A pedestrian from the right at 1.2 m/s whose path the unguarded dog base would pass 0.28 m
    from (inside every clearance): with the relative-velocity cone and the default bounds
    (psi_max = omega_max = 0.1) the layer turns right, toward where the pedestrian comes from, to
    its bound and gains 0.29 m of miss distance.  It cannot reach the rows' full clearance R
    (the rows conflict with the bounds; counted): crossing traffic needs ~0.45 rad of heading
    change to be passed by steering alone (measured with this function), which the leashed person
    does not follow -- in the pair the time-varying torque-level ECBF rows do the rest
    (tests/test_moving_obstacles.py: crossing)."""
    ped = ObstacleTrack([], [MovingObstacle([[0.0, 6.0, -5.6], [10.0, 6.0, 6.4]], 0.25, 0.5)])
    hips = np.array([[0.32, 0.16], [0.32, -0.16], [-0.32, 0.16], [-0.32, -0.16]])
    res = {}
    for rows in (False, True):
        H = TrackHeadingCBF(HeadingParams(), ped.at(0.0), 0.25, hips, 0.1, rows=rows)
        out = _unicycle(H, ped, 10.0)
        d_dog = min(np.linalg.norm(o[1] - ped.at(o[0])[0, :2]) for o in out)
        d_person = min(np.linalg.norm(o[2] - ped.at(o[0])[0, :2]) for o in out)
        res[rows] = (d_dog, d_person, min(o[3] for o in out), H.conflicts)
    assert res[False][0] < 0.3 and res[False][3] == 0, res
    d_dog, d_person, psi_min, conflicts = res[True]
    assert d_dog > res[False][0] + 0.25, res
    assert psi_min == pytest.approx(-HeadingParams().psi_max, abs=1e-3) and conflicts > 0
    assert d_person > res[False][1]  # the person's point, 1.75 m behind, is not put in the way


def test_route_bend_and_the_bent_collision_cone_rate_against_finite_differences():
    """On a route, the miss distance from the route's bend ahead, l_b = l - b(s, a)
    (runtime/heading.py, "On a curved route"): b against the arc's exact geometry, and
    dl_b/dt = c1 omega + c0 from the rows against central differences along a unicycle that
    turns at its own rate omega near the route (s(t) from Route.project).  Tolerance: the route
    is sampled every 2 cm, so b and its derivatives are piecewise linear; 2e-3 m/s."""
    R = 40.0
    route = Route([[0.0, 0.0], [60.0, 0.0], [60.0, 60.0]], R)
    x0 = 60.0 - R  # the arc starts here
    for a in (2.0, 5.0, 8.0):  # from the arc's start: b = R (1 - cos(a / R)) exactly
        b, b_a, b_s = route.bend(x0, np.array([a]))
        assert b[0] == pytest.approx(R * (1 - np.cos(a / R)), abs=2e-4)
        assert b_a[0] == pytest.approx(np.sin(a / R), abs=1e-3)
    assert np.all(route.bend(5.0, np.array([0.0, 3.0, 10.0]))[0] == 0.0)  # on the straight, before the arc
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(30):
        s0 = rng.uniform(x0 - 6.0, x0 + 20.0)
        P0 = route.point(np.array([s0]))[0]
        psi_r0 = float(np.interp(s0, route.s, route.psi))
        n0 = np.array([-np.sin(psi_r0), np.cos(psi_r0)])
        p0 = P0 + rng.uniform(-0.3, 0.3) * n0
        psi0 = psi_r0 + rng.uniform(-0.08, 0.08)
        v, om = rng.uniform(0.8, 1.4), rng.uniform(-0.1, 0.1) + 1.2 / R * rng.choice([0.0, 1.0])
        a_ob = rng.uniform(2.0, 8.0)
        r_o = route.point(np.array([s0 + a_ob]))[0] + rng.uniform(-1.2, 1.2) * n0
        ob = np.array([[*r_o, 0.0, 0.0, 0.0, 0.0, 0.0]])
        par = HeadingParams(k=1.0, lookahead=1e6, a_min=1e6, route=[[0.0, 0.0], [60.0, 0.0], [60.0, 60.0]], turn_radius=R)
        H = TrackHeadingCBF(par, ob, 0.0, 0.0, 0.0)

        def state(t):
            psi = psi0 + om * t
            p = p0 + v / om * np.array([np.sin(psi) - np.sin(psi0), np.cos(psi0) - np.cos(psi)]) if om != 0 else \
                p0 + v * t * np.array([np.cos(psi0), np.sin(psi0)])
            return p, psi

        def l_b(t):
            p, psi = state(t)
            e = np.array([np.cos(psi), np.sin(psi)])
            d = r_o - p
            s = H.route.project(p)[0]
            return float(_cross(e, d)) - float(H.route.bend(s, np.array([d @ e]))[0][0])

        s_r, psi_r, kappa, lat = H.route.project(p0)
        e = np.array([np.cos(psi0), np.sin(psi0)])
        ep = np.array([-e[1], e[0]])
        ds = v * np.cos(psi0 - psi_r) / (1.0 - kappa * lat)
        c, b = H._rows(p0, e, ep, np.array([50.0]), v, None, ob, 1.0, ahead=(s_r, ds))[:2]
        lb0 = l_b(0.0)
        if abs(lb0) < 1e-2:
            continue
        h = lb0 ** 2 - 50.0 ** 2
        a = float((r_o - p0) @ e)
        c1 = c[0] / (2 * lb0)
        c0 = -(b[0] + H.p.k * v / max(a, H.p.a_min) * h) / (2 * lb0)
        fd = (l_b(2e-3) - l_b(-2e-3)) / 4e-3
        assert abs(c1 * om + c0 - fd) < 2e-3, (c1 * om + c0, fd)
        checked += 1
    assert checked >= 25
