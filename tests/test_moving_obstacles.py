"""Moving obstacles (issue 13 part 2): the obstacle track (runtime/obstacles.py) against finite
differences of itself, the time-varying ECBF rows along a trajectory (h and dh against central
differences of h with the obstacle moving; A z + b against ddh + (l + w) dh + l w h with ddh
from finite differences of dh along the plant's own motion under the held input, the obstacle
accelerating), the row prefilter (`reach`), and the `crossing` scenario end to end.

Tolerances:
    TOL_TRACK = 1e-6 m/s, m/s^2   v_o, a_o against central differences (1e-4 s) of the blended path
    TOL_FD    = 5e-4 m^2/s + 1e-3 |dh|   dh against central differences of h over the 1 ms log (the
                                          hips' jerk along the trot gives O(dt^2) errors of this size)
    TOL_DDH   = 1e-4 relative             A z + b against the second-order forward difference of dh over
                                          2 x 2e-5 s of the compiled RK4 flow (O(delta^2) of the hips' jerk)
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import run_scenario

from runtime.obstacles import MovingObstacle, ObstacleTrack
from runtime.scenario import build, load_scenario

PATH = [[0.0, 2.0, -1.0], [1.0, 2.5, -0.2], [2.0, 2.2, 0.6], [3.0, 3.0, 1.0]]  # corners at 1 s and 2 s


def test_blended_path_is_consistent_and_exact_between_corners():
    tr = ObstacleTrack([[1.0, 2.0, 0.1, 0.3, -0.2]], [MovingObstacle(PATH, 0.2, 0.5), MovingObstacle(PATH, 0.2, 0.0)])
    d = 1e-4
    for t in np.concatenate([np.linspace(-0.5, 3.6, 83), np.linspace(-0.49, 3.61, 83) + 0.003]):
        s0, sm, sp = tr.at(t).copy(), tr.at(t - d).copy(), tr.at(t + d).copy()
        assert np.allclose(s0[0, :2], [1.0 + 0.3 * t, 2.0 - 0.2 * t])  # constant velocity from (x, y) at t = 0
        assert np.allclose(s0[0, 3:7], [0.3, -0.2, 0.0, 0.0])
        if min(abs(t - c) for c in (-0.25, 0.25, 0.75, 1.25, 1.75, 2.25, 2.75, 3.25)) > 2 * d:  # a_o jumps at blend ends
            assert np.allclose((sp[1, :2] - sm[1, :2]) / (2 * d), s0[1, 3:5], atol=1e-6)  # v_o = dr_o/dt
            assert np.allclose((sp[1, 3:5] - sm[1, 3:5]) / (2 * d), s0[1, 5:7], atol=1e-6)  # a_o = dv_o/dt
        else:  # v_o is continuous across a blend end (only a_o jumps)
            assert np.allclose(sp[1, 3:5], sm[1, 3:5], atol=1e-3)
        far = min(abs(t - c) for c in (0.0, 1.0, 2.0, 3.0)) > 0.25
        if far:  # more than b / 2 from every waypoint time: exactly the polyline
            assert np.allclose(s0[1, :5], s0[2, :5], atol=1e-12)
    assert np.allclose(tr.at(10.0)[1, :2], PATH[-1][1:]) and np.allclose(tr.at(10.0)[1, 3:], 0.0)  # stops at the end
    assert np.allclose(tr.at(-3.0)[1, :2], PATH[0][1:])  # waits at the start
    a_mid = tr.at(1.0)[1, 5:7]  # mid-corner: (v_1 - v_0) / b
    assert np.allclose(a_mid, (np.array([-0.3, 0.8]) - np.array([0.5, 0.8])) / 0.5)


def _dog_run(duration=0.5):
    sc = load_scenario("dog")
    sc.duration = duration
    sc.agents["dog"].perturb_q, sc.agents["dog"].perturb_dq = {}, {}
    b = build(sc)
    b.simulator.opt.progress = False
    return b, b.simulator.run(b.initial, duration)


def test_time_varying_h_and_dh_against_finite_differences_along_a_trajectory():
    """A moving obstacle (a blended waypoint path, accelerating at its corners) near the trotting
    dog: h(q(t), t) of every hip from the generated rows with the obstacle where it is at t; dh
    against central differences of h -- the obstacle's motion is part of dh."""
    b, log = _dog_run(0.6)
    model = b.plants["dog"].model
    ecbf = model.function("ecbf_rows")
    tr = ObstacleTrack([], [MovingObstacle([[0.0, 0.9, -0.8], [0.3, 1.0, -0.3], [0.6, 0.8, 0.3]], 0.1, 0.2)])
    par = np.array([0.25, 5.0, 5.0])
    a = log.agents["dog"]
    H, DH, Hfix = [], [], []
    for k in range(len(log.t)):
        cs = b.plants["dog"].graph.domains[a.domains[a.domain[k]]].contact_set
        terms = model.function("affine_" + cs)(a.q[k], a.dq[k], np.zeros(model.m), np.zeros((model.m, 3)))
        ob = tr.at(float(log.t[k]))[0].copy()
        h, dh, _, _ = ecbf(terms[2], terms[3], terms[4], terms[5], ob, par)
        H.append(h)
        DH.append(dh)
        ob[3:] = 0.0  # the same position taken as fixed: dh misses the obstacle's motion
        Hfix.append(ecbf(terms[2], terms[3], terms[4], terms[5], ob, par)[1])
    H, DH, Hfix, t = np.array(H), np.array(DH), np.array(Hfix), log.t
    ev = np.array([e["time"] for e in log.events])
    ok = np.array([k for k in range(1, len(t) - 1) if not np.any((ev > t[k - 1]) & (ev < t[k + 1]))])
    fd = ((H[2:] - H[:-2]) / (t[2:] - t[:-2])[:, None])[ok - 1]
    err = np.max(np.abs(fd - DH[ok]))
    assert err < 5e-4 + 1e-3 * np.abs(DH).max(), err
    assert np.max(np.abs(fd - Hfix[ok])) > 20 * err  # the obstacle's velocity matters: without it dh is wrong
    assert np.ptp(H[:, 0]) > 0.3


