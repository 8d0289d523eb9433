"""The leashed pair end to end (issues 9 and 10, "Must show"), through `python -m runtime.simulate`:

    leashed    (Fig. 3b, 60 s): over the last 5 s the average speeds differ by <= 0.01 m/s, the
               person's stride-averaged heading is within 1 deg of psi_ref, r stays within 5 cm of
               the band, status ok, and no stance foot of either agent pulls or slips
    unleashed  (Fig. 3a, 30 s): the dog's heading returns to 0 (< 0.5 deg), the person's settles
               elsewhere (> 1 deg off), both keep walking
    obstacles  (Fig. 3c, the main job): with the safety layer 0 violations of h_min, status ok and
               no pulling or slipping stance foot; with qp = false at least one collision
    dense      (Fig. 4c, 45 s): 0 violations and status ok, every conflict of the heading layer's
               rows resolved with shrunk margins; slow: the same from start headings 0.6-2.9 deg off
"""
from __future__ import annotations

import pytest

from conftest import run_scenario


def _run(tmp_path, scenario: str, extra: str = "") -> dict:
    return run_scenario(tmp_path, scenario, extra)[0]


def _feet_on_the_ground(s: dict) -> None:
    """No stance foot of either agent pulled on the ground or slipped past the friction cone (the
    person's heel strikes: runtime/hzd.py's post-impact correction and the C2 continuation after
    tau = 1; tests/test_post_impact.py)."""
    diag = s["diagnostics"]
    for key in ("negative_normal_force", "slipping"):
        assert not diag.get(key), diag[key]


@pytest.fixture(scope="module")
def leashed(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("leashed"), "leashed")


def test_leashed_pair_converges_to_a_common_speed_and_heading(leashed):
    s = leashed
    assert s["status"] == "ok", s["reason"]
    w = s["walk_last_5s"]
    assert abs(w["dog"]["speed"] - w["human"]["speed"]) <= 0.01
    assert abs(w["human"]["heading_deg"] - 0.0) <= 1.0
    assert s["leash"]["last_5s"]["distance_outside_band_max"] <= 0.05
    _feet_on_the_ground(s)
    assert s["scenario"]["leash"]["enabled"] and s["scenario"]["leash"]["r_min"] == 1.25  # resolved scenario recorded


def test_unleashed_dog_returns_to_its_heading_the_person_does_not(tmp_path):
    s = _run(tmp_path, "unleashed")
    assert s["status"] == "ok", s["reason"]
    w = s["walk_last_5s"]
    assert abs(w["dog"]["heading_deg"]) < 0.5
    assert abs(w["human"]["heading_deg"]) > 1.0
    assert w["human"]["speed"] < w["dog"]["speed"] - 0.05  # 1.1 against 1.2 m/s: no leash, no common speed


@pytest.fixture(scope="module")
def obstacles(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("obstacles"), "obstacles")


def test_obstacles_with_the_safety_layer_no_collision(obstacles):
    s = obstacles
    assert s["status"] == "ok", s["reason"]
    assert s["safety"]["violations"] == 0 and s["safety"]["min_distance"] >= s["safety"]["h_min"]
    assert s["qp"]["ticks_with_active_row"] > 0 and s["qp"]["fallback"]["baseline"] == 0
    _feet_on_the_ground(s)


def _dense_passes(s: dict) -> None:
    assert s["status"] == "ok", s["reason"]
    assert s["safety"]["violations"] == 0 and s["safety"]["min_distance"] >= s["safety"]["h_min"]
    hd = s["qp"]["heading"]
    assert hd["conflicts"] > 0 and hd["infeasible"] == 0 and hd["shrunk"] == hd["conflicts"]
    assert s["qp"]["fallback"]["baseline"] == 0
    _feet_on_the_ground(s)


def test_dense_field_no_collision(tmp_path):
    _dense_passes(_run(tmp_path, "dense"))


@pytest.mark.slow
@pytest.mark.parametrize("yaw", [-0.05, -0.01, 0.01, 0.05])
def test_dense_field_from_perturbed_starts(tmp_path, yaw):
    """Before the margins shrank where the rows conflict, 0.3-0.6 deg decided whether the dog tripped."""
    _dense_passes(_run(tmp_path, "dense", f"[agents.dog]\nperturb_q = {{ yaw = {yaw} }}\n"))


def test_obstacles_without_the_qp_collide(tmp_path):
    s = _run(tmp_path, "obstacles", "[safety]\nqp = false\n")
    assert s["safety"]["violations"] > 0 and s["safety"]["min_distance"] < s["safety"]["h_min"]
