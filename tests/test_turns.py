"""Sharp turns (issue 13 part 3): the person's harness following (runtime/follow.py) shifts exactly
the swing hip-roll references, with the sign that steps into the pull; and the `corner`
scenario end to end: a 90 deg turn along a corridor of posts at 1.2 m/s with 0 violations."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from runtime.follow import HarnessFollow
from runtime.scenario import build, load_scenario


def test_harness_following_shifts_only_the_swing_hip_roll_references():
    b = build(load_scenario("leashed"))
    hzd = b.controllers["human"]
    before = {d: fn.inputs[fn.input_names.index("alpha")].copy() for d, fn in hzd._fn.items()}
    f = HarnessFollow(hzd, "human", gain=0.002, tau=0.3)
    assert len(f.rows) == 2  # one swing hip-roll row per single-support domain
    x = b.initial["human"].x.copy()
    x[3] = 0.3  # the person's heading
    f.F[...] = 5.0 * np.array([-np.sin(0.3), np.cos(0.3), 0.0])  # a pull of 5 N to the person's left
    f(0.0, x)
    for k in range(1, 3001):  # 3 s = 10 tau: delta -> -g F_lat, the first-order lag sampled at 1 ms
        f(k * 1e-3, x)
    assert f.delta == pytest.approx(-0.002 * 5.0 * (1 - (1 - 1e-3 / 0.3) ** 3000), rel=1e-9)
    assert f.delta < -0.0099  # a left pull: the swing foot placed to the right
    for d, fn in hzd._fn.items():
        now = fn.inputs[fn.input_names.index("alpha")]
        changed = np.flatnonzero(np.any(np.abs(now - before[d]) > 0, axis=1))
        (row,) = changed
        stance = hzd.model.contact_sets[hzd.params[d].contact_set]
        swing = [leg for leg in ("R", "L") if leg not in stance][0]
        assert hzd.params[d].H0[row, hzd.model.coordinates.index(f"{swing}_hip_roll")] == 1.0
        assert np.allclose(now[row] - before[d][row], f.delta)
    # the swing foot moves the way delta says: +x hip-roll axes, a positive roll moves the foot left (+y)
    q = b.initial["human"].x[:hzd.model.n].copy()
    for leg in ("R", "L"):
        q2 = q.copy()
        q2[hzd.model.coordinates.index(f"{leg}_hip_roll")] += 0.01
        dy = hzd.model.frame_position(hzd.model.feet[leg], q2)[1] - hzd.model.frame_position(hzd.model.feet[leg], q)[1]
        assert dy > 0.005


@pytest.fixture(scope="module")
def corner(tmp_path_factory):
    out = tmp_path_factory.mktemp("corner") / "run"
    r = subprocess.run([sys.executable, "-m", "runtime.simulate", "--scenario", "corner", "--out", str(out), "--quiet",
                        "--no-animate"], cwd=REPO, capture_output=True, text=True, timeout=1800)
    assert r.returncode in (0, 1), r.stderr
    from runtime.log import SimulationLog

    return json.loads((out / "summary.json").read_text()), SimulationLog.load(out)


def test_corner_turns_90_deg_without_a_violation(corner):
    s, log = corner
    assert s["status"] == "ok", s["reason"]
    S = s["safety"]
    assert S["violations"] == 0 and S["min_distance"] >= S["h_min"], S
    w = s["walk_last_5s"]
    for agent in ("dog", "human"):
        assert abs(w[agent]["direction_deg"] - 90.0) < 3.0 and abs(w[agent]["speed"] - 1.2) < 0.03, w[agent]
    from runtime.route import Route

    hp = s["scenario"]["safety"]["heading"]
    route = Route(hp["route"], hp["turn_radius"])
    lat = np.array([route.project(q[:2])[3] for q in log.agents["dog"].q[::50]])
    assert np.max(np.abs(lat)) < 0.1  # the dog stays on the route (the walls are 1 m either side)
    psi, psi_r = np.ravel(log.channels["safety/psi_ref"]), np.ravel(log.channels["safety/psi_route"])
    assert np.max(np.abs(psi - psi_r)) <= s["scenario"]["safety"]["heading"]["psi_max"] + 1e-9
    diag = s["diagnostics"]
    assert not [k for k in diag.get("negative_normal_force", {}) if k.startswith("dog:")], diag
    # stated in the README: in the turn the person's stance foot pulls on the ground for a few ms right
    # after some of its touchdowns (a post-impact transient of its own controller) or at the very end of
    # some stances, never mid-step
    lam = log.agents["human"].lam[:, 2::3]
    pulls = np.flatnonzero(np.nan_to_num(lam, nan=1.0).min(axis=1) < -1.0)
    events = np.array([e["time"] for e in log.events if e["agent"] == "human"])
    since = np.array([log.t[k] - events[events <= log.t[k]].max() for k in pulls])
    until = np.array([events[events > log.t[k]].min() - log.t[k] if np.any(events > log.t[k]) else 1.0 for k in pulls])
    assert np.all((since < 0.02) | (until < 0.1)), np.column_stack([since, until])[(since >= 0.02) & (until >= 0.1)]
    assert len(pulls) < 0.01 * len(log.t)


def test_corner_every_row_on_the_fast_path_equals_the_reach_prefilter_on_the_reference_path():
    """`corner` builds every post's rows (reach = 0) and so runs on the fast path; `reach = 3`
    (rows only for the posts within 3 m, the reference path only) gives the same bits: the far
    posts' rows are never active, and the exact QP's optimum is its active set's KKT point."""
    from test_fast_path import _run

    from runtime.safety import SafetyQP

    assert load_scenario("corner").safety.reach == 0.0  # the shipped scenario: every row

    def reach_3(sc):
        sc.safety.reach = 3.0

    br, lr = _run("corner", 2.0, False, reach_3)
    bf, lf = _run("corner", 2.0, True)
    assert isinstance(br.safety, SafetyQP) and not br.safety.fast and bf.safety.fast
    assert lr.status == lf.status == "ok"
    for n in ("dog", "human"):
        assert np.array_equal(lr.agents[n].x, lf.agents[n].x) and np.array_equal(lr.agents[n].u, lf.agents[n].u), n
    assert np.array_equal(lr.F, lf.F)
    assert [(e["time"], e["edge"]) for e in lr.events] == [(e["time"], e["edge"]) for e in lf.events]
    sr, sf = br.safety.summary(), bf.safety.summary()
    assert sr["ticks_with_active_row"] == sf["ticks_with_active_row"] > 0  # the QP acted in the window
    assert sr["rows_max"] + 100 * 4 < sf["rows_max"]  # reach left out the rows of ~100 far posts
    assert br.safety.closest == bf.safety.closest
