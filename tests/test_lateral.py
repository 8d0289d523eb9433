"""The stride-scale lateral action of the leash (runtime/lateral.py; `[leash] lateral_damping`,
`lateral_steer`): off by default and then the old run bit for bit, the damping term adds
s c_slow w to F_theta, the steering term turns the dog's yaw reference by g thbar, and the
touchdown samples ride in the complex return map's state (poincare.discrete_parts)."""
from __future__ import annotations

import numpy as np
import pytest

from runtime.lateral import Lateral
from runtime.poincare import discrete_parts
from runtime.scenario import ScenarioError, build, load_scenario


def _scenario(tmp_path, extra: str = ""):
    f = tmp_path / "s.toml"
    f.write_text('extends = "leashed_matched_lift"\nduration = 2.0\n[leash]\nfollow_gain = 0.005\n' + extra)
    return load_scenario(str(f))


def _lateral(ctrl):
    while ctrl is not None and not isinstance(ctrl, Lateral):
        ctrl = getattr(ctrl, "inner", None)
    return ctrl


def test_keys_zero_install_nothing_and_give_the_old_run_bit_for_bit(tmp_path):
    logs = []
    for extra in ("", "lateral_damping = 0.0\nlateral_steer = 0.0\n"):
        b = build(_scenario(tmp_path, extra))
        assert _lateral(b.simulator.controller) is None
        b.simulator.opt.progress = False
        logs.append(b.simulator.run(b.initial, 1.5))
    for n in ("dog", "human"):
        assert np.array_equal(logs[0].agents[n].x, logs[1].agents[n].x)
    assert np.array_equal(logs[0].F, logs[1].F)


def test_damping_adds_kappa_c_slow_w_to_F_theta(tmp_path):
    sc = _scenario(tmp_path, "lateral_damping = 40.0\nkappa_scale = 0.5\n")
    b = build(sc)
    lat = _lateral(b.simulator.controller).lateral
    L = lat.leash
    L.measure(b.initial["dog"].x, b.initial["human"].x)
    L.c[1], L.c[4] = 0.01, 0.0  # a small theta: F_b far from the saturation
    lat.set_state(np.array([0.0, 0.0, 0.0]))
    F0 = L.baseline().copy()
    Fp0 = L.F_polar.copy()
    lat.set_state(np.array([0.0, 0.0, 0.02]))  # w = 0.02 rad/s
    L.baseline()
    dF = L.F_polar[1] - Fp0[1]
    assert dF == pytest.approx(0.5 * 40.0 * 0.02, rel=2e-2)  # s c_slow w (the saturation: < 2 %)
    assert L.F_polar[0] == pytest.approx(Fp0[0], abs=1e-12)
    assert L.c[4] == 0.0  # the measured dtheta is left as measured (logged)
    lat.set_state(np.zeros(3))
    assert np.array_equal(L.baseline(), F0)


def test_steer_turns_the_dogs_yaw_reference_by_g_times_the_stride_mean_theta(tmp_path):
    b = build(_scenario(tmp_path, "lateral_steer = -0.5\n"))
    lat = _lateral(b.simulator.controller).lateral
    lat.set_state(np.array([0.01, 0.03, 0.0]))
    assert lat.head_law.psi_ref == pytest.approx(-0.5 * 0.02)
    assert lat._bias == 0.0  # no damping term


def test_the_samples_round_trip_through_the_return_maps_state(tmp_path):
    b = build(_scenario(tmp_path, "lateral_damping = 20.0\nlateral_steer = 0.3\n"))
    parts = {n: (obj, names) for n, obj, names in discrete_parts(b.simulator.controller)}
    obj, names = parts["lateral"]
    assert names == ["theta_prev", "theta_last", "w"]
    s = np.array([0.004, -0.002, 0.0015])
    obj.set_state(s, current_domain="x")
    assert np.array_equal(obj.state(), s)
    assert obj.head_law.psi_ref == pytest.approx(0.3 * 0.001)


def test_theta_is_sampled_at_every_touchdown_of_the_person(tmp_path):
    b = build(_scenario(tmp_path, "lateral_damping = 20.0\n"))
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, 2.0)
    lat = _lateral(b.simulator.controller).lateral
    tds = [e for e in log.events if e["agent"] == "human" and e["kind"] == "touchdown"]
    assert log.status == "ok" and lat.n == len(tds) >= 3
    te = tds[-1]["time"]
    k = int(np.searchsorted(log.t, te)) - 1  # the tick before the last touchdown
    th, dth = log.channels["leash/theta"][k].item(), log.channels["leash/dtheta"][k].item()
    # theta peaks at the touchdown (dtheta, +-0.3 rad/s of sway, flips sign at the impact): the sample is
    # the value at the event, not at the next tick
    assert lat.samples[1] == pytest.approx(th + dth * (te - log.t[k]), abs=1e-5)


def test_lateral_damping_needs_a_theta_damper(tmp_path):
    with pytest.raises(ScenarioError, match="c_theta"):
        build(_scenario(tmp_path, "lateral_damping = 20.0\nc_theta = 0.0\n"))


def test_the_follow_reflex_rides_in_the_map_with_its_held_force_rows_and_clock(tmp_path):
    """The harness-following reflex in the return map's state: delta and the horizontal force it
    holds.  set_state writes the shifted hip-roll rows (the section's domain entry reads them before
    the first control call) and puts the reflex's clock `age` s before the map's start, so that the
    first call advances delta over that time with the held force, as the continuous run's event
    sample at the section does (tests/test_complex_return_map.py: the map is then the run's stride)."""
    b = build(_scenario(tmp_path))
    ctrl = b.simulator.controller
    parts = {n: (obj, names) for n, obj, names in discrete_parts(ctrl)}
    obj, names = parts["follow"]
    assert names == ["delta", "F_x", "F_y"]
    f = obj.f
    obj.age = 4e-4
    obj.set_state(np.array([0.003, 1.5, -2.5]), current_domain="x")
    assert f.t == -4e-4 and np.array_equal(f.F, [1.5, -2.5, 0.0]) and np.array_equal(obj.state(), [0.003, 1.5, -2.5])
    for dom, i in f.rows:  # the rows carry the shift before any control call
        buf, a0, shift, corr = f.hzd._alpha[dom]
        assert shift[i] == 0.003
    x = {n: s.x for n, s in b.initial.items()}
    domains = {n: s.domain for n, s in b.initial.items()}
    while not hasattr(ctrl, "follow"):
        ctrl = ctrl.inner
    yaw = x[f.agent][3]
    F_lat = 1.5 * -np.sin(yaw) + -2.5 * np.cos(yaw)
    us, F = ctrl(0.0, domains, x)
    assert f.delta == pytest.approx(0.003 + (4e-4 / f.tau) * (-f.gain * F_lat - 0.003), rel=1e-12)
    assert np.array_equal(f.F, F)  # then the force of this tick is held