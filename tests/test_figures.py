"""`python -m runtime.figures` and `python -m runtime.snapshot`: the figures drawn from real (short)
runs, their numbers against the runs' summaries, the snapshot times against a brute-force search,
the Poincare plots against their JSON interface, run reuse by stamp, and clear skips."""
from __future__ import annotations

import json

import matplotlib.image
import numpy as np
import pytest
from matplotlib.colors import rgb_to_hsv
from test_animate import synthetic_run

from runtime import figures
from runtime.figures import FIGURES, FigureSkipped, Runs, fresh, main, simulation_job
from runtime.snapshot import choose_times, plot_snapshots


# ------------------------------------------------------------------ short real runs
@pytest.fixture(scope="module")
def short_runs(tmp_path_factory):
    """1.2 s of the obstacles scenario with and without the QP, also standing in for the unleashed
    and leashed runs (the figures only need their agents, leash and summaries)."""
    from runtime.simulate import main as simulate

    root = tmp_path_factory.mktemp("runs")
    for name, scenario in (("obstacles", "obstacles"), ("obstacles_noqp", str(figures.REPO / figures.RUNS[
            "obstacles_noqp"].scenario))):
        assert simulate(["--scenario", scenario, "--duration", "1.2", "--quiet", "--no-animate",
                         "--out", str(root / name)]) == 0
    for alias in ("unleashed", "leashed"):
        (root / alias).symlink_to(root / "obstacles")
    return root


def draw(key, runs_root, out, poincare=None):
    spec = FIGURES[key]
    return spec.draw(spec, Runs(runs_root, {}), out / spec.file, poincare)


@pytest.mark.filterwarnings("ignore:No artists with labels")
def test_run_figures_are_written_with_the_runs_numbers(short_runs, tmp_path):
    from runtime.log import SimulationLog

    summary = json.loads((short_runs / "obstacles" / "summary.json").read_text())
    noqp = json.loads((short_runs / "obstacles_noqp" / "summary.json").read_text())
    for key in ("3a", "3b", "3c", "4a", "4b"):
        measured, numbers = draw(key, short_runs, tmp_path)
        png = tmp_path / FIGURES[key].file
        assert png.stat().st_size > 20_000 and measured, key
        assert matplotlib.image.imread(png).shape[1] > 1000
    _, n3c = draw("3c", short_runs, tmp_path)
    assert n3c["qp"]["min_distance"] == summary["safety"]["min_distance"]
    assert n3c["no_qp"]["min_distance"] == noqp["safety"]["min_distance"]
    _, n3b = draw("3b", short_runs, tmp_path)
    assert n3b["band"] == [1.25, 1.75]
    _, n4a = draw("4a", short_runs, tmp_path)
    yaw = SimulationLog.load(short_runs / "obstacles").agents["dog"].coordinate("yaw")
    assert n4a["qp"]["max_abs_deg"] == pytest.approx(np.degrees(np.max(np.abs(yaw))))


def test_a_missing_scenario_run_or_poincare_output_is_skipped_with_the_reason(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(figures.RUNS, "dense", figures.RunSpec("dense", "no_such_scenario"))
    with pytest.raises(FigureSkipped, match="scenario 'no_such_scenario' is not available"):
        figures.scenario_hash(figures.RUNS["dense"])
    with pytest.raises(FigureSkipped, match="has no results"):
        Runs(tmp_path, {}).get("leashed")
    out = tmp_path / "figs"
    assert main(["--only", "4c,multipliers", "--out", str(out), "--runs", str(tmp_path / "runs"),
                 "--poincare-json", str(tmp_path / "absent.json"), "--quiet"]) == 0
    res = json.loads((out / "figures.json").read_text())
    assert res["4c"]["status"] == "skipped" and "no_such_scenario" in res["4c"]["reason"]
    assert res["multipliers"]["status"] == "skipped" and "Poincare JSON" in res["multipliers"]["reason"]
    table = (out / "README.md").read_text()
    assert "| 4c |" in table and "skipped:" in table
    assert "figures: 0 of 2 written" in capsys.readouterr().out
    assert main(["--only", "9z", "--out", str(out)]) == 2


def test_unknown_figure_is_a_one_line_error(capsys):
    assert main(["--only", "3a,nope"]) == 2
    assert capsys.readouterr().err.strip().startswith("figures: error: unknown figure(s) ['nope']; figures: 3a, 3b")


# ------------------------------------------------------------------ Poincare JSON interface
def poincare_json(path, rho=0.5):
    z = [[rho, 0.0], [0.1, 0.3], [0.1, -0.3], [-0.2, 0.0], [1.0, 0.0], [1.0, 0.0]]
    data = {"multipliers": z, "spectral_radius": rho,
            "kappa_sweep": [{"kappa_scale": s, "spectral_radius": rho + s ** 2, "multipliers": [[rho + s ** 2, 0.0]]}
                            for s in (0.0, 0.5, 1.0)]}
    path.write_text(json.dumps(data))
    return path


def test_poincare_figures_from_the_json_interface(tmp_path):
    src = poincare_json(tmp_path / "p.json")
    _, num = draw("multipliers", tmp_path, tmp_path, src)
    assert num["spectral_radius"] == 0.5 and num["inside"] == 4  # the two 1's are the invariant directions
    measured, num = draw("kappa", tmp_path, tmp_path, src)
    assert num["kappa_scale"] == [0.0, 0.5, 1.0] and num["spectral_radius"] == [0.5, 0.75, 1.5]
    assert "(below 1 at s = 0, 0.5)" in measured
    assert (tmp_path / "poincare_multipliers.png").exists() and (tmp_path / "kappa_sweep.png").exists()
    # a scale without a fixed point to 1e-6: its Jacobian at the best point is shown as such, with the residual
    data = json.loads(src.read_text())
    data["kappa_sweep"].insert(1, {"kappa_scale": 0.25, "spectral_radius": None, "multipliers": [],
                                   "fixed_point_residual": 5e-4, "unconverged_jacobian": {"spectral_radius": 0.97}})
    src.write_text(json.dumps(data))
    measured, num = draw("kappa", tmp_path, tmp_path, src)
    assert "fixed point (|P(x) - x| <= 1e-6) at s = 0, 0.5, 1" in measured
    assert "s = 0.25: 0.970 (5e-04 from a fixed point)" in measured
    assert num["spectral_radius_near_fixed_point"][1] == 0.97 and np.isnan(num["spectral_radius"][1])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"multipliers": []}))
    with pytest.raises(FigureSkipped, match="no 'spectral_radius'"):
        draw("multipliers", tmp_path, tmp_path, bad)
    bad.write_text(json.dumps({"multipliers": [], "spectral_radius": 0.1}))
    with pytest.raises(FigureSkipped, match="no 'kappa_sweep'"):
        draw("kappa", tmp_path, tmp_path, bad)


