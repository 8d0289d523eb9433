"""Physics of the hybrid simulator (issue 3, "Must show"): energy and momentum conservation,
impacts, contact drift, event times.  Independent checks use Pinocchio (tests/oracle.py)."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from conftest import REPO, oracle_for

from codegen.library.emit import generate_model
from codegen.model.spec import load_spec
from runtime.controllers import PerAgent
from runtime.hybrid import graph_from_sequence
from runtime.plant import Plant
from runtime.scenario import build, load_scenario
from runtime.simulator import SimOptions, Simulator


def free_flight(model, name, x0, duration, opts=None):
    g = graph_from_sequence(name, [[]], list(model.feet), cycle=False)
    sim = Simulator({name: Plant(name, model, g)}, None, opts or SimOptions(progress=False))
    return sim.run({name: sim.initial_state(name, g.vertices[0], x0)}, duration)


def tumbling_state(model, rng, z=10.0):
    q = np.zeros(model.n)
    q[2] = z
    q[3:6] = rng.uniform(-0.5, 0.5, 3)
    lo = np.where(np.isfinite(model.lower), model.lower, -1.0)[6:]
    hi = np.where(np.isfinite(model.upper), model.upper, 1.0)[6:]
    q[6:] = lo + (hi - lo) * rng.uniform(0.3, 0.7, model.n - 6)
    dq = rng.uniform(-2.0, 2.0, model.n)
    return np.concatenate([q, dq])


@pytest.mark.parametrize("which", ["vision60", "human"])
def test_energy_conserved_in_flight(which, rng, dog, human):
    """No contact, no input: T + V constant to <= 1e-7 relative over 1 s (RK4 at 1 ms)."""
    model = {"vision60": dog, "human": human}[which]
    x0 = tumbling_state(model, rng)
    log = free_flight(model, "a", x0, 1.0)
    assert log.status == "ok"
    a = log.agents["a"]
    E = np.array([sum(model.energy(q, dq)) for q, dq in zip(a.q, a.dq)])
    T0 = model.energy(a.q[0], a.dq[0])[0]
    assert T0 > 1.0  # really tumbling
    assert np.max(np.abs(E - E[0])) / abs(E[0]) <= 1e-7
    # ... and the energy is Pinocchio's (independent oracle), not just self-consistent
    ora = oracle_for(model)
    To, Vo = ora.energy(a.q[-1], a.dq[-1])
    assert To + Vo == pytest.approx(E[-1], rel=1e-12)


@pytest.fixture(scope="module")
def dog_zero_g(tmp_path_factory):
    """Vision 60 generated with gravity off (flight only), in a temporary folder."""
    d = tmp_path_factory.mktemp("g0")
    spec_text = (REPO / "codegen/robots/vision60.toml").read_text()
    spec_text = spec_text.replace('urdf = "../../urdf/vision60.urdf"', f'urdf = "{REPO / "urdf/vision60.urdf"}"\ngravity = 0.0')
    spec_text = spec_text[:spec_text.index("[gait]")].replace('name = "vision60"', 'name = "vision60_g0"')
    (d / "g0.toml").write_text(spec_text)
    out = d / "gen"
    generate_model(load_spec(d / "g0.toml"), out)
    spec = importlib.util.spec_from_file_location("g0_generated", out / "__init__.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.load("vision60_g0")


def test_momentum_conserved_without_gravity(dog_zero_g, rng):
    model = dog_zero_g
    assert model.info["gravity"] == 0.0 and list(model.contact_sets) == ["flight"]
    x0 = tumbling_state(model, rng, z=1.0)
    log = free_flight(model, "a", x0, 1.0)
    a = log.agents["a"]
    P = np.array([np.concatenate(model.momentum(q, dq)) for q, dq in zip(a.q, a.dq)])
    scale = np.max(np.abs(P[0]))
    assert scale > 1.0
    assert np.max(np.abs(P - P[0])) <= 1e-9 * scale
    E = np.array([sum(model.energy(q, dq)) for q, dq in zip(a.q, a.dq)])
    assert np.max(np.abs(E - E[0])) <= 1e-7 * abs(E[0])


@pytest.fixture(scope="module")
def drop_run():
    b = build(load_scenario("drop"))
    b.simulator.opt.progress = False
    return b, b.simulator.run(b.initial, 2.0)


def test_drop_touchdown(drop_run, dog):
    """Level drop from 3 cm: one simultaneous 4-foot touchdown at the analytic free-fall time;
    after the impact every foot is at rest (Pinocchio's Jacobians) and kinetic energy dropped."""
    b, log = drop_run
    assert log.status == "ok"
    ev = [e for e in log.events if e["kind"] == "touchdown"]
    assert len(ev) == 1 and sorted(ev[0]["feet"]) == ["FL", "FR", "HL", "HR"]
    assert abs(ev[0]["time"] - np.sqrt(2 * 0.03 / 9.81)) <= 1e-9  # RK4 is exact on a free fall
    ora = oracle_for(dog)
    n = dog.n
    for e in ev:
        xm, xp = np.array(e["x_minus"]), np.array(e["x_plus"])
        assert np.array_equal(xm[:n], xp[:n])  # q+ = q-
        J, _ = ora.stacked([dog.feet[f] for f in e["feet"]], xp[:n], xp[n:])
        assert np.max(np.abs(J @ xp[n:])) <= 1e-9
        Tm, _ = ora.energy(xm[:n], xm[n:])
        Tp, _ = ora.energy(xp[:n], xp[n:])
        assert Tp < Tm
        for f in e["feet"]:
            p, _, _, _ = ora.point(dog.feet[f], xp[:n])
            assert abs(p[2]) <= 1e-9


def test_event_time_matches_bisection(drop_run):
    """The located event equals a bisection on the same compiled step to <= 1e-9 s."""
    b, log = drop_run
    t_ev = log.events[0]["time"]
    dt = log.meta["control_period"]
    k = int(np.floor(t_ev / dt))
    a = log.agents["dog"]
    x = np.concatenate([a.q[k], a.dq[k]])
    p = b.plants["dog"]
    anchors = np.zeros((3, 4))
    lo, hi = 0.0, dt
    height = lambda h: min(p.step("0:flight", x, a.u[k], log.F[k], h, anchors).feet_p[2])
    assert height(lo) > 0 > height(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if height(mid) > 0 else (lo, mid)
    assert abs(k * dt + 0.5 * (lo + hi) - t_ev) <= 1e-9


def test_stance_drift_bounded_without_projection():
    """2 s on four feet: the contact constraints drift by <= 1e-6 m even with projection off,
    and the stance feet stay where they landed (checked with Pinocchio)."""
    b = build(load_scenario("drop"))
    b.simulator.opt.progress = False
    b.simulator.opt.project = False
    log = b.simulator.run(b.initial, 2.0)
    s = log.summary()
    assert s["status"] == "ok" and s["diagnostics"]["projections"]["dog"] == 0
    assert 0 < s["max_constraint_drift"] <= 1e-6
    dog = b.plants["dog"].model
    ora = oracle_for(dog)
    xp = np.array(log.events[0]["x_plus"])
    a = log.agents["dog"]
    for f in dog.feet.values():
        p0, _, _, _ = ora.point(f, xp[:dog.n])
        p1, _, _, _ = ora.point(f, a.q[-1])
        assert np.max(np.abs(p1 - p0)) <= 1e-6


def test_liftoff_force_guard(human):
    """Human in double support pushed sideways: the left foot's normal force reaches zero, the
    force guard fires (liftoff, identity reset) and is located like a bisection would."""
    feet = list(human.feet)
    g = graph_from_sequence("h", [["R", "L"], ["R"]], feet, cycle=False)
    plant = Plant("h", human, g)
    q = np.zeros(human.n)
    q[2] = 0.9275
    dq = np.zeros(human.n)
    dq[1] = -0.6  # to the right: the left foot unloads
    sim = Simulator({"h": plant}, PerAgent({"h": lambda d, x, F: np.zeros(6)}), SimOptions(progress=False))
    log = sim.run({"h": sim.initial_state("h", g.vertices[0], np.concatenate([q, dq]))}, 1.0)
    lift = [e for e in log.events if e["kind"] == "liftoff"]
    assert len(lift) == 1 and lift[0]["feet"] == ["L"]
    assert lift[0]["x_minus"] == lift[0]["x_plus"]  # identity reset
    t_ev = lift[0]["time"]
    k = int(np.floor(t_ev / 1e-3))
    a = log.agents["h"]
    x = np.concatenate([a.q[k], a.dq[k]])
    anchors = np.zeros((3, 2))
    anchors[:, 0] = human.frame_position("R_foot", a.q[0])
    anchors[:, 1] = human.frame_position("L_foot", a.q[0])
    fz = lambda h: plant.step("0:R_L", x, np.zeros(6), np.zeros(3), h, anchors).lam_end[5]
    lo, hi = 0.0, 1e-3
    assert fz(lo) > 0 >= fz(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fz(mid) > 0 else (lo, mid)
    assert abs(k * 1e-3 + 0.5 * (lo + hi) - t_ev) <= 1e-9


def test_human_touchdown_impact(human, rng):
    """A human falling onto its right foot with a random velocity: after the impact the foot is
    at rest and kinetic energy did not increase (Pinocchio's terms)."""
    ora = oracle_for(human)
    n = human.n
    for trial in range(3):
        q = np.zeros(n)
        q[6:] = rng.uniform(-0.2, 0.2, n - 6)
        q[8] = q[11] = 0.3
        q[2] = 0.05 - human.frame_position("R_foot", q)[2]
        dq = rng.uniform(-0.5, 0.5, n)
        dq[2] = -0.5
        g = graph_from_sequence("h", [[], ["R"]], list(human.feet), cycle=False)
        sim = Simulator({"h": Plant("h", human, g)}, None, SimOptions(progress=False))
        log = sim.run({"h": sim.initial_state("h", g.vertices[0], np.concatenate([q, dq]))}, 0.2)
        ev = [e for e in log.events if e["kind"] == "touchdown"]
        assert len(ev) == 1
        xm, xp = np.array(ev[0]["x_minus"]), np.array(ev[0]["x_plus"])
        _, _, J, _ = ora.point("R_foot", xp[:n])
        assert np.max(np.abs(J @ xp[n:])) <= 1e-9
        assert ora.energy(xp[:n], xp[n:])[0] <= ora.energy(xm[:n], xm[n:])[0] + 1e-12


def test_simultaneous_events_of_two_agents_take_one_complex_edge():
    """Dog and human dropped from the same height land at the same instant: one edge of the
    strong product in which both agents switch (eq. complex_impact: decoupled resets)."""
    from runtime.scenario import parse_scenario

    sc = parse_scenario({
        "duration": 0.3,
        "agents": {
            "dog": {"model": "vision60", "sequence": [[], ["FL", "FR", "HL", "HR"]], "pose": "stand",
                    "height": 0.45, "lift": 0.03, "controller": {"type": "joint_pd"}},
            "human": {"model": "human", "sequence": [[], ["R", "L"]], "pose": "stand", "lift": 0.03,
                      "controller": {"type": "joint_pd", "kp": 400, "kd": 20}},
        },
    }, "both")
    b = build(sc)
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, 0.3)
    assert log.status == "ok"
    td = [e for e in log.events if e["kind"] == "touchdown"]
    assert {e["agent"] for e in td} == {"dog", "human"} and len(td) == 2
    assert td[0]["complex_edge"] == td[1]["complex_edge"] == "(0:flight, 0:flight)->(1:FL_FR_HL_HR, 1:R_L)"
    assert abs(td[0]["time"] - td[1]["time"]) <= 1e-9
    assert log.summary()["complex_events"] == {td[0]["complex_edge"]: 1}
