"""The generated virtual-constraint controller (issue 5): A_v, b_v = b0 + b1 F and
Gamma0 + Gamma1 F against a numeric recomputation (joint-space rows H0 and task-space rows H1 on
the feet heights), and outputs driven to zero in a domain."""
from __future__ import annotations

from math import comb

import numpy as np
import pytest
from oracle import random_state

from runtime.hzd import DomainParams, HZDController


def _bez_in(alpha, tau, d=0):
    """d-th tau-derivative of the Bezier polynomial on [0, 1]."""
    a = np.asarray(alpha, float)
    for _ in range(d):
        a = (a.shape[1] - 1) * (a[:, 1:] - a[:, :-1])
    M = a.shape[1] - 1
    return a @ np.array([comb(M, k) * tau ** k * (1 - tau) ** (M - k) for k in range(M + 1)])


def bez(alpha, tau, fade=0.05):
    """b(tau), continued before 0 by the second-order Taylor polynomial at 0 and after 1 by
    b'' = b''(1) max(0, 1 - s / w), s = tau - 1, integrated twice from b(1), b'(1), per row
    w = fade, or min(fade, |b'(1) / b''(1)|) for a row decelerating into tau = 1
    (codegen/control/virtual_constraints.py: bezier), written here piecewise: the cubic up to
    s = fade, then the line through its end with its end slope."""
    if 0.0 <= tau <= 1.0:
        return _bez_in(alpha, tau)
    if tau > 1.0:
        b1, d1, dd1 = (np.asarray(_bez_in(alpha, 1.0, k), float) for k in range(3))
        s = tau - 1.0
        # per row: a curve decelerating into tau = 1 fades within |b'(1) / b''(1)| (keeps half its speed)
        w = np.where(d1 * dd1 < 0, np.minimum(fade, np.abs(d1) / np.where(dd1 != 0, np.abs(dd1), 1.0)), fade)

        def cubic(s):
            return b1 + d1 * s + dd1 * (s * s / 2 - s ** 3 / (6 * w))

        return np.where(s <= w, cubic(np.minimum(s, w)), cubic(w) + (d1 + dd1 * w / 2) * (s - w))
    return _bez_in(alpha, 0.0) + _bez_in(alpha, 0.0, 1) * tau + 0.5 * _bez_in(alpha, 0.0, 2) * tau * tau


def theta_num(model, feet, q):
    P = model.frame_positions(q)
    c = np.mean([P[:2, model.frame_index(model.feet[f])] for f in feet], axis=0)
    return np.cos(q[3]) * (q[0] - c[0]) + np.sin(q[3]) * (q[1] - c[1])


def outputs_num(model, feet, p, q, dq, ddq, vel, h=1e-4):
    """y, dy, ddy (y1 row: dtheta - b_v; then y2 = H0 q - alpha b(tau)) along q(t) = q + dq t + ddq t^2 / 2,
    by central differences (independent of the generated virtual-constraint code)."""
    span = p.theta_limits[1] - p.theta_limits[0]

    def th(t):
        return theta_num(model, feet, q + dq * t + 0.5 * ddq * t * t)

    def y2(t):
        qq = q + dq * t + 0.5 * ddq * t * t
        zf = np.array([model.frame_position(model.feet[f], qq)[2] for f in model.feet])
        return p.H0 @ qq + p.H1 @ zf - bez(p.alpha, (th(t) - p.theta_limits[0]) / span)

    th0, thp, thm = th(0), th(h), th(-h)
    dth = (thp - thm) / (2 * h)
    ddth = (thp - 2 * th0 + thm) / h ** 2
    tau = (th0 - p.theta_limits[0]) / span

    def bv(t):
        return bez(p.alpha_v, (th(t) - p.theta_limits[0]) / span)[0]

    Y0, Yp, Ym = y2(0), y2(h), y2(-h)
    if not vel:
        return tau, Y0, (Yp - Ym) / (2 * h), (Yp - 2 * Y0 + Ym) / h ** 2
    y1 = dth - bv(0)
    dy1 = ddth - (bv(h) - bv(-h)) / (2 * h)
    return tau, np.concatenate([[y1], Y0]), (Yp - Ym) / (2 * h), np.concatenate([[dy1], (Yp - 2 * Y0 + Ym) / h ** 2])


