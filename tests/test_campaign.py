"""The robustness campaign (issue 13, part 1): the variations' physics against independent
checks, the outcome categories, the CLI's errors, and a 20-run campaign on a Dask LocalCluster
that is interrupted with SIGINT and resumed."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pinocchio as pin
import pytest
from conftest import REPO, oracle_for
from oracle import random_state

from runtime import campaign as C
from runtime import variations as V
from runtime.hybrid import graph_from_sequence
from runtime.plant import Plant
from runtime.simulator import SimOptions, Simulator, zero_controller


# ---------------------------------------------------------------------- mass / inertia scale
def scaled_oracle(model, s: float):
    """Pinocchio's model of the same URDF with every link's mass and inertia times s."""
    ora = oracle_for(model)
    for i, I in enumerate(ora.model.inertias):
        ora.model.inertias[i] = pin.Inertia(s * I.mass, I.lever, s * I.inertia)
    ora.data = ora.model.createData()
    return ora


@pytest.mark.parametrize("which", ["vision60", "human"])
def test_scaled_plant_is_the_scaled_model(which, dog, human, rng):
    """ScaledPlant(s) moves like Pinocchio's model with all masses and inertias times s under the
    same torques and leash force (contact forces included), in every contact set."""
    model = {"vision60": dog, "human": human}[which]
    s = 1.1
    ora = scaled_oracle(model, s)
    assert ora.total_mass() == pytest.approx(s * model.info["mass"], rel=1e-12)
    for cset, feet in model.contact_sets.items():
        g = graph_from_sequence("a", [list(feet)], list(model.feet), cycle=False)
        plant = V.ScaledPlant(Plant("a", model, g), s)
        dom = g.vertices[0]
        for _ in range(3):
            q, dq = random_state(model, rng)
            u, F = rng.uniform(-20, 20, model.m), rng.uniform(-30, 30, 3)
            x = np.concatenate([q, dq])
            anchors = np.zeros((3, len(model.feet)))
            h = 1e-7
            res = plant.step(dom, x, u, F, h, anchors)
            ddq, lam = (res.x[model.n:] - dq) / h, res.lam_start.copy()
            tau = model.input_matrix() @ u
            _, _, Jl, _ = ora.point(model.leash["frame"], q, dq)
            ddq_o, lam_o = ora.kkt_dynamics([model.feet[f] for f in feet], q, dq, tau + model.leash["sign"] * Jl.T @ F)
            assert np.max(np.abs(ddq - ddq_o) / (1 + np.abs(ddq_o))) < 1e-4
            assert np.max(np.abs(lam - lam_o) / (1 + np.abs(lam_o)), initial=0.0) < 1e-8
            nominal = Plant("a", model, g).step(dom, x, u, F, 0.0, anchors).lam_start.copy()
            if len(feet):  # and it is a different plant from the nominal one
                assert np.max(np.abs(lam - nominal)) > 1e-3


def flight_sim(model, plant_scale=1.0, push=None):
    g = graph_from_sequence("a", [[]], list(model.feet), cycle=False)
    plant = V.ScaledPlant(Plant("a", model, g), plant_scale)
    ctrl = zero_controller({"a": plant})
    if push is not None:
        ctrl = V.Disturbed(ctrl, plant, push)
    sim = Simulator({"a": plant}, ctrl, SimOptions(progress=False))
    q = np.zeros(model.n)
    q[2] = 5.0
    return sim, {"a": sim.initial_state("a", g.vertices[0], np.concatenate([q, np.zeros(model.n)]))}


@pytest.mark.parametrize("scale", [1.0, 0.92])
def test_push_delivers_its_impulse(human, scale):
    """A push of P N for w s changes the pushed agent's horizontal momentum by exactly P w (in
    flight, nothing else acts horizontally), also when its mass is scaled; it is logged in
    push/force and not in the leash force F."""
    push = {"agent": "a", "time": 0.2, "angle_deg": 30.0, "force": 50.0, "duration": 0.1}
    sim, init = flight_sim(human, scale, push)
    log = sim.run(init, 0.5)
    a = log.agents["a"]
    p = np.array([scale * human.momentum(q, dq)[0] for q, dq in zip(a.q, a.dq)])  # true momentum: s x nominal
    impulse = 50.0 * 0.1 * np.array([np.cos(np.radians(30)), np.sin(np.radians(30))])
    assert np.allclose(p[-1, :2] - p[0, :2], impulse, rtol=1e-9, atol=1e-9)
    assert np.count_nonzero(np.linalg.norm(log.channels["push/force"], axis=1)) == 100
    assert np.all(log.F == 0.0)
    before = log.t < 0.2
    assert np.allclose(p[before, :2], 0.0, atol=1e-12)


def test_leash_noise_reaches_only_the_baseline(dog, human):
    """F_b is evaluated at (r + b_r + n_r, theta + b_theta + n_theta) with the true directions
    e_r, e_theta; the measured coordinates (logged) stay the true ones; the noise sequence is the
    seed's."""
    from runtime.leash import Leash, LeashParams
    from runtime.scenario import build, load_scenario

    b = build(load_scenario("leashed"))
    xd, xh = b.initial["dog"].x, b.initial["human"].x
    states = []
    for k in range(6):
        x = xd.copy()
        x[0] += 0.1 * k  # stretch the leash through and beyond the band
        x[1] += 0.05 * k
        states.append(x)

    def run(noise, shift=(0.0, 0.0)):
        L = Leash(dog, human, LeashParams())
        if noise is not None:
            V.noisy_baseline(L, noise)
        out = []
        for x in states:
            c = L.measure(x, xh).copy()
            L.c[0] += shift[0]
            L.c[1] += shift[1]
            F = L.baseline().copy()
            out.append((c, F, L.c.copy()))
        return out

    true = run(None)
    assert max(c[0] for c, _, _ in true) > 1.9  # some states are beyond r_max: F_r acts
    bias = {"sigma_r": 0.0, "sigma_theta": 0.0, "bias_r": 0.05, "bias_theta": 0.03, "seed": 1}
    biased = run(bias)
    by_hand = run(None, (0.05, 0.03))  # F_b at the shifted coordinates, computed directly
    for (c, F, _), (cb, Fb, cb_after), (_, Fh, _) in zip(true, biased, by_hand):
        assert np.array_equal(c, cb) and np.array_equal(cb, cb_after)  # the measurement is untouched
        assert np.array_equal(Fb, Fh)
    assert max(np.linalg.norm(Fb - F) for (_, F, _), (_, Fb, _) in zip(true, biased)) > 0.1
    noise = {"sigma_r": 0.02, "sigma_theta": 0.05, "bias_r": 0.0, "bias_theta": 0.0, "seed": 7}
    a, a2 = run(noise), run(noise)
    assert all(np.array_equal(x[1], y[1]) for x, y in zip(a, a2))
    assert sum(not np.array_equal(x[1], y[1]) for x, y in zip(a, true)) >= 5


