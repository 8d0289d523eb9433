"""What happens to the virtual constraints at a domain's ends (runtime/hzd.py, codegen/control/
virtual_constraints.py: bezier):

* the post-impact correction makes the outputs start at zero (y = dy = 0 at x+), vanishes at the
  domain's end with its derivatives, is zero on the orbit, composes with the heading shift, and is
  not made in domains shorter than its blend time;
* the continuation after tau = 1 (a late touchdown) is C2: no jump of the desired accelerations,
  hence of the torques, at the designed touchdown;
* the physics it is for: a pushed person's heel strikes no longer pull the stance foot off the
  ground (with the correction off they do), and the leashed pair's person slips no more.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import run_scenario
from test_hzd_controller import bez

from codegen.control.virtual_constraints import OVERDUE_FADE, bezier
from runtime.hzd import correction_profiles
from runtime.scenario import build, load_scenario


def _built(name: str):
    b = build(load_scenario(name))
    return b, b.controllers


def _pushed(x: np.ndarray, n: int, rng) -> np.ndarray:
    """The state with its joint velocities disturbed (the contacts' consistency is not needed for
    the outputs' algebra)."""
    x = x.copy()
    x[n + 6:] += rng.normal(scale=0.3, size=n - 6)
    x[6:n] += rng.normal(scale=0.02, size=n - 6)
    return x


def test_correction_zeroes_the_outputs_at_entry_and_vanishes_at_the_end(rng):
    b, ctl = _built("human")
    c = ctl["human"]
    n = c.model.n
    for k, dom in enumerate(c.gait.domain_names()):
        x = _pushed(c.gait.state(k), n, rng)  # just after the heel strike into domain k, disturbed
        before = c.evaluate(dom, x)
        assert np.abs(before["y"]).max() > 1e-3  # there is something to correct
        c.enter(dom, x, "touchdown")
        assert c.stats.corrections == k + 1
        after = c.evaluate(dom, x)
        assert np.abs(after["y"]).max() < 1e-12 and np.abs(after["dy"]).max() < 1e-10
        buf, a0, shift, corr = c._alpha[dom]
        M = a0.shape[1] - 1
        cshare = c.correction * float(before["dtau"][0])
        assert 0.0 < cshare < 1.0
        tail = M - int(np.ceil(M * cshare))
        assert tail >= 2 and np.all(corr[:, -tail:] == 0.0)  # b_c(1) = 0 with tail - 1 derivatives
        assert np.array_equal(buf, a0 + corr + shift[:, None])
        c.clear_corrections()
        assert np.array_equal(buf, a0 + shift[:, None])


def test_correction_profiles_start_at_one_and_zero_slope():
    for M, cshare in ((16, 0.41), (10, 0.3), (6, 0.9)):
        phi, psi = correction_profiles(M, cshare)
        B = np.array([[1.0, 0.0], [-M, M]])  # b(0) = a_0, b'(0) = M (a_1 - a_0)
        assert np.allclose(B @ phi[:2], [1.0, 0.0]) and np.allclose(B @ psi[:2], [0.0, 1.0])
        assert np.all(np.diff(phi) <= 1e-15) and phi[-1] == 0.0 and psi[-1] == 0.0


def test_correction_is_zero_on_the_orbit_and_skipped_in_short_domains():
    b, ctl = _built("human")
    c = ctl["human"]
    dom = b.initial["human"].domain
    x = c.gait.state(0)  # the orbit's post-impact state
    y0 = np.abs(c.evaluate(dom, x)["y"]).max()
    assert y0 < 1e-3
    c.enter(dom, x, "start")
    corr = c._alpha[dom][3]
    assert np.abs(corr).max() <= 10 * y0 + 1e-12  # the gait's own start: only its fit error to correct
    # the dog's trot domains (20-200 ms) are shorter than the 0.25 s blend: never corrected
    bd, cd = _built("dog")
    d = cd["dog"]
    std = bd.initial["dog"]
    buf = d._alpha[std.domain][0].copy()
    d.enter(std.domain, std.x, "start")
    assert d.stats.corrections == 0 and d.stats.correction_skipped == 1
    assert np.array_equal(d._alpha[std.domain][0], buf)


def test_heading_shift_composes_with_the_correction(rng):
    b, ctl = _built("dog")
    d = ctl["dog"]
    d.correction = 0.019  # shorter than the 20 ms domains: corrected
    st = b.initial["dog"]
    x = _pushed(st.x, d.model.n, rng)
    d.enter(st.domain, x, "start")
    assert d.stats.corrections == 1
    buf, a0, shift, corr = d._alpha[st.domain]
    d.set_heading(0.3)
    rows = d._yaw_rows[st.domain]
    assert np.allclose(buf[rows], a0[rows] + corr[rows] + 0.3, rtol=0, atol=1e-15)
    assert np.array_equal(buf, a0 + corr + shift[:, None])


def test_overdue_continuation_is_c2_and_matches_the_piecewise_formula(rng):
    M = 10
    a = ca.SX.sym("a", 3, M + 1)
    t = ca.SX.sym("t")
    b, db, ddb = bezier(a, t, M)
    f = ca.Function("f", [a, t], [b, db, ddb])
    alpha = rng.normal(size=(3, M + 1))
    w = OVERDUE_FADE
    for tau in (1.0 + 1e-3, 1.0 + 0.5 * w, 1.0 + 1.5 * w, 1.0 + 3 * w):  # (b'' has a kink at 1 + w)
        vb, vd, vdd = (np.array(v).ravel() for v in f(alpha, tau))
        assert np.allclose(vb, bez(alpha, tau), rtol=1e-12, atol=1e-12)
        h = 1e-6
        assert np.allclose(vd, (np.array(f(alpha, tau + h)[0]).ravel() - np.array(f(alpha, tau - h)[0]).ravel()) / (2 * h),
                           rtol=1e-6, atol=1e-6)
        assert np.allclose(vdd, (np.array(f(alpha, tau + h)[1]).ravel() - np.array(f(alpha, tau - h)[1]).ravel()) / (2 * h),
                           rtol=1e-5, atol=1e-5)
    # C2 across the designed touchdown: nothing jumps at tau = 1
    lo, hi = (np.array(f(alpha, 1.0 - 1e-9)), np.array(f(alpha, 1.0 + 1e-9)))
    assert np.allclose(lo, hi, rtol=1e-6, atol=1e-5)  # the tangent line (C1) jumped by b''(1) here


def test_a_pushed_persons_heel_strikes_keep_the_stance_foot_down(tmp_path):
    (tmp_path / "on").mkdir()
    (tmp_path / "off").mkdir()
    on = run_scenario(tmp_path / "on", "human")[0]
    off = run_scenario(tmp_path / "off", "human", "[agents.human.controller]\ncorrection = 0.0\n")[0]
    assert on["status"] == "ok" and off["status"] == "ok"
    assert not on["diagnostics"]["negative_normal_force"] and not on["diagnostics"]["slipping"]
    assert off["diagnostics"]["negative_normal_force"]  # what the correction removes: the PD's heel-strike transient
    c = on["diagnostics"]["controller"]["human"]
    assert c["corrections"] > 40 and c["correction_skipped"] == 0
