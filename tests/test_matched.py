"""The matched gait pair of issue 9 (README "Theorem 1", "The matched gait pair"): the human gait
human_walk_matched walks at the dog's speed with the dog's common period, so that one human
stride is three trot strides in length and in time.  Its constraints are re-checked
independently by tests/test_gaits.py (parametrised over every stored gait file); here:

    * the design numbers of the pair (speed, period, N^d L^d = N^h L^h), recomputed with
      Pinocchio from the stored nodes, and the transversal release of the trailing foot;
    * the unleashed person's closed loop (stored output design) has a fixed point with
      spectral radius < 1 modulo x, y, yaw, on a sample grid whose events are away from sample
      instants (`--grid auto`), and finite differences with steps 1e-5 and 1e-6 agree there;
    * the scenario `leashed_matched` builds with the matched gait and its output design and runs
      its first 2 s with status ok.  (Measured, not asserted: the pair falls at t = 2.4 s, and
      even from an unperturbed start at t = 4.2 s; README.)

Tolerances: TOL_DESIGN = 1e-9 (design numbers), TOL_FIXED = 1e-8 (|P(x) - x| in the state),
RHO_MAX = 0.8 (measured in the exact chart, the default: 0.638 without the post-impact correction;
0.526 in the stance chart; with the correction 1.090, README "Controllers and stability"), FD_REL = 1e-2 (column agreement of the finite-difference
Jacobians, relative to max(1, |column|)).
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import REPO

TOL_DESIGN, TOL_FIXED, RHO_MAX, FD_REL = 1e-9, 1e-8, 0.8, 1e-2
GAITS = REPO / "generated" / "gaits"
NAME = "human_walk_matched"
LIFT = "human_walk_matched_lift"  # the same pair with a transversal release of the trailing foot (>= 0.3 m/s)
LIFTOFF_MIN = {NAME: 0.1, LIFT: 0.3}  # impact_liftoff_speed_min of each variant (codegen/gaits/__main__.py)

pytestmark = pytest.mark.skipif(not (GAITS / f"{NAME}.json").exists(), reason=f"no {NAME}")
matched_gaits = pytest.mark.parametrize("name", [NAME, pytest.param(LIFT, marks=pytest.mark.skipif(
    not (GAITS / f"{LIFT}.json").exists(), reason=f"no {LIFT}"))])


@matched_gaits
def test_the_pair_matches_in_speed_period_and_stride(name):
    from test_gaits import Gait

    NAME = name
    h = Gait(GAITS / f"{NAME}.json")
    d = Gait(GAITS / "vision60_trot.json")
    # speed and stride from the nodes (base x over one period), not from the stored summary
    L = {}
    for g in (h, d):
        L[g.data["name"]] = g.domains[-1]["q"][-1, 0] - g.domains[0]["q"][0, 0]
    c = h.data["gait"]["common_period"]
    assert (c["N_dog"], c["N_human"]) == (3, 1)
    assert c["N_human"] * h.period == pytest.approx(c["N_dog"] * d.period, abs=TOL_DESIGN)   # Assumption 2
    assert c["N_human"] * L[NAME] == pytest.approx(c["N_dog"] * L["vision60_trot"], abs=1e-6)  # strides: 1.44 m
    assert L[NAME] / h.period == pytest.approx(L["vision60_trot"] / d.period, abs=1e-6)     # speeds: 1.2 m/s
    # the step from the feet (Pinocchio): touchdown foot ahead of the stance foot by half a stride
    x = h.domains[0]
    swing = [f for f in h.foot_order if f not in x["contact"]][0]
    step = h.foot(swing, x["q"][-1], x["dq"][-1])[0][0] - h.foot(x["contact"][0], x["q"][0], x["dq"][0])[0][0]
    assert step == pytest.approx(0.72, abs=1e-6)


@matched_gaits
def test_the_trailing_foot_leaves_the_ground_transversally(name):
    """At each heel strike the foot that leaves moves up at >= impact_liftoff_speed_min (0.1 m/s;
    0.3 m/s for the _lift variant) just after the impact (recomputed: dq+ of the next domain,
    Pinocchio's foot Jacobian)."""
    from test_gaits import Gait

    h = Gait(GAITS / f"{name}.json")
    vmin = h.data["collocation"]["impact_liftoff_speed_min"]
    assert vmin == pytest.approx(LIFTOFF_MIN[name])
    for i, x in enumerate(h.domains):
        qp, dqp = h.next_state(i)
        for f in x["next"]["removed"]:
            _, J, _ = h.foot(f, qp, dqp)
            assert (J @ dqp)[2] >= vmin - 1e-6, f"transition {i}: {f} leaves at {(J @ dqp)[2]:.3g} m/s"


@matched_gaits
def test_unleashed_matched_person_has_a_stable_fixed_point(name):
    from runtime.poincare import SectionChart, analyse, jacobian, setup

    NAME = name
    rm, gait = setup("human", NAME)
    assert rm.controller.design == f"{NAME}.json"  # the stored output design
    if NAME == "human_walk_matched":
        # its trailing foot leaves at 0.1 m/s (0.6 mm up 5 ms after the heel strike): with the
        # post-impact correction (runtime/hzd.py) the map is not smooth there (|P(x) - x| stalls at
        # 1.6e-3 in the state); the _lift variant (0.3 m/s) converges with it (README "Theorem 1")
        rm.controller.correction = 0.0
    res = analyse(rm, gait.state(0), log=lambda *a: None, grid="auto")
    assert res.state_residual < TOL_FIXED, f"|P(x) - x| = {res.state_residual:.2g}"
    assert res.invariant_directions == ["x", "y", "yaw"]
    assert res.spectral_radius < RHO_MAX, f"spectral radius {res.spectral_radius:.3f}"
    assert res.event_margin > 5e-5  # every event of the stride >= 50 us from a sample instant
    assert res.period == pytest.approx(1.2, abs=5e-3)  # closed loop: 1.1990 s (matched), 1.1970 s (_lift)
    ch = SectionChart(rm, res.fixed_point)
    D5 = jacobian(rm, ch, np.zeros(ch.dim), 1e-5)[1]
    D6 = jacobian(rm, ch, np.zeros(ch.dim), 1e-6)[1]
    scale = np.maximum(1.0, np.abs(D6).max(axis=0))
    assert np.all(np.abs(D5 - D6).max(axis=0) <= FD_REL * scale), "P is not smooth at the fixed point"
    stored = json.loads((REPO / "generated" / "controllers" / f"{NAME}.json").read_text())
    assert stored["gait"] == NAME and stored["rho"] < 1.0


def test_leashed_matched_scenario_runs():
    from runtime.scenario import build, load_scenario

    sc = load_scenario("leashed_matched")
    assert sc.agents["human"].gait == NAME
    b = build(sc)
    b.simulator.opt.progress = False
    assert b.controllers["human"].design == f"{NAME}.json"
    sync = b.simulator.controller.sync
    assert sync is not None and sync.s0 == pytest.approx(1.0, abs=1e-9)  # matched strides: no nominal rescaling
    log = b.simulator.run(b.initial, 2.0)
    assert log.status == "ok", log.reason
    assert np.isfinite(log.F).all() and np.linalg.norm(log.F, axis=1).max() <= 20.0 + 1e-9  # F_max


def _pushed_walk(gait: str, push: dict, duration: float):
    """The `human` scenario with this gait (its stored output design) and this push."""
    from runtime.scenario import build, load_scenario

    sc = load_scenario("human")
    sc.agents["human"].gait, sc.agents["human"].perturb_dq = gait, dict(push)
    b = build(sc)
    b.simulator.opt.progress = False
    return b.simulator.run(b.initial, duration)


@pytest.mark.skipif(not (GAITS / f"{LIFT}.json").exists(), reason=f"no {LIFT}")
def test_the_lift_variant_walks_on_after_the_push_that_fells_the_matched_person():
    """The human scenario's push (0.05 m/s sideways, 0.05 rad/s in yaw) and its mirror: the
    _lift person (trailing foot released at >= 0.3 m/s, push-tested design) walks 12 s; the
    matched person (released at 0.1 m/s) scuffs its trailing foot and stops (measured 4.27 s)."""
    from runtime.output_design import ROBUST_PUSHES

    for push in ROBUST_PUSHES:
        log = _pushed_walk(LIFT, push, 12.0)
        assert log.status == "ok", (push, log.reason)
    log = _pushed_walk(NAME, ROBUST_PUSHES[0], 12.0)
    assert log.status != "ok" and "into the ground" in log.reason
    stored = json.loads((REPO / "generated" / "controllers" / f"{LIFT}.json").read_text())
    chosen = [t for t in stored["robustness"]["tested"] if t["pass"]]
    assert len(chosen) == 1 and stored["rho"] < 1.0 and stored["fixed_point_residual"] < 1e-6
    assert all(t["rho"] <= chosen[0]["rho"] for t in stored["robustness"]["tested"])  # smaller rho ones failed


@pytest.mark.slow
@pytest.mark.skipif(not (GAITS / f"{LIFT}.json").exists(), reason=f"no {LIFT}")
def test_leashed_lift_pair_locks_three_to_one_at_a_tenth_of_the_gains():
    """README "Theorem 1" (measured 40 s: drift +1e-4 per human stride, the dog's phase at the last 8
    sections within 0.4938-0.4941): the leashed _lift pair with the gains x 0.1 and the stride
    synchronisation walks 3 trot strides per human stride with a locked relative phase."""
    from runtime.poincare import complex_setup

    _, _, rep = complex_setup("leashed_matched_lift", 0.1, 40.0, log=lambda *a: None)
    assert abs(rep["relative_phase_drift_per_human_stride"]) < 1e-3
    assert np.ptp(rep["dog_phase_at_section_last"]) < 5e-3
    assert rep["dog_strides_per_human_stride"] == pytest.approx(3.0, abs=0.01)