def test_row_against_second_derivative_of_h_with_the_obstacle_accelerating():
    """At states along the trot, hold the input and advance the compiled RK4 flow by 2 x delta;
    ddh from the second-order forward difference of dh (the obstacle moving and accelerating on
    its path meanwhile) must satisfy A z + b = ddh + (l + w) dh + l w h with z the held input."""
    b, log = _dog_run(0.4)
    plant = b.plants["dog"]
    model = plant.model
    ecbf = model.function("ecbf_rows")
    tr = ObstacleTrack([], [MovingObstacle([[0.0, 1.0, -1.0], [0.2, 1.2, -0.4], [0.4, 0.9, 0.4]], 0.1, 0.15)])
    par = np.array([0.25, 4.0, 7.0])
    lam, om = par[1], par[2]
    a = log.agents["dog"]
    delta = 2e-5
    checked = 0
    for k in range(20, len(log.t) - 5, 23):
        dom = a.domains[a.domain[k]]
        cs = plant.graph.domains[dom].contact_set
        x = np.concatenate([a.q[k], a.dq[k]])
        u = a.u[k]
        t0 = float(log.t[k])
        fp, _ = plant.feet_kinematics(x)
        anchors = fp.copy()  # the stance feet where they are (the flow keeps them there)
        terms = model.function("affine_" + cs)(a.q[k], a.dq[k], np.zeros(model.m), np.zeros((model.m, 3)))
        ob = tr.at(t0)[0].copy()
        if not np.any(ob[5:7]):
            continue
        h, dh, A, bb = ecbf(terms[2], terms[3], terms[4], terms[5], ob, par)
        z = np.concatenate([u, np.zeros(3)])
        row = A @ z + bb
        dhs = [dh]
        xs = x.copy()
        for i in (1, 2):
            xs = plant.step(dom, xs, u, np.zeros(3), delta, anchors).x.copy()
            tt = model.function("affine_" + cs)(xs[:model.n], xs[model.n:], np.zeros(model.m), np.zeros((model.m, 3)))
            dhs.append(ecbf(tt[2], tt[3], tt[4], tt[5], tr.at(t0 + i * delta)[0].copy(), par)[1])
        ddh = (-3 * dhs[0] + 4 * dhs[1] - dhs[2]) / (2 * delta)
        ref = ddh + (lam + om) * dh + lam * om * h
        scale = np.abs(bb) + np.abs(A) @ np.abs(z) + 1.0
        assert np.all(np.abs(row - ref) <= 1e-4 * scale), (row, ref)
        d = terms[2] - ob[:2, None]  # 2 x P: hips - obstacle
        assert np.max(np.abs(2 * d.T @ ob[5:7])) > 100 * np.max(np.abs(row - ref))  # the obstacle's acceleration mattered
        checked += 1
    assert checked >= 5, checked


def test_rows_of_far_obstacles_are_left_out_without_changing_the_solution():
    """`reach` builds ECBF rows only for obstacles within 3 m of a critical point: the QP's
    solution at a state near an obstacle is the same with every row (reach = 0)."""
    sols = []
    for reach in (3.0, 0.0):
        sc = load_scenario("obstacles")
        sc.safety.reach = reach
        sc.safety.obstacles = [[0.9, 0.42, 0.05]] + [[x, (-1) ** i * 0.6, 0.1] for i, x in enumerate(range(6, 40, 2))]
        sc.safety.lam = sc.safety.omega = 40.0  # stiff rows: active at this distance
        b = build(sc)
        qp = b.safety
        x = {n: s.x for n, s in b.initial.items()}
        domains = {n: s.domain for n, s in b.initial.items()}
        us, F = qp(0.0, domains, x)
        sols.append((us["dog"].copy(), F.copy(), qp.stats["rows_max"], qp._active[0], qp._min_dist[0]))
    (u3, F3, rows3, act3, d3), (u0, F0, rows0, act0, d0) = sols
    assert rows0 > rows3 + 30  # 17 far obstacles x 4 hips left out
    assert act3 == act0
    assert np.allclose(u3, u0, atol=1e-6 * (1 + np.abs(u0).max())) and np.allclose(F3, F0, atol=1e-6)
    assert d3 == d0


