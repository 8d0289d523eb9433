"""The HZD controllers on the stored gaits (issue 5): the designed orbit lies in the zero
dynamics of the controller the scenarios use, A_v keeps full rank along it, and the unleashed
gaits are exponentially stable (Poincare multipliers, paper Theorem 1).

Tolerances:
    TOL_END_Y   = 1e-9   outputs y at both ends of every domain (the Bezier fits are exact there)
    TOL_END_DY  = 1e-6   output velocities dy at both ends [rad/s, m/s]
    mid-domain  |y| <= |H0|_row * max_fit_error_q + 1e-9 and |dy| <= |H0|_row * max_fit_error_dq_chain
                + 1e-6 (the fit errors stored with the gait, recomputed here from the samples)
    SIGMA_MIN   = 1e-3   smallest singular value of A_v on the orbit (full row rank)
    RHO_DOG     = 0.8    spectral radius of the restricted dog return map (issue goal)
    RHO_HUMAN   = 1.0    spectral radius of the human's map modulo x, y, yaw
    TOL_FIXED   = 1e-8   |P(x) - x| at the located fixed point
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import REPO
from runtime.gait import load_gait
from runtime.plant import load_model
from runtime.scenario import AgentSpec, ControllerSpec, _hzd

TOL_END_Y, TOL_END_DY, SIGMA_MIN = 1e-9, 1e-6, 1e-3
RHO_DOG, RHO_HUMAN, TOL_FIXED = 0.8, 1.0, 1e-8
GAITS = {"vision60_trot": "dog", "human_walk": "human"}
if (REPO / "generated" / "gaits" / "human_walk_matched.json").exists():  # the matched variant (issue 9)
    GAITS["human_walk_matched"] = "human"


@pytest.fixture(scope="module", params=sorted(GAITS))
def setup(request):
    gait = load_gait(request.param)
    model = load_model(gait.model)
    agent = GAITS[request.param]
    ctl = _hzd(agent, AgentSpec(model=model.name, gait=gait.name, controller=ControllerSpec("hzd")), model, gait)
    return gait, model, ctl


def _fit_errors(d: dict) -> tuple[float, float, float]:
    b = d["bezier"]
    return float(b["max_fit_error_q"]), float(b["max_fit_error_dq_chain"]), float(b["fit_error_dtheta"])


def test_orbit_lies_in_the_zero_dynamics(setup):
    """y and dy vanish on the stored gait: exactly at the domain ends, within the fit errors inside."""
    gait, model, ctl = setup
    for name, gd, raw in zip(gait.domain_names(), gait.domains, gait.info["domains"]):
        p = ctl.params[name]
        eq, edq, eth = _fit_errors(raw)
        row = np.abs(p.H0).sum(axis=1)
        H1 = p.H1 if p.H1 is not None else np.zeros((p.H0.shape[0], len(model.feet)))
        bz = raw["bezier"]
        ez = np.abs(H1) @ np.asarray(bz.get("fit_error_feet_z", np.zeros(len(model.feet))))  # task rows
        edz = np.abs(H1) @ np.asarray(bz.get("fit_error_feet_dz_chain", np.zeros(len(model.feet))))
        P = len(gd.t)
        for j in range(P):
            x = np.concatenate([gd.q[j], gd.dq[j]])
            out = ctl.evaluate(name, x)
            y, dy = out["y"], out["dy"]
            k = y.size - p.H0.shape[0]  # number of velocity outputs (rows before y2)
            assert k == (0 if p.alpha_v is None else 1)
            if k:  # y1 = dtheta - b_v(tau): relative degree 1, only y is regulated
                lim1 = TOL_END_DY if j in (0, P - 1) else eth * 1.01 + 1e-9
                assert abs(y[0]) <= lim1, f"{gait.name} {name} point {j}: velocity output {y[0]:.3g}"
            y2, dy2 = y[k:], dy[dy.size - p.H0.shape[0]:]  # (dy: the relative-degree-2 outputs only)
            if j in (0, P - 1):
                assert np.abs(y2).max() <= TOL_END_Y, f"{gait.name} {name} end {j}: |y| = {np.abs(y2).max():.3g}"
                assert np.abs(dy2).max() <= TOL_END_DY, f"{gait.name} {name} end {j}: |dy| = {np.abs(dy2).max():.3g}"
            else:
                assert np.all(np.abs(y2) <= (row * eq + ez) * 1.01 + 1e-9), f"{gait.name} {name} point {j}: y = {y2}"
                assert np.all(np.abs(dy2) <= (row * edq + edz) * 1.01 + 1e-6), \
                    f"{gait.name} {name} point {j}: dy = {dy2}"
        out = ctl.evaluate(name, np.concatenate([gd.q[P // 2], gd.dq[P // 2]]))
        assert abs(out["tau"][0] - gd.tau[P // 2]) < 1e-9  # same phase variable as the gait file


def test_decoupling_matrix_full_rank_along_the_orbit(setup):
    gait, model, ctl = setup
    for name, gd in zip(gait.domain_names(), gait.domains):
        smin = min(np.linalg.svd(ctl.evaluate(name, np.concatenate([q, dq]))["A"], compute_uv=False).min()
                   for q, dq in zip(gd.q, gd.dq))
        assert smin > SIGMA_MIN, f"{gait.name} {name}: A_v nearly singular on the orbit (sigma_min {smin:.2g})"


def test_poincare_multipliers():
    """Dog: every multiplier but the planar translations' inside |z| <= 0.8; human: modulo x, y, yaw
    inside the unit circle (paper Theorem 1; the human's heading is neutral, figure 3a)."""
    from runtime.poincare import analyse, setup as psetup

    for agent, rho_max, inv in (("dog", RHO_DOG, ["x", "y"]), ("human", RHO_HUMAN, ["x", "y", "yaw"])):
        rm, gait = psetup(agent, liftoff="phase")
        res = analyse(rm, gait.state(0), log=lambda *a: None)
        assert res.fixed_point_residual < TOL_FIXED, f"{agent}: no fixed point ({res.fixed_point_residual:.2g})"
        assert res.invariant_directions == inv
        assert res.spectral_radius < rho_max, f"{agent}: spectral radius {res.spectral_radius:.3f}"
        # the fixed point is the designed gait up to the fit / zero-order-hold error
        x0 = rm.reduce(gait.state(0), res.fixed_point)
        assert np.abs(x0 - res.fixed_point)[:rm.plant.n].max() < 0.05
        js = res.as_json()
        assert set(js) >= {"fixed_point_residual", "multipliers", "invariant_directions", "spectral_radius"}
        assert len(js["multipliers"]) == res.dimension + len(inv)
        json.dumps(js)


def _walk(name: str):
    from runtime.scenario import build, load_scenario

    sc = load_scenario(name)
    b = build(sc)
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, sc.duration)
    agent = next(iter(b.plants))
    return log, log.agents[agent], b.plants[agent].model, sc