# ---------------------------------------------------------------------- draws
def start(duration=10.0):
    return V.Start(duration, 0.0, [[0.3, 0.1], [0.3, -0.1], [-1.5, 0.05]], 0.25, ["dog", "human"])


def test_draws_are_seeded_ranged_and_independent():
    v = V.Variations()
    st = start(20.0)  # the window [x_dog(0) + gap, x_dog(0) + 1.2 m/s * 20 s] = [12, 24] m
    a = V.draw(v, V.run_seed(3, 5), st)
    assert a == V.draw(v, V.run_seed(3, 5), st)
    assert a != V.draw(v, V.run_seed(3, 6), st)
    assert V.run_seed(3, 5) != V.run_seed(4, 5)
    for i in range(200):
        d = V.draw(v, V.run_seed(0, i), st)
        ob = d["obstacles"]
        L = ob["path"][1] - ob["path"][0]
        assert ob["path"] == [12.0, 24.0] and ob["count"] == len(ob["list"])
        assert ob["count"] <= round(0.3 * L) and ob["density"] == ob["count"] / L
        for k, (x, y, r) in enumerate(ob["list"]):
            assert 12.0 <= x <= 24.0 and abs(y) <= 0.7 and 0.0 <= r <= 0.15
            assert all(np.hypot(x - x2, y - y2) >= 1.5 for x2, y2, _ in ob["list"][k + 1:])
        p = d["push"]
        assert p["agent"] in ("dog", "human") and 1.0 <= p["time"] <= 18.9 and 0 <= p["angle_deg"] < 360
        assert 0 <= p["force"] <= (150 if p["agent"] == "dog" else 60)
        assert all(0.9 <= s <= 1.1 for s in d["mass"].values())
        assert abs(d["noise"]["bias_r"]) <= 0.01 and abs(d["noise"]["bias_theta"]) <= 0.02
    # switching one kind off leaves the others' draws unchanged
    off = V.Variations(push=V.Pushes(enabled=False), mass=V.MassScale(enabled=False))
    b = V.draw(off, V.run_seed(3, 5), st)
    assert b["push"] is None and b["mass"] is None
    assert b["obstacles"] == a["obstacles"] and b["noise"] == a["noise"]
    # obstacles keep clear of the critical points at the start
    near = V.Start(20.0, 0.0, [[13.5, 0.0]], 0.25, ["dog"])  # (a critical point inside the window [12, 24] m)
    seen = 0
    for i in range(50):
        for x, y, r in V.draw(V.Variations(), V.run_seed(1, i), near)["obstacles"]["list"]:
            assert np.hypot(x - 13.5, y) - r >= 0.55
            seen += abs(x - 13.5) < 1.0
    assert seen > 0  # (obstacles were drawn near the point: the check was made)


