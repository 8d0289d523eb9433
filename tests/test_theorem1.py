"""Theorem 1 on the matched pair (README "Theorem 1 on the matched pair").

Why the complex return map P^c of the leashed matched pair (dog trot, human_walk_matched_lift,
scenario leashed_matched_lift) has no exponentially stable fixed point, as physics:

    * kappa = 0 (F_b = 0 identically): a translation of the person alone (x and y) commutes with
      P^c, so DP^c has multipliers 1 along the relative translation and DP^c - I is singular: the
      implicit-function step of the paper's proof has no invertible Jacobian to start from.  And
      P^c moves the relative x by a fixed amount every stride (the two closed-loop gaits walk at
      slightly different speeds), so the unleashed augmented orbit is periodic only modulo that
      translation: the proof's fixed point x*_ul does not exist;
    * the person's lateral response to a steady sideways force at the hand is anti-compliant: a
      constant +1 N in +y makes it walk off towards -y, increasingly fast.  The leash's F_theta
      (a PD pulling the person back in line with the dog) therefore pushes it farther out, and the
      in-line leashed motion has a lateral multiplier above 1 (measured: 1.02-1.05 at kappa 0.1).

Tolerances: SYM_TOL = 1e-7 (commutation with the translation, in m, rad and their rates; the map's
events are located to 1e-10 s), DRIFT_MIN = 1 mm per stride (measured 4.2-4.3 mm), LATERAL_MIN = 5 cm
after 12 s (measured 15 cm against the force, 0 without it).
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO

SYM_TOL, DRIFT_MIN, LATERAL_MIN = 1e-7, 1e-3, 0.05
LIFT = "human_walk_matched_lift"
pytestmark = pytest.mark.skipif(not (REPO / "generated" / "gaits" / f"{LIFT}.json").exists(), reason=f"no {LIFT}")


@pytest.fixture(scope="module")
def unleashed_map():
    from runtime import poincare as pc

    rm, x0, rep = pc.complex_setup("leashed_matched_lift", 0.0, 8.0, lambda *a: None, True, None)
    return rm, x0


def shift_person(rm, x, dx, dy):
    xs = rm.split(x)
    p = rm.plants[rm.agent]
    h = xs[rm.agent].copy()
    h[p.model.coordinate_index("x")] += dx
    h[p.model.coordinate_index("y")] += dy
    xs[rm.agent] = h
    return rm.join(xs)


def test_kappa0_relative_translation_is_a_symmetry_of_the_complex_map(unleashed_map):
    rm, x0 = unleashed_map
    x1, T1 = rm(x0)
    for dx, dy in ((0.03, 0.0), (0.0, 0.02)):
        y1, T2 = rm(shift_person(rm, x0, dx, dy))
        assert T2 == pytest.approx(T1, abs=1e-9)
        expect = rm.reduce(shift_person(rm, x1, dx, dy), x1)
        assert np.max(np.abs(rm.reduce(y1, x1) - expect)) < SYM_TOL


def test_kappa0_the_unleashed_pair_drifts_apart(unleashed_map):
    from runtime import poincare as pc

    rm, x0 = unleashed_map
    x1, _ = rm(x0)
    x2, _ = rm(x1)
    p0, p1, p2 = (pc.pair_coordinates(rm, x) for x in (x0, x1, x2))
    d1, d2 = p1["relative_x"] - p0["relative_x"], p2["relative_x"] - p1["relative_x"]
    assert abs(d1) > DRIFT_MIN and abs(d2) > DRIFT_MIN
    assert d1 * d2 > 0 and d2 == pytest.approx(d1, rel=0.3)  # a steady drift, not a transient


def test_a_sideways_pull_makes_the_person_walk_the_other_way():
    from runtime.scenario import build, load_scenario

    ys = {}
    for Fy in (0.0, 1.0):
        sc = load_scenario("human")
        spec = sc.agents["human"]
        spec.gait, spec.perturb_q, spec.perturb_dq = LIFT, {}, {}
        b = build(sc)
        b.simulator.opt.progress = False
        b.simulator.controller.F = np.array([0.0, Fy, 0.0])  # on the hand (the leash point), held
        log = b.simulator.run(b.initial, 12.0)
        assert log.status == "ok", log.reason
        iy = b.plants["human"].model.coordinate_index("y")
        t = log.t
        m = (t > 10.8) & (t <= 12.0)  # the last stride
        ys[Fy] = float(log.agents["human"].x[m, iy].mean())
    assert abs(ys[0.0]) < 0.01
    assert ys[1.0] < -LATERAL_MIN  # against the force


@pytest.mark.slow
def test_the_leashed_in_line_motion_is_unstable_at_kappa_0_1():
    """kappa = 0.1, the person started 0.27 m closer than in the scenario (so that r sits at r_min,
    where the leashed balance of the matched pair is): Levenberg-Marquardt on P^c brings
    |P(x) - x| from 1.5e-2 to a few 1e-3 (measured 2026-12-22: 4.2e-3 after 5 steps, exact chart, and 1.8e-3
    (6.1e-3 in the state) once LM compared its trial points in the exact chart too;
    4.4e-3 in the stance chart; 4.7e-4 after 4 steps before the person's post-impact correction),
    and the Jacobian there (exact chart, the default) has a real multiplier above 1 whose
    eigenvector is the person's lateral offset from the dog's line (relative y and theta, nothing
    else to first order): 1.088 (the stance chart said 1.032, plus a dog-phase pair at 1.13 that the
    exact chart does not have: 0.825).  Independently, iterating P^c from that point (simulation
    only) makes the lateral offset grow monotonically (measured: 0.022 m after 10 strides, 0.199 m
    after 30)."""
    from runtime import poincare as pc

    rm, x0, _ = pc.complex_setup("leashed_matched_lift", 0.1, 20.0, lambda *a: None, True, None, start_gap=-0.27)
    x = pc.auto_grid_offset(rm, x0, log=lambda *a: None)
    res = pc.solve_lm(rm, x, steps=5, log=lambda *a: None)
    assert res["residual"] < 6e-3 and res["state_residual"] < 1e-2  # 1.8e-3 / 6.1e-3 since LM compares exact-chart residuals
    assert res["spectral_radius"] > 1.0
    reading = pc.physical_reading(rm, res["chart"], res["jacobian"])
    lateral = [p for p in reading if abs(p["multiplier"][1]) < 1e-9 and p["abs"] > 1.0
               and abs(p["d_observables"]["relative_y"]) > 10 * abs(p["d_observables"]["relative_x"])
               and abs(p["d_observables"]["theta"]) > 0.5]
    assert lateral, reading
    assert 1.005 < lateral[0]["abs"] < 1.15  # measured 1.088 (exact chart)
    # the instability, by simulation alone
    x, ref = res["x"], pc.pair_coordinates(rm, res["x"])["relative_y"]
    dy = []
    for _ in range(30):
        x1, _ = rm(x)
        x = rm.reduce(x1, x)
        dy.append(pc.pair_coordinates(rm, x)["relative_y"] - ref)
    dy = np.abs(dy)
    assert dy[-1] > 3 * dy[9] > 0  # (the continuous-phase variant of README: 9.1e-4 after 10 strides, 8.8e-3 after 31)