def test_dog_scenario_recovers_yaw_and_trots_30_s():
    """`dog`: started 5 deg off in yaw with a 0.2 m/s lateral push, the trot goes on for 30 s and
    the heading returns to the designed one (stride-averaged yaw, the trot's own yaw oscillation
    is +-1 deg), at the design speed."""
    log, a, model, sc = _walk("dog")
    assert log.status == "ok", log.reason
    assert log.t[-1] == pytest.approx(sc.duration)
    yaw, t = a.q[:, model.coordinate_index("yaw")], log.t
    assert abs(yaw[0]) > np.deg2rad(4.5)
    stride = int(round(0.4 / (t[1] - t[0])))
    late = yaw[-5 * stride:].mean()
    assert abs(late) < np.deg2rad(0.5), f"stride-averaged yaw after 30 s: {np.rad2deg(late):.2f} deg"
    vx = (a.q[-1, 0] - a.q[-1 - 10 * stride, 0]) / (t[-1] - t[-1 - 10 * stride])
    assert vx == pytest.approx(1.2, rel=0.01)
    assert a.q[:, 2].min() > 0.3  # the body never dropped


def test_human_scenario_walks_30_s_while_the_heading_drifts():
    """`human`: after a small lateral push the walk goes on for 30 s at the design speed; the
    heading is neutral (a multiplier 1, figure 3a), so it settles to a new constant value
    instead of returning to 0."""
    log, a, model, sc = _walk("human")
    assert log.status == "ok", log.reason
    assert log.t[-1] == pytest.approx(sc.duration)
    t = log.t
    stride = int(round(1.2 / (t[1] - t[0])))
    yaw = a.q[:, model.coordinate_index("yaw")]
    mean = [yaw[k:k + stride].mean() for k in range(0, len(yaw) - stride, stride)]
    assert abs(mean[-1] - mean[-2]) < 0.1 * abs(mean[-1] - mean[0]) + 1e-4  # settled
    assert abs(mean[-1]) > np.deg2rad(0.5)  # ... at a heading other than the designed one (mean yaw 0)
    # moved at the design speed along the (new) heading
    d = a.q[-1, :2] - a.q[-1 - 5 * stride, :2]
    assert np.linalg.norm(d) / (t[-1] - t[-1 - 5 * stride]) == pytest.approx(1.1, rel=0.02)
    assert a.q[:, 2].min() > 0.7