def random_case(model, cset, rng, M):
    """A random state and random outputs (coordinate selections plus coupling) with A well
    conditioned there (random configurations and output sets can make A nearly singular)."""
    info = model.info["control"]["contact_sets"][cset]
    nh = info["holonomic_outputs"]
    for _ in range(500):
        q, dq = random_state(model, rng, speed=1.0)
        rows = rng.choice(np.arange(2, model.n), size=nh, replace=False)
        H0 = np.eye(model.n)[rows] + 0.2 * rng.normal(size=(nh, model.n))
        H1 = np.zeros((nh, len(model.feet)))  # one task-space row: a foot's height (plus a coupling)
        H1[rng.integers(nh), rng.integers(len(model.feet))] = 1.0
        H1 += 0.1 * rng.normal(size=H1.shape)
        p = DomainParams(cset, H0, 0.05 * rng.normal(size=(nh, M + 1)),
                         rng.normal(size=(1, M + 1)) if info["velocity_output"] else None,
                         rng.normal(size=(model.m, M + 1)), np.array([-0.1, 0.2]), np.array([400.0, 40.0, 20.0]), H1)
        A = HZDController(model, {"d": p}, saturate=False).evaluate("d", np.concatenate([q, dq]))["A"]
        if np.linalg.cond(A) < 3e3:
            return q, dq, p
    raise AssertionError("no well-conditioned random case found")


@pytest.mark.parametrize("which,cset", [("vision60", "FL_FR_HL_HR"), ("vision60", "FL_HR"), ("vision60", "FL_HL_HR"),
                                        ("human", "R")])
def test_generated_controller_matches_numeric_recomputation(which, cset, rng, dog, human):
    model = {"vision60": dog, "human": human}[which]
    M = model.info["control"]["bezier_degree"]
    feet = model.contact_sets[cset]
    vel = model.info["control"]["contact_sets"][cset]["velocity_output"]
    for trial in range(4):
        q, dq, p = random_case(model, cset, rng, M)
        ctl = HZDController(model, {"d": p}, saturate=False)
        out = ctl.evaluate("d", np.concatenate([q, dq]))
        F = rng.normal(scale=20.0, size=3)

        def ddy(u, FF):
            ddq, _ = model.dynamics(cset, q, dq, u, FF)
            return outputs_num(model, feet, p, q, dq, ddq, vel)

        tau, y, dy, base = ddy(np.zeros(model.m), np.zeros(3))
        A = np.column_stack([ddy(e, np.zeros(3))[3] - base for e in np.eye(model.m)])
        b1 = np.column_stack([ddy(np.zeros(model.m), e)[3] - base for e in np.eye(3)])
        scale = 1 + np.abs(A).max()
        assert out["tau"][0] == pytest.approx(tau, rel=1e-9, abs=1e-9)
        assert np.allclose(out["y"], y, rtol=1e-7, atol=1e-7)
        assert np.allclose(out["dy"], dy, rtol=1e-5, atol=1e-5 * scale)
        assert np.allclose(out["A"], A, rtol=1e-4, atol=1e-5 * scale)
        assert np.allclose(out["b0"], base, rtol=1e-4, atol=1e-4 * (1 + np.abs(base).max()))
        assert np.allclose(out["b1"], b1, rtol=1e-4, atol=1e-5 * scale)
        # Gamma recomputed from the numeric A, b and the paper's formula (+ null-space feed-forward)
        ell = p.gains[1] * dy + p.gains[0] * y[int(vel):]
        if vel:
            ell = np.concatenate([[p.gains[2] * y[0]], ell])
        u_ff = bez(p.alpha_u, tau)
        Ap = A.T @ np.linalg.inv(A @ A.T)
        gamma = u_ff - Ap @ (A @ u_ff + base + b1 @ F + ell)
        got = out["Gamma0"] + out["Gamma1"] @ F
        assert np.allclose(got, gamma, rtol=1e-3, atol=1e-4 * (1 + np.abs(gamma).max()))
        # and the controller's u is that Gamma
        assert np.allclose(ctl("d", np.concatenate([q, dq]), F), got, rtol=1e-12, atol=1e-9)