def test_categories_from_the_simulator_reasons():
    cases = {
        "t = 2.7440 s: human fell: base height 0.500 m is below 0.500 m (domain 1:L)": ("fall", "human"),
        "t = 2.3500 s: human: swing foot ['L'] went {'L': -0.0054} m into the ground in domain 0:R, which waits "
        "for the touchdown of ['L']: the touchdown order left the designed cycle": ("trip", "human"),
        "t = 1.7090 s: dog: swing foot ['HR'] went {'HR': -0.0056} m into the ground in domain 6:FR_HL without "
        "having risen 2 mm (arm_height) since its liftoff, so its touchdown guard was not armed: the foot was "
        "driven back into the ground": ("trip", "dog"),
        "t = 2.489 s: dog: touchdown of ['FL', 'HR'] (x) was designed to be simultaneous, but ...": ("trip", "dog"),
        "t = 2.4890 s: human: touchdown of ['R'] is overdue (40 ms after its designed phase, ...": ("overdue", "human"),
        "t = 2.1830 s: dog: runaway velocity dHR_knee = 219 (limit 200)": ("diverged", "dog"),
        "t = 1.0000 s: dog: the state became NaN/Inf in domain 1:FL_FR_HL_HR": ("diverged", "dog"),
        "t = 0.5000 s: controller raised ValueError: boom": ("error", ""),
        "something new": ("other", ""),
    }
    for reason, want in cases.items():
        assert C.categorize("stopped", reason) == want, reason
    assert C.categorize("ok", "") == ("ok", "")


# ---------------------------------------------------------------------- one run, crashes, CLI errors
def test_a_run_that_raises_is_a_crash_row_with_its_traceback():
    """An obstacle on the dog's start cannot be built: the row says crash and why, and keeps the traceback."""
    cfg = C._config(C.parser().parse_args(["--duration", "1"]), None)
    task = {"run": 3, "seed": 11, "keep": "failing", "config": cfg,
            "params": {"obstacles": {"list": [[0.3, 0.1, 0.0]], "count": 1, "density": 1.0}, "push": None,
                       "mass": None, "noise": None, "variant": None}}
    res = C.execute(task)
    row = res["row"]
    assert row["status"] == "crash" and row["category"] == "crash" and not row["fall"]
    assert "ScenarioError" in row["reason"] and "inside h_min" in row["reason"]
    assert "Traceback" in res["files"]["crash.txt"].decode()
    assert row["run"] == 3 and row["n_obstacles"] == 1