def test_the_stored_output_design_has_its_stored_spectral_radius():
    """The stored design (generated/controllers/human_walk.json), re-measured today at its couplings
    in the chart it was made in (runtime/output_design.py: Design.jacobian), has the spectral radius
    its file states.  (Re-running the whole 150-step Nelder-Mead search does not give the stored
    file again: a 1e-8 change of the first candidate's rho since it was written moves the simplex's
    path; the search's own determinism is the slow test below.)"""
    from conftest import REPO

    from runtime.output_design import Design

    old = json.loads((REPO / "generated" / "controllers" / "human_walk.json").read_text())
    d = Design("human", chart=old.get("chart", "stance"), log=lambda *a: None)
    rho, _, res, _ = d.jacobian(np.asarray(old["xi"], float), newton=8)
    assert res < TOL_FIXED
    assert rho == pytest.approx(old["rho"], abs=1e-6) and rho < RHO_HUMAN


@pytest.mark.slow
def test_output_design_is_deterministic(tmp_path):
    """`python -m runtime.output_design --agent human` (deterministic Nelder-Mead on deterministic
    simulations) writes the same design twice, in the chart it says (a short search: 8 candidates
    after the initial one)."""
    import subprocess
    import sys

    from conftest import REPO

    outs = []
    for k in range(2):
        out = tmp_path / f"human_walk_{k}.json"
        r = subprocess.run([sys.executable, "-m", "runtime.output_design", "--agent", "human", "--iterations", "8",
                            "--quiet", "--out", str(out)], cwd=REPO, capture_output=True, text=True, timeout=3600)
        assert r.returncode == 0, r.stdout + r.stderr
        outs.append(json.loads(out.read_text()))
    a, b = outs
    assert a["chart"] == b["chart"] == "exact"
    assert a["xi"] == b["xi"] and a["rho"] == b["rho"] and a["history"] == b["history"]
    assert len(a["history"]) == 9 and any(np.any(h["xi"]) for h in a["history"])  # the search moved


def test_poincare_cli_json():
    """`python -m runtime.poincare --agent dog --json` prints one JSON object with the issue's fields."""
    import subprocess
    import sys

    from conftest import REPO

    r = subprocess.run([sys.executable, "-m", "runtime.poincare", "--agent", "dog", "--json"], cwd=REPO,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["fixed_point_residual"] < TOL_FIXED and d["spectral_radius"] < RHO_DOG
    assert all(len(z) == 2 for z in d["multipliers"])
    assert [v["name"] for v in d["invariant_directions"]] == ["x", "y"]
    assert sorted(abs(complex(*z)) for z in d["multipliers_restricted"])[-1] == pytest.approx(d["spectral_radius"])
    assert min(d["sigma_min_A"].values()) > SIGMA_MIN


def test_walk_metrics_on_a_synthetic_path():
    """walk_metrics: a base moving at 1.3 m/s along 30 deg with a yaw oscillating about 30 deg."""
    from runtime.gait import walk_metrics

    t = np.arange(0, 6.0 + 1e-9, 1e-3)
    h = np.deg2rad(30.0)
    q = np.zeros((len(t), 4))
    q[:, 0], q[:, 1] = 1.3 * t * np.cos(h), 1.3 * t * np.sin(h)
    q[:, 3] = h + 0.1 * np.sin(2 * np.pi * t / 0.4)  # one yaw oscillation per stride
    w = walk_metrics(t, q, ["x", "y", "z", "yaw"], 0.4)
    assert w["speed_last_strides"] == pytest.approx(1.3, rel=1e-9)
    assert w["heading_last_strides_deg"] == pytest.approx(30.0, abs=1e-9)
    assert w["yaw_last_stride_deg"] == pytest.approx(30.0, abs=0.05)
    assert w["strides"] == 15