# ------------------------------------------------------------------ run reuse
def test_runs_are_reused_only_while_scenario_and_code_are_unchanged(tmp_path):
    toml = tmp_path / "tiny.toml"
    toml.write_text('extends = "drop"\nduration = 0.05\n')
    spec = figures.RunSpec("tiny", str(toml))
    job = simulation_job(spec, tmp_path / "runs", "code-1")
    assert not fresh(job.out, job.stamp)
    figures.run_jobs([job], 1, figures.Progress(1, "figures", enabled=False))
    assert job.error == "" and job.returncode == 0
    assert fresh(job.out, simulation_job(spec, tmp_path / "runs", "code-1").stamp)
    assert not fresh(job.out, simulation_job(spec, tmp_path / "runs", "code-2").stamp)  # code changed
    toml.write_text('extends = "drop"\nduration = 0.06\n')
    assert not fresh(job.out, simulation_job(spec, tmp_path / "runs", "code-1").stamp)  # scenario changed


def test_code_hash_ignores_the_plotting_modules():
    files = {p.relative_to(figures.REPO).as_posix() for g in figures.CODE_GLOBS for p in figures.REPO.glob(g)}
    assert "runtime/simulator.py" in files and "runtime/figures.py" in files
    assert "runtime/figures.py" in figures.PLOT_ONLY and "runtime/simulator.py" not in figures.PLOT_ONLY


# ------------------------------------------------------------------ snapshot
OBSTACLE = [2.0, 0.45, 0.05]


@pytest.fixture(scope="module")
def encounter(tmp_path_factory):
    """Dog and human walking along x at 1 m/s past an obstacle beside their path."""
    scenario = {"name": "encounter", "safety": {"obstacles": [OBSTACLE, [30.0, 5.0]], "h_min": 0.25}}
    pair = {"dog": ("vision60", 0.0, 0.45), "human": ("human", -1.6, None)}
    return synthetic_run(tmp_path_factory.mktemp("enc"), pair, duration=5.0, scenario=scenario)


def test_snapshot_times_bracket_each_agents_closest_approach(encounter):
    import generated

    from runtime.animate import load_run

    log, summary = load_run(encounter)
    moments, k = choose_times(log, summary)
    assert k == 0 and len(moments) == 5
    ts = [m.t for m in moments]
    assert ts == sorted(ts)
    closest = {}
    for n, a in log.agents.items():  # brute force over every tick
        model = generated.load(a.model)
        pts = model.info["critical_points"]
        d = [min(np.hypot(*(model.frame_position(p, q)[:2] - OBSTACLE[:2])) for p in pts) for q in a.q]
        closest[n] = log.t[int(np.argmin(d))]
    assert ts[1] == pytest.approx(closest["dog"], abs=0.011)  # sampled every 10 ticks
    assert ts[3] == pytest.approx(closest["human"], abs=0.011)
    assert ts[0] == pytest.approx(ts[1] - 1.0) and ts[4] == pytest.approx(ts[3] + 1.0)
    assert "dog closest" in moments[1].label and "human closest" in moments[3].label


def test_snapshot_png_shows_both_agents_in_every_panel(encounter, tmp_path):
    path, info = plot_snapshots(encounter, tmp_path / "snap.png")
    img = matplotlib.image.imread(path)[:, :, :3]
    hue, sat, val = np.moveaxis(rgb_to_hsv(img), -1, 0)
    hue = hue * 360
    h, w = hue.shape
    shirt = (hue > 18) & (hue < 40) & (sat > 0.7) & (val > 0.5)  # the human's orange shirt
    dog = ((hue > 285) & (hue < 315) | (hue > 235) & (hue < 245)) & (sat > 0.6)  # purple / blue legs of the dog
    top = slice(int(0.12 * h), int(0.62 * h))
    for i in range(5):
        cols = slice(i * w // 5, (i + 1) * w // 5)
        assert shirt[top, cols].sum() > 300, f"panel {i}: no human"
        assert dog[top, cols].sum() > 100, f"panel {i}: no dog"
    assert len(info["times"]) == 5


def test_snapshot_cli_errors_in_one_line(tmp_path, capsys):
    from runtime.snapshot import main as snapshot

    assert snapshot([str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == (f"snapshot: error: {tmp_path} has no log.npz; run python -m "
                                               "runtime.simulate first")