@pytest.mark.parametrize("args, message", [
    (["--runs", "0"], "--runs: must be >= 1"),
    (["--obstacle-density", "2,1"], "--obstacle-density: needs LO,HI"),
    (["--obstacle-density", "x"], "argument --obstacle-density"),
    (["--scenario", "nope"], "unknown scenario 'nope'"),
    (["--scenario", "dog"], "has no [safety] table"),
    (["--scenario", "dog", "--no-obstacles"], "has no leash"),
    (["--push-agents", "cat"], "--push-agents: ['cat']"),
    (["--mass-range", "1.5"], "--mass-range: must be in [0, 1)"),
    (["--duration", "-1"], "--duration: must be > 0"),
    (["--push-window", "1,9", "--duration", "5"], "--push-window: ends at"),
    (["--resume"], "holds no campaign"),
    (["--workers", "0"], "--workers: must be >= 1"),
    (["--out", "README.md"], "--out README.md: not a folder"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, args, message):
    out = tmp_path / "c"
    p = subprocess.run([sys.executable, "-m", "runtime.campaign", "--out", str(out), "--runs", "2", "--duration", "1",
                        *args], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert not out.exists() or not (out / "runs.csv").exists()
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("campaign: error: ") and message in lines[0], p.stderr


def test_other_options_in_the_same_folder_are_refused(tmp_path):
    out = tmp_path / "c"
    out.mkdir()
    cfg = C._config(C.parser().parse_args(["--duration", "1"]), None)
    (out / "campaign.json").write_text(json.dumps(cfg))
    p = subprocess.run([sys.executable, "-m", "runtime.campaign", "--out", str(out), "--duration", "2"],
                       capture_output=True, text=True, cwd=REPO, timeout=300)
    assert p.returncode == 2 and "other options (duration differ)" in p.stderr and "--resume" in p.stderr


# ---------------------------------------------------------------------- the 20-run campaign
CI_ARGS = ["--runs", "20", "--seed", "1", "--duration", "3", "--obstacle-gap", "1.0", "--obstacle-density", "0.5,1.5",
           "--workers", "2"]


def _rows(path):
    return C.read_rows(path / "runs.csv") if (path / "runs.csv").exists() else []


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """20 runs of 3 s on the LocalCluster, interrupted by SIGINT after its first row (the compiled tick finishes 20 short runs within a second or two: after 4 rows the SIGINT sometimes came too late), then resumed."""
    out = tmp_path_factory.mktemp("campaign") / "c"
    cmd = [sys.executable, "-m", "runtime.campaign", *CI_ARGS, "--out", str(out)]
    # the child starts with SIGINT at its default, so that Python installs its KeyboardInterrupt handler even when
    # this test runs in a background job (a non-interactive shell starts those with SIGINT ignored, which the
    # child would inherit: the campaign then finishes with code 0 instead of stopping)
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 600
    while len(_rows(out)) < 1 and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert p.poll() is None, p.communicate()
    p.send_signal(signal.SIGINT)
    so, se = p.communicate(timeout=300)
    first = {r["run"]: C.format_row(r) for r in _rows(out)}
    interrupted = {"returncode": p.returncode, "stderr": se, "rows": first,
                   "summary": json.loads((out / "summary.json").read_text())}
    r2 = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
    r3 = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    return out, interrupted, r2, r3


def test_interrupt_keeps_the_finished_rows(campaign):
    out, first, _, _ = campaign
    assert first["returncode"] == 130, first["stderr"]
    assert "interrupted" in first["stderr"] and "--resume" in first["stderr"]
    k = len(first["rows"])
    assert 1 <= k < 20
    assert first["summary"]["runs"] == k and first["summary"]["complete"] is False


def test_resume_runs_only_the_missing_runs(campaign):
    out, first, r2, r3 = campaign
    k = len(first["rows"])
    assert r2.returncode == 0, r2.stderr
    assert f"{k} of 20 runs done, {20 - k} to run" in r2.stdout
    rows = _rows(out)
    assert [r["run"] for r in rows] == list(range(20))
    now = {r["run"]: C.format_row(r) for r in rows}
    assert all(now[i] == row for i, row in first["rows"].items())  # the kept rows are untouched
    assert r3.returncode == 0 and "20 of 20 runs done, 0 to run" in r3.stdout
    assert {r["run"]: C.format_row(r) for r in _rows(out)} == now


def test_summary_matches_the_rows(campaign):
    out = campaign[0]
    rows = _rows(out)
    s = json.loads((out / "summary.json").read_text())
    assert s["runs"] == 20 and s["complete"]
    assert s["collisions"] == sum(r["collision"] for r in rows) == sum((r["violations"] or 0) > 0 for r in rows)
    assert s["falls"] == sum(r["category"] in C.FALLS for r in rows)
    assert s["crashes"] == sum(r["category"] == "crash" for r in rows) == 0
    assert s["qp_infeasible"] == sum((r["qp_infeasible"] or 0) > 0 for r in rows)
    assert sum(s["categories"].values()) == 20
    assert sum(s["collisions_by_agent"].values()) == s["collisions"]
    assert s["inside_an_obstacle"] == sum((r["min_distance"] or 0) < 0 for r in rows)
    assert s["leash_r_min"]["min"] == min(r["leash_r_min"] for r in rows)
    sf = s["stops_and_fallbacks"]
    assert sf["stopped"] == sum(r["status"] != "ok" for r in rows)
    assert sf["with_fallback"] + sum(sf["without_fallback"].values()) == sf["stopped"]
    assert sf["with_fallback"] == sum(r["status"] != "ok" and (r["fallback_slack"] + r["fallback_baseline"]) > 0
                                      for r in rows)
    for r in rows:
        assert r["category"] in C.CATEGORIES
        assert (r["status"] == "ok") == (r["category"] == "ok")
        assert r["fall"] == (r["category"] in C.FALLS) and (r["fall_agent"] in ("dog", "human")) == r["fall"]
        assert r["sim_time"] == pytest.approx(3.0) if r["status"] == "ok" else r["sim_time"] < 3.0
        assert 1 <= r["n_obstacles"] <= 3 and r["n_obstacles"] == len(r["obstacles"])
        assert r["push_agent"] in ("dog", "human") and 0.9 <= r["mass_scale_dog"] <= 1.1
        assert r["qp_infeasible"] is not None and r["wall_time"] > 0
        assert 0.0 < r["leash_r_min"] <= r["leash_r_max"]
        nfb = r["fallback_slack"] + r["fallback_baseline"]
        assert (r["first_fallback"] is None) == (r["last_fallback"] is None) == (nfb == 0)
        assert nfb == 0 or 0.0 <= r["first_fallback"] <= r["last_fallback"] <= r["sim_time"]
        if r["category"] == "ok":
            assert r["speed_dog"] is not None and r["speed_human"] is not None
    assert (out / "distributions.png").stat().st_size > 1000 and (out / "rates.png").stat().st_size > 1000
    assert sum(b["runs"] for b in s["by_density"]) == 20
    # the field's margin (runtime/passable.py), recomputed here from the row's obstacles
    from runtime.passable import PairLimits, margin

    assert sum(b["runs"] for b in s["by_field_margin"]) == 20
    r = rows[0]
    off = np.array([[0.32, 0.1575], [0.32, -0.1575], [-0.32, 0.1575], [-0.32, -0.1575], [0.0, 0.0897], [0.0, -0.0897]])
    x1 = max(o[0] for o in r["obstacles"]) + 5.0
    m = margin(r["obstacles"], off, 0.0, x1, 0.0, PairLimits(dx=0.2, half_width=1.2))
    assert r["field_passable"] == (r["field_margin"] is not None)
    assert (m is None) == (r["field_margin"] is None) and (m is None or abs(m - r["field_margin"]) <= 0.05)
    # the plan's predicted margin (obstacles plans with the person's lag; none where no path passes): binned
    planned = [r for r in rows if r["plan_margin"] is not None]
    assert planned and all(math.isfinite(r["plan_margin"]) for r in planned)
    bins = s["by_plan_margin"]
    assert sum(b["runs"] for b in bins) == len(planned)
    assert sum(b["collisions"] for b in bins) == sum(r["collision"] for r in planned)
    for b in bins:
        lo, hi = b["plan_margin"]
        assert b["runs"] == sum((lo is None or r["plan_margin"] >= lo) and (hi is None or r["plan_margin"] < hi)
                                for r in planned)
    # the straight start each plan keeps: obstacles.toml's 3 m, shortened to 2.5 or 2 m (plan_straight_min),
    # or none for a field with no path that starts straight (runtime/heading.py: the plan turns from the start)
    assert all(r["plan_straight"] in (3.0, 2.5, 2.0, 0.0) for r in planned), [r["plan_straight"] for r in planned]


def test_failing_runs_keep_their_run_folder(campaign):
    from runtime.log import SimulationLog

    out = campaign[0]
    rows = _rows(out)
    failing = [r for r in rows if r["category"] != "ok" or r["collision"]]
    assert failing, "this seed's 20 runs include falls; the kept-folder path must be exercised"
    assert json.loads((out / "summary.json").read_text())["failing_runs"] == [r["run"] for r in failing]
    kept = sorted(p.name for p in (out / "runs").iterdir())
    assert kept == [f"run_{r['run']:05d}" for r in failing]
    for r in failing:
        assert r["kept"] == f"runs/run_{r['run']:05d}"
        log = SimulationLog.load(out / r["kept"])
        assert log.status == r["status"] and log.reason == (r["reason"] or "")
        assert log.meta["campaign"]["seed"] == r["seed"]
        assert log.results["safety"]["violations"] == r["violations"]
        # the leash's shortest length (the person at the dog) is the log's, not the band's
        assert r["leash_r_min"] == pytest.approx(float(log.channels["leash/r"].min()), abs=1e-12)
    assert all(r["kept"] is None for r in rows if r not in failing)


def test_same_seed_same_row(campaign):
    """Re-running a run in this process (not on the cluster) gives its row again, to the last digit."""
    out = campaign[0]
    rows = _rows(out)
    cfg = json.loads((out / "campaign.json").read_text())
    st, _ = C._start(cfg)
    v = V.Variations.from_dict(cfg["variations"])
    picks = [next(r for r in rows if r["category"] != "ok"), next(r for r in rows if r["category"] == "ok")]
    for r in picks:
        task = {"run": r["run"], "seed": V.run_seed(cfg["seed"], r["run"]), "config": cfg, "keep": "none"}
        task["params"] = V.draw(v, task["seed"], st)
        res = C.execute(task)
        assert res["files"] == {}  # --keep none
        again = res["row"]
        again["kept"] = r["kept"]
        a, b = C.format_row(again), C.format_row(r)
        for col in C.VOLATILE:
            a.pop(col), b.pop(col)
        assert a == b


# ---------------------------------------------------------------------- regenerated plant variants
@pytest.fixture(scope="module")
def human_variant(tmp_path_factory):
    """One plant variant of the human (per-link masses / inertias, moved hand point), generated."""
    from runtime.model_variants import build_variants, load_variants
    from runtime.scenario import load_scenario

    out = tmp_path_factory.mktemp("variants")
    sc = load_scenario("human")
    assert build_variants(sc, 1, 5, out, 0.1, 0.05, quiet=True) == {"human": 1}
    record = json.loads((out / "variants.json").read_text())["human_v0"]
    return load_variants(out, {"human": "human_v0"})["human"], record, out


def test_variant_plant_is_the_perturbed_urdf(human_variant, human, rng):
    """The variant's dynamics are Pinocchio's of the perturbed URDF (not the nominal model's), its
    hand point moved by the recorded offset in the torso frame, its links scaled within +-10 %."""
    from oracle import Oracle

    model, record, out = human_variant
    factors = np.array(list(record["link_factors"].values()))
    assert np.all(np.abs(factors - 1) <= 0.1) and np.std(factors) > 0.01
    assert abs(model.info["mass"] - human.info["mass"]) > 0.05
    ora = Oracle(out / "human_v0.urdf", model.coordinates, model.info["frame_defs"])
    d = np.array(record["leash_offset"])
    assert np.all(np.abs(d) <= 0.05) and np.linalg.norm(d) > 1e-3
    for cset, feet in model.contact_sets.items():
        g = graph_from_sequence("a", [list(feet)], list(model.feet), cycle=False)
        q, dq = random_state(model, rng)
        u, F = rng.uniform(-20, 20, model.m), rng.uniform(-30, 30, 3)
        res = Plant("a", model, g).step(g.vertices[0], np.concatenate([q, dq]), u, F, 0.0, np.zeros((3, 2)))
        _, R, Jl, _ = ora.point("hand", q, dq)
        ddq_o, lam_o = ora.kkt_dynamics([model.feet[f] for f in feet], q, dq, model.input_matrix() @ u + Jl.T @ F)
        assert np.max(np.abs(res.lam_start - lam_o) / (1 + np.abs(lam_o)), initial=0.0) < 1e-8
        ddq, lam = model.dynamics(cset, q, dq, u, F)
        assert np.max(np.abs(ddq - ddq_o) / (1 + np.abs(ddq_o))) < 1e-8
        assert np.max(np.abs(ddq - human.dynamics(cset, q, dq, u, F)[0])) > 1e-3
        p_var, p_nom = model.frame_position("hand", q), human.frame_position("hand", q)
        torso = human.function("frame_rotations")(q)[:, 3 * human.frame_index("torso"):3 * human.frame_index("torso") + 3]
        assert np.allclose(p_var - p_nom, torso @ d, atol=1e-12)


def test_install_uses_the_variant_for_the_plant_and_the_leash(human_variant, human):
    """A leashed run with the human's variant: its plant steps with the variant, the leash is
    measured at the variant's hand point, the controllers keep the nominal model."""
    from runtime.scenario import build, load_scenario

    model, record, _ = human_variant
    b = build(load_scenario("leashed"))
    V.install(b, {"mass": {"human": 1.05}}, {"human": model})
    p = b.simulator.plants["human"]
    assert p.base.model is model and p.scale == 1.05
    assert b.controllers["human"].model.name == "human" and model.name == "human_v0"
    xd, xh = b.initial["dog"].x, b.initial["human"].x
    _, hand = b.leash.points(xd, xh)
    assert np.allclose(hand, model.frame_position("hand", xh[:human.n]), atol=1e-12)
    assert not np.allclose(hand, human.frame_position("hand", xh[:human.n]), atol=1e-4)
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, 0.3)
    assert log.status == "ok"


# ---------------------------------------------------------------------- an existing cluster
def test_scheduler_address_uses_an_existing_cluster(tmp_path):
    """--scheduler ADDRESS runs the campaign on a cluster that is already up (here a LocalCluster
    of this test), checks the workers' code version, and leaves the cluster running."""
    import logging

    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        out = tmp_path / "c"
        p = subprocess.run([sys.executable, "-m", "runtime.campaign", "--scheduler", cluster.scheduler_address,
                            "--runs", "2", "--duration", "1", "--out", str(out)],
                           cwd=REPO, capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, p.stderr
        assert "warning" not in p.stderr
        assert [r["run"] for r in C.read_rows(out / "runs.csv")] == [0, 1]
        with Client(cluster.scheduler_address) as c:  # still up, with its worker
            assert len(c.scheduler_info()["workers"]) == 1
    p = subprocess.run([sys.executable, "-m", "runtime.campaign", "--scheduler", "tcp://127.0.0.1:9", "--runs", "1",
                        "--duration", "1", "--out", str(tmp_path / "d")], cwd=REPO, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 2 and p.stderr.startswith("campaign: error: --scheduler tcp://127.0.0.1:9: cannot connect")


def test_a_partial_last_line_is_dropped(tmp_path):
    """A row cut by a hard kill mid-write is not a row: reading drops it, the writer rewrites the file."""
    row = {c: None for c in C.NAMES}
    row.update(run=0, seed=1, status="ok", category="ok", fall=False, collision=False, obstacles=[[1.0, 2.0, 0.1]])
    path = tmp_path / "runs.csv"
    C.write_rows(path, [row, {**row, "run": 1}])
    text = path.read_text()
    path.write_text(text + text.splitlines()[-1][:25])  # a third row cut short
    rows = C.read_rows(path)
    assert [r["run"] for r in rows] == [0, 1] and rows[0]["obstacles"] == [[1.0, 2.0, 0.1]]
    w = C.RowWriter(path, rows)
    w.add({**row, "run": 2})
    w.close()
    assert [r["run"] for r in C.read_rows(path)] == [0, 1, 2]
    assert path.read_text().count("\n") == 4


def test_wilson_interval_contains_its_rate_exactly_at_the_ends():
    """The rate plot's error bars are rate - lo, hi - rate: they must never be negative, also when
    every run (or none) fails (c + h rounds to just below 1 at k = n: a 20-run campaign that
    failed every run crashed the plot)."""
    from runtime.campaign_report import wilson

    for n in range(1, 120):
        for k in range(n + 1):
            lo, hi = wilson(k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0
        assert wilson(0, n)[0] == 0.0 and wilson(n, n)[1] == 1.0