def standing_params(model, cset, q, rows):
    """Outputs held at the standing values (constant Bezier), phase rate 0, no feed-forward."""
    M = model.info["control"]["bezier_degree"]
    info = model.info["control"]["contact_sets"][cset]
    H0 = np.eye(model.n)[[model.coordinate_index(r) for r in rows]]
    assert H0.shape[0] == info["holonomic_outputs"]
    return DomainParams(cset, H0, np.tile((H0 @ q)[:, None], (1, M + 1)),
                        np.zeros((1, M + 1)) if info["velocity_output"] else None, np.zeros((model.m, M + 1)),
                        np.array([-0.2, 0.2]), np.array([400.0, 40.0, 20.0]))


@pytest.mark.parametrize("which", ["vision60", "human"])
def test_outputs_converge_exponentially_within_a_domain(which, dog, human):
    """Perturbed state, controller on (u = Gamma, F = 0): |y| decays like the PD design
    (double pole at -kd/2 = -20 1/s for y2) while the agent stays in the domain."""
    from runtime.controllers import PerAgent
    from runtime.hybrid import graph_from_sequence
    from runtime.plant import Plant
    from runtime.scenario import natural_stand
    from runtime.simulator import SimOptions, Simulator

    model = {"vision60": dog, "human": human}[which]
    if which == "vision60":
        cset, feet = "FL_FR_HL_HR", list(model.feet)
        q = natural_stand(model, 0.45)
        rows = ["z", "yaw", "pitch", "roll", "FL_roll"]
        T = 0.6
    else:
        cset, feet = "R", ["R"]
        q = natural_stand(model, None)
        rows = ["pitch", "roll", "R_knee", "L_hip_roll", "L_hip_pitch", "L_knee"]
        q[model.coordinate_index("L_hip_pitch")] = 0.3  # swing leg forward
        q[model.coordinate_index("L_knee")] = 0.4
        q[2] += -model.frame_position("R_foot", q)[2]
        T = 0.3
    p = standing_params(model, cset, q, rows)
    g = graph_from_sequence("a", [feet], list(model.feet), cycle=False)
    plant = Plant("a", model, g)
    dom = g.vertices[0]
    ctl = HZDController(model, {dom: p})
    sim = Simulator({"a": plant}, lambda t, d, x: ({"a": ctl(dom, x["a"])}, np.zeros(3)), SimOptions(progress=False))
    qp = q.copy()
    if which == "vision60":
        qp[model.coordinate_index("pitch")] += 0.04  # tilt the torso (projected: the feet stay down)
    else:
        qp[model.coordinate_index("L_hip_pitch")] += 0.1  # swing leg off its target
        qp[model.coordinate_index("L_knee")] -= 0.05
    dqp = np.zeros(model.n)
    dqp[model.coordinate_index("roll")] = 0.3
    x0 = np.concatenate([qp, dqp])
    fp, _ = plant.feet_kinematics(np.concatenate([q, np.zeros(model.n)]))
    x0 = plant.project(dom, x0, fp, free=np.arange(6, model.n))  # legs move, the torso keeps its tilt
    log = sim.run({"a": sim.initial_state("a", dom, x0)}, T)
    assert log.status == "ok", log.reason
    a = log.agents["a"]
    nv = int(model.info["control"]["contact_sets"][cset]["velocity_output"])
    Y = np.array([np.abs(ctl.evaluate(dom, x)["y"][nv:]).max() for x in a.x])
    assert Y[0] > 1e-2
    t = log.t
    for tk in (0.1, 0.2, T - 0.01):
        k = int(round(tk / 1e-3))
        bound = 3.0 * (1 + 20 * tk) * np.exp(-20 * tk) * Y[0]  # critically damped envelope, with margin
        assert Y[k] <= bound, (tk, Y[k], bound)
    assert Y[-1] < 2e-3 * Y[0] or which == "human"
    assert ctl.stats.saturated_ticks == 0
