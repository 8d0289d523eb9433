"""`python -m runtime.simulate`: outputs, summary keys, and clear errors for bad scenarios."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from runtime.log import SimulationLog
from runtime.plant import MissingModel
from runtime.scenario import ScenarioError, build, load_scenario, parse_scenario


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "runtime.simulate", *args], capture_output=True, text=True, cwd=REPO)


def test_drop_writes_log_summary_plot(tmp_path):
    res = run_cli("--scenario", "drop", "--duration", "0.5", "--out", str(tmp_path), "--quiet")
    assert res.returncode == 0, res.stderr
    for f in ("log.npz", "summary.json", "overview.png"):
        assert (tmp_path / f).stat().st_size > 0
    s = json.loads((tmp_path / "summary.json").read_text())
    for key in ("duration", "events", "max_constraint_drift", "wall_time", "status"):
        assert key in s
    assert s["status"] == "ok" and s["duration"] == pytest.approx(0.5)
    assert s["events"] == {"dog:0:flight->1:FL_FR_HL_HR": 1}
    log = SimulationLog.load(tmp_path)
    assert log.agents["dog"].q.shape == (501, 18)
    assert np.all(np.isfinite(log.agents["dog"].q))


def test_unknown_scenario_lists_builtins():
    res = run_cli("--scenario", "dance")
    assert res.returncode == 2
    assert "unknown scenario 'dance'" in res.stderr and "'drop'" in res.stderr and "'stand'" in res.stderr


def test_unknown_keys_list_valid_ones():
    with pytest.raises(ScenarioError, match=r"unknown key\(s\) \['speed'\].*valid keys: \[.*'duration'"):
        parse_scenario({"speed": 1, "agents": {"dog": {"model": "vision60"}}}, "x")
    with pytest.raises(ScenarioError, match=r"\[agents.dog\]: unknown key\(s\) \['legs'\]"):
        parse_scenario({"agents": {"dog": {"model": "vision60", "legs": 4}}}, "x")
    with pytest.raises(ScenarioError, match=r"\[options\]: unknown key\(s\) \['rk_order'\]"):
        parse_scenario({"options": {"rk_order": 5}, "agents": {"dog": {"model": "vision60"}}}, "x")
    with pytest.raises(ScenarioError, match="unknown coordinate 'tail'"):
        build(parse_scenario({"agents": {"dog": {"model": "vision60", "q0": {"tail": 1.0}}}}, "x"))


def test_missing_model_says_make_codegen():
    with pytest.raises(MissingModel, match="make codegen"):
        build(parse_scenario({"agents": {"cat": {"model": "cat", "sequence": [[]]}}}, "x"))


def test_missing_contact_set_says_what_to_generate():
    with pytest.raises(MissingModel, match=r"no generated dynamics for contact set\(s\) \['FL'\]"):
        build(parse_scenario({"agents": {"dog": {"model": "vision60", "sequence": [[], ["FL"]]}}}, "x"))


def test_fall_stops_with_reason_and_keeps_data(tmp_path):
    """A forward push on a human standing on two point feet: it falls forward (the foot line is
    a pendulum axis no joint torque acts on); the run stops, says when and why, keeps the data."""
    sc = load_scenario("stand")
    sc.agents["human"].dq0 = {"x": 0.05}
    b = build(sc)
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, 3.0)
    assert log.status == "stopped" and "human fell" in log.reason and "t = " in log.reason
    assert 1.0 < log.t[-1] < 3.0 and np.all(np.isfinite(log.agents["human"].q))
    log.save(tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "stopped"


def test_controller_nan_stops_and_keeps_data():
    b = build(load_scenario("drop"))
    b.simulator.opt.progress = False
    inner = b.simulator.controller

    def bad(t, d, x):
        us, F = inner(t, d, x)
        if t >= 0.25:
            us = {"dog": np.full(12, np.nan)}
        return us, F

    b.simulator.controller = bad
    log = b.simulator.run(b.initial, 1.0)
    assert log.status == "stopped" and "must be 12 finite numbers" in log.reason and "t = 0.2500" in log.reason
    assert len(log.t) == 251 and np.all(np.isfinite(log.t))  # every row kept is a tick computed
    assert np.all(np.isfinite(log.agents["dog"].q))


@pytest.mark.parametrize("t_fail", [0.0, 0.003])
def test_leashed_run_stopped_by_its_controller_keeps_a_summary(t_fail):
    """A controller error on the first tick leaves no tick logged: the summaries still come out."""
    from runtime.simulate import add_results

    b = build(load_scenario("leashed"))
    b.simulator.opt.progress = False
    ctl = b.simulator.controller
    inner = type(ctl).__call__

    def bad(self, t, d, x):
        if t >= t_fail:
            raise ValueError("boom")
        return inner(self, t, d, x)

    ctl.__class__ = type("Failing", (type(ctl),), {"__call__": bad})  # the same controller, raising from t_fail
    log = b.simulator.run(b.initial, 0.01)
    assert log.status == "stopped" and "controller raised ValueError: boom" in log.reason
    assert len(log.t) == round(t_fail / 0.001) and np.all(np.isfinite(log.t))
    add_results(b, log)
    assert "leash" in log.results


def test_runaway_velocity_stops():
    b = build(parse_scenario({"agents": {"dog": {"model": "vision60", "sequence": [[]], "pose": "stand",
                                                  "height": 0.45, "lift": 5.0, "dq0": {"FL_knee": 50.0}}},
                              "options": {"max_speed": 20.0}}, "x"))
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, 0.5)
    assert log.status == "stopped" and "runaway velocity" in log.reason