def _run(tmp_path, scenario, extra=""):
    from runtime.log import SimulationLog

    s, out = run_scenario(tmp_path, scenario, extra)
    return s, SimulationLog.load(out)


def _independent_distances(summary, log):
    """Smallest hip-to-pedestrian-edge distance per tick recomputed from the log: hips from the
    generated frame positions, the pedestrian from the summary's track at each tick."""
    import generated

    from runtime.obstacles import track_from_summary

    tr = track_from_summary(summary["scenario"]["safety"])
    out = np.full(len(log.t), np.inf)
    for n, a in log.agents.items():
        model = generated.load(a.model)
        idx = [model.frame_index(c) for c in model.info["critical_points"]]
        fp = model.function("frame_positions", private=True)
        for k in range(0, len(log.t), 5):
            P = fp(a.q[k])[:2, idx]
            ob = tr.at(float(log.t[k]))
            out[k] = min(out[k], float(np.min(np.linalg.norm(P.T - ob[0, :2], axis=1)) - ob[0, 2]))
    return out


def _leash_clearance(summary, log):
    """Smallest distance from the pedestrian's centre to the hand-head segment, minus its radius."""
    import generated

    from runtime.obstacles import track_from_summary

    tr = track_from_summary(summary["scenario"]["safety"])
    dog, hum = generated.load("vision60"), generated.load("human")
    best = np.inf
    for k in range(0, len(log.t), 10):
        a = dog.frame_position(dog.info["leash"]["frame"], log.agents["dog"].q[k])[:2]
        c = hum.frame_position(hum.info["leash"]["frame"], log.agents["human"].q[k])[:2]
        o = tr.at(float(log.t[k]))[0]
        s = np.clip((o[:2] - c) @ (a - c) / ((a - c) @ (a - c)), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(c + s * (a - c) - o[:2]) - o[2]))
    return best


@pytest.fixture(scope="module")
def crossing(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("crossing"), "crossing")


def test_crossing_with_the_safety_layer(crossing):
    s, log = crossing
    assert s["status"] == "ok", s["reason"]
    S = s["safety"]
    assert S["violations"] == 0 and S["min_distance"] >= S["h_min"], S
    assert s["qp"]["fallback"]["baseline"] == 0
    # the summary's distances are at the pedestrian's current positions: recomputed independently
    d = _independent_distances(s, log)
    ok = np.isfinite(d)
    assert np.min(d[ok]) >= S["h_min"] and abs(np.min(d[ok]) - S["min_distance"]) < 0.01
    assert _leash_clearance(s, log) > 0.3  # it passes ahead of the dog, not through the leash
    psi = log.channels["safety/psi_ref"]
    assert np.min(psi) < -0.03  # the pair turned toward where the pedestrian came from (passes behind it)
    for agent in ("dog",):
        assert not [k for k in s["diagnostics"].get("negative_normal_force", {}) if k.startswith(agent)]


def test_crossing_without_the_qp_collides(tmp_path):
    s, log = _run(tmp_path, "crossing", "[safety]\nqp = false\n")
    S = s["safety"]
    assert S["violations"] > 0 and S["min_distance"] < 0.05, S  # a hip within 5 cm of the pedestrian (contact: < 0)
    d = _independent_distances(s, log)
    assert abs(np.min(d[np.isfinite(d)]) - S["min_distance"]) < 0.01


def test_animation_and_plots_read_moving_obstacles(crossing):
    """summary.json's `scenario.safety` (obstacles + moving) gives the animation's obstacles where
    they are at t; an older summary without `moving` reads as before."""
    from runtime.animate import obstacles

    s, log = crossing
    (ped,) = obstacles(s)
    assert ped.moves and ped.radius == 0.25 and ped.safety_radius == pytest.approx(0.5)
    assert ped.at(3.0) == pytest.approx((10.0, -4.8)) and ped.at(7.6) == pytest.approx((10.0, 0.0), abs=1e-9)
    old = {"scenario": {"safety": {"h_min": 0.25, "obstacles": [[6.0, 0.38], [7.0, -0.2, 0.1], [1.0, 0.0, 0.1, 0.5, 0.0]]}}}
    a, b, c = obstacles(old)
    assert (a.x, a.y, a.radius, a.moves) == (6.0, 0.38, 0.0, False) and (b.radius, b.moves) == (0.1, False)
    assert c.moves and c.at(2.0) == pytest.approx((2.0, 0.0))
