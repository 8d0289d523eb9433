"""The trot under model mismatch (issue 13: every campaign run whose dog plant was >= 6 % lighter
than its model tripped within 2 s).

* the cause: past the designed touchdown (tau > 1) the desired curve of the front foot of the
  two-leg domains turned back up (a soft landing: dz/dtau < 0 small, d2z/dtau2 > 0 large), so a
  front foot late by a fraction of a millimetre hovered while the hind foot landed first.  The
  continuation now never reverses a motion: a row decelerating into tau = 1 keeps at least half
  its speed in its own direction (codegen/control/virtual_constraints.py: bezier);
* the plant's inertia scale is estimated online from the states and the commands
  (runtime/mass_estimate.py) and the law u = s_hat Gamma0 + Gamma1 F is exact for a uniform
  scale: the estimate converges to the plant's scale, and a 10 % lighter or heavier dog trots
  with its stance feet neither pulling nor slipping, which it does not without the estimate;
* the estimate is bitwise the same on the fast and the reference path.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from codegen.control.virtual_constraints import OVERDUE_FADE, bezier
from runtime import variations as V
from runtime.gait import elevate, load_gait
from runtime.scenario import ScenarioError, build, load_scenario, parse_scenario


def _continuation(M: int):
    a = ca.SX.sym("a", 1, M + 1)
    t = ca.SX.sym("t")
    return ca.Function("b", [a, t], list(bezier(a, t, M)))


def test_the_continuation_keeps_every_stored_curve_moving_the_way_it_arrives():
    """Every row of the stored trot and walks (joint coordinates and feet heights): after tau = 1
    the slope keeps the sign of b'(1) and at least half of it (it was reversed for the trot's
    landing front feet in its two-leg domains)."""
    taus = 1.0 + np.linspace(1e-4, 0.3, 60)
    reversed_before = 0
    for name in ("vision60_trot", "human_walk"):
        g = load_gait(name)
        for d in g.domains:
            rows = [d.alpha_q] + ([d.alpha_feet_z] if d.alpha_feet_z is not None else [])
            f = _continuation(d.alpha_q.shape[1] - 1)
            for a in np.vstack(rows):
                a = a[None, :]
                d1 = float(f(a, 1.0)[1])
                dd1 = float(f(a, 1.0)[2])
                if abs(d1) < 1e-9:
                    continue
                slopes = np.array([float(f(a, t)[1]) for t in taus])
                assert np.all(slopes * np.sign(d1) >= 0.5 * abs(d1) - 1e-12), (name, d.name)
                # the old rule (b'' fading over OVERDUE_FADE for every row) reversed this curve?
                if d1 * (d1 + dd1 * OVERDUE_FADE / 2) < 0:
                    reversed_before += 1
    assert reversed_before == 2  # the front landing foot of the trot's domains 2 and 6 (the cause)


def test_the_landing_front_foot_keeps_descending_after_its_designed_touchdown():
    g = load_gait("vision60_trot")
    d = g.domains[2]  # FL_HR: FR lands at tau = 1 (then HL, 20 ms later)
    a = elevate(d.alpha_feet_z[1][None, :], 10)  # FR
    f = _continuation(10)
    z = [float(f(a, t)[0]) for t in (1.0, 1.02, 1.05, 1.15)]
    assert abs(z[0]) < 1e-9 and z[1] < z[0] and z[2] < z[1] and z[3] < z[2]


def _dog(scale: float, estimate: float, duration: float, fast: bool = True):
    """The `dog` trot from its gait start without the scenario's yaw offset and push, the plant's
    every link mass and inertia times `scale`."""
    sc = load_scenario("dog")
    sc.duration = duration
    a = sc.agents["dog"]
    a.perturb_q, a.perturb_dq = {}, {}
    a.controller.mass_estimate = estimate
    b = build(sc)
    b.simulator.opt.progress = False
    b.simulator.opt.fast = fast
    V.install(b, {"mass": {"dog": scale}})
    return b, b.simulator.run(b.initial, duration)


@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_a_dog_10_percent_off_its_model_trots_with_its_feet_down_when_it_estimates_its_mass(scale):
    b, log = _dog(scale, 0.1, 4.0)
    assert log.status == "ok", log.reason
    d = log.diagnostics
    assert d["negative_normal_force"] == {} and d["slipping"] == {} and d["penetration"] == {}
    s_hat = log.channels["mass_scale/dog"].ravel()
    assert abs(s_hat[50] - scale) < 2e-3 and np.max(np.abs(s_hat[50:] - scale)) < 2e-3
    assert abs(b.controllers["dog"].mass_scale - scale) < 2e-3
    x = log.agents["dog"].q[:, 0]
    assert 4.0 * 1.1 < x[-1] - x[0] < 4.0 * 1.3  # it walks at about its 1.2 m/s


def test_without_the_estimate_the_lighter_dog_pulls_its_feet_or_trips():
    _, log = _dog(0.9, 0.0, 4.0)
    d = log.diagnostics
    assert log.status != "ok" or d["negative_normal_force"] or d["slipping"]


def test_the_nominal_dog_estimates_its_own_mass():
    b, log = _dog(1.0, 0.1, 1.0)
    s_hat = log.channels["mass_scale/dog"].ravel()
    assert log.status == "ok" and np.max(np.abs(s_hat - 1.0)) < 1e-3


def test_the_estimate_is_the_same_on_the_fast_and_the_reference_path():
    logs = [_dog(0.92, 0.1, 0.6, fast=f)[1] for f in (True, False)]
    a, c = logs
    assert len(a.t) == len(c.t)
    for n in a.agents:
        assert np.array_equal(a.agents[n].x, c.agents[n].x) and np.array_equal(a.agents[n].u, c.agents[n].u)
    assert np.array_equal(a.channels["mass_scale/dog"], c.channels["mass_scale/dog"])


def test_the_mass_estimate_key_is_checked():
    data = {"agents": {"dog": {"model": "vision60", "gait": "vision60_trot", "pose": "gait",
                               "controller": {"type": "hzd", "mass_estimate": -1.0}}}}
    with pytest.raises(ScenarioError, match="mass_estimate"):
        parse_scenario(data, "bad")


def test_a_return_map_carries_the_estimate():
    """The estimate is controller state (runtime/poincare.py: discrete_parts): set back to what it
    was, the law's s_hat is the same, and a later run continues from it."""
    from runtime.poincare import discrete_parts

    b, log = _dog(0.93, 0.1, 0.3)
    parts = {n: (obj, names) for n, obj, names in discrete_parts(b.simulator.controller)}
    obj, names = parts["mass"]
    assert names == ["mass_scale[dog]", "log_mass_weight[dog]"]
    st = obj.state()
    assert abs(st[0] - 0.93) < 1e-3 and st[1] > 0
    obj.set_state(np.array([1.05, st[1]]))
    assert b.controllers["dog"].mass_scale == 1.05
    obj.set_state(st)
    assert b.controllers["dog"].mass_scale == st[0] and np.allclose(obj.state(), st, rtol=1e-12)
