"""`python -m runtime.figures` (= `make figures`): every figure of the paper's results into docs/figures/.

    python -m runtime.figures [--only 3a,3b,...] [--out docs/figures] [--runs out/figures] [--jobs 2]
                              [--rerun] [--poincare-json FILE] [--list]

Each figure comes from simulations of the committed gaits and controllers, kept in
RUNS/<name>/ (log.npz, summary.json, simulate.log, stamp.json).  A run is reused when its
stamp matches: the hash of its resolved scenario (every key, defaults filled in) and of the
code and data it depends on (runtime/, codegen/, urdf/, generated/gaits, generated/controllers;
the plotting modules excepted).  --rerun ignores the stamps.  Runs go in parallel subprocesses
(--jobs, default 2), each `python -m runtime.simulate ...`; a figure whose scenario does not
exist, or whose tool is missing, is skipped with the reason.

Besides the PNGs it writes OUT/figures.json (per figure: command, paper claim, what we
measure, the numbers, the runs they come from) and OUT/README.md (the same as a table).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from common.progress import Progress  # noqa: E402

from .log import SimulationLog  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "docs" / "figures"
DEFAULT_RUNS = REPO / "out" / "figures"
STEP = 10  # ticks between plotted samples (10 ms)
COLOURS = {"dog": "tab:blue", "human": "tab:red"}
# code and data a run depends on (hashed into its stamp); plotting-only modules are left out
CODE_GLOBS = ["runtime/**/*.py", "runtime/scenarios/**/*.toml", "codegen/**/*.py", "codegen/robots/*.toml",
              "urdf/*.urdf", "generated/gaits/*.json", "generated/controllers/*.json"]
PLOT_ONLY = {"runtime/figures.py", "runtime/snapshot.py", "runtime/animate.py", "runtime/plots.py"}


class FigureSkipped(Exception):
    """A figure that cannot be drawn now (missing scenario, tool or run); the message says why."""


# ====================================================================================== runs
@dataclass
class RunSpec:
    """A simulation a figure needs: `scenario` is a built-in name or a .toml path (from the repo)."""
    name: str
    scenario: str
    animate: bool = False

    def scenario_arg(self) -> str:
        p = REPO / self.scenario
        return str(p) if self.scenario.endswith(".toml") else self.scenario


RUNS = {r.name: r for r in [
    RunSpec("dog", "dog"),
    RunSpec("human", "human"),
    RunSpec("unleashed", "unleashed"),
    RunSpec("leashed", "leashed"),
    RunSpec("obstacles", "obstacles", animate=True),
    RunSpec("obstacles_noqp", "runtime/scenarios/figures/obstacles_noqp.toml"),
    RunSpec("dense", "dense"),
]}
# Theorem 1 (README "Theorem 1: the fixed point"): the complex map's defaults (scenario leashed_follow,
# natural grid, LM), each kappa scale after its own 600 s warm-up
POINCARE_CMD = ["-m", "runtime.poincare", "--complex", "--json", "--sweep", "0.25", "0.5", "0.75", "1",
                "--warmup", "600", "--newton", "6"]


def code_hash() -> str:
    h = hashlib.sha256()
    files = sorted({p for g in CODE_GLOBS for p in REPO.glob(g)})
    for p in files:
        rel = p.relative_to(REPO).as_posix()
        if rel in PLOT_ONLY or "__pycache__" in rel:
            continue
        h.update(rel.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def scenario_hash(spec: RunSpec) -> str:
    """Hash of the resolved scenario; FigureSkipped when the scenario does not exist."""
    from .scenario import ScenarioError, load_scenario

    try:
        sc = load_scenario(spec.scenario_arg())
    except ScenarioError as exc:
        raise FigureSkipped(f"scenario '{spec.scenario}' is not available ({exc})") from None
    d = sc.resolved()
    d.pop("source", None)  # an absolute path: the same scenario in another checkout
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


@dataclass
class Job:
    """One subprocess: a simulation (output folder `out`) or the Poincare analysis."""
    name: str
    cmd: list[str]
    out: Path
    stamp: dict
    stdout: Path
    stderr: Path | None = None  # None: merged into stdout
    result: Path | None = None  # a file the job must produce
    proc: subprocess.Popen | None = None
    returncode: int | None = None
    error: str = ""

    def start(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "stamp.json").unlink(missing_ok=True)  # valid again only once this job has succeeded
        out = open(self.stdout, "w")
        err = open(self.stderr, "w") if self.stderr else subprocess.STDOUT
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(self.cmd, cwd=REPO, stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=env)
        out.close()
        if self.stderr:
            err.close()

    def progress(self) -> str:
        """The child's latest progress, from its plain progress lines ('obstacles 40 %', 'poincare 85 maps')."""
        try:
            text = (self.stderr or self.stdout).read_text(errors="replace")[-4000:]
        except OSError:
            return self.name
        pct = re.findall(r"\(\s*(\d+) %\)", text)
        maps = re.findall(r"(\d+) return maps", text)
        return f"{self.name} {pct[-1]} %" if pct else f"{self.name} {maps[-1]} maps" if maps else self.name


def fresh(out: Path, stamp: dict, result: str = "summary.json") -> bool:
    f = out / "stamp.json"
    if not (f.is_file() and (out / result).is_file()):
        return False
    try:
        old = json.loads(f.read_text())
    except json.JSONDecodeError:
        return False
    return all(old.get(k) == v for k, v in stamp.items())


def simulation_job(spec: RunSpec, runs: Path, code: str) -> Job:
    out = runs / spec.name
    cmd = [sys.executable, "-m", "runtime.simulate", "--scenario", spec.scenario_arg(), "--out", str(out)]
    if not spec.animate:
        cmd.append("--no-animate")
    stamp = {"scenario": scenario_hash(spec), "code": code}
    return Job(spec.name, cmd, out, stamp, out / "simulate.log")


def poincare_job(runs: Path, code: str) -> Job:
    out = runs / "poincare"
    return Job("poincare", [sys.executable, *POINCARE_CMD], out, {"code": code, "command": " ".join(POINCARE_CMD)},
               out / "poincare.json.part", out / "poincare.log", out / "poincare.json")


def finish(job: Job) -> None:
    """Record a finished job: its stamp when it produced its result, else the reason."""
    job.returncode = job.proc.returncode
    if job.result is not None:  # the Poincare JSON: valid JSON on stdout and exit 0
        try:
            json.loads(job.stdout.read_text())
            ok = job.returncode == 0
        except (OSError, json.JSONDecodeError):
            ok = False
        if ok:
            job.stdout.replace(job.result)
        else:
            err = job.stderr.read_text(errors="replace").strip().splitlines() if job.stderr else []
            lines = [ln for ln in err if "error" in ln.lower()] or err[-1:] or [f"exit status {job.returncode}"]
            job.error = (f"`python {' '.join(POINCARE_CMD)}` failed (exit {job.returncode}: {lines[-1].strip()}); "
                         "--poincare-json FILE uses an existing output")
            return
    elif job.returncode not in (0, 1) or not (job.out / "summary.json").is_file():  # 1: the run stopped early
        tail = job.stdout.read_text(errors="replace").strip().splitlines()[-1:] or ["no output"]
        job.error = f"simulation {job.name} failed (exit {job.returncode}): {tail[0]}"
        return
    (job.out / "stamp.json").write_text(json.dumps({**job.stamp, "returncode": job.returncode,
                                                    "command": " ".join(job.cmd[1:])}, indent=1) + "\n")


def run_jobs(jobs: list[Job], n_parallel: int, bar: Progress) -> None:
    """Run the jobs, at most n_parallel at a time, advancing `bar` by one per finished job."""
    pending, running = list(jobs), []
    while pending or running:
        while pending and len(running) < n_parallel:
            job = pending.pop(0)
            job.start()
            running.append(job)
        for job in list(running):
            if job.proc.poll() is not None:
                running.remove(job)
                finish(job)
                where = job.out.relative_to(REPO) if job.out.is_relative_to(REPO) else job.out
                bar.write(f"figures: {job.name}: {job.error or f'done ({where})'}")
                bar.update(1)
        bar.update(0, lambda: ("running " + ", ".join(j.progress() for j in running)) if running else "")
        time.sleep(0.5)


# ====================================================================================== data
class Runs:
    """Loaded runs (log, summary) by name, cached; FigureSkipped with the reason for a missing one."""

    def __init__(self, root: Path, missing: dict[str, str]) -> None:
        self.root, self.missing, self._cache = root, missing, {}

    def dir(self, name: str) -> Path:
        if name in self.missing:
            raise FigureSkipped(self.missing[name])
        return self.root / name

    def get(self, name: str) -> tuple[SimulationLog, dict]:
        if name not in self._cache:
            d = self.dir(name)
            if not (d / "summary.json").is_file():
                raise FigureSkipped(f"run {name} has no results in {d}")
            self._cache[name] = (SimulationLog.load(d), json.loads((d / "summary.json").read_text()))
        return self._cache[name]


def com_path(log: SimulationLog, agent: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, COM) every STEP ticks of an agent (finite ticks only)."""
    import generated

    a = log.agents[agent]
    model = generated.load(a.model)
    idx = np.arange(0, len(log.t), STEP)
    idx = idx[np.all(np.isfinite(a.q[idx]), axis=1)]
    return log.t[idx], np.array([model.center_of_mass(a.q[k]) for k in idx])


def point_tracks(log: SimulationLog, agent: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(t, (N, P, 2) xy of the agent's critical points (hips), their names) every STEP ticks."""
    import generated

    a = log.agents[agent]
    model = generated.load(a.model)
    names = list(model.info.get("critical_points") or [])
    fi = [model.frame_index(f) for f in names]
    P = model.function("frame_positions", private=True)
    idx = np.arange(0, len(log.t), STEP)
    idx = idx[np.all(np.isfinite(a.q[idx]), axis=1)]
    return log.t[idx], np.array([P(a.q[k])[:2, fi].T for k in idx]).reshape(len(idx), len(fi), 2), names


def moving_average(t: np.ndarray, y: np.ndarray, window: float) -> np.ndarray:
    """Centred moving average of y over `window` seconds (NaN where the window does not fit)."""
    n = max(1, int(round(window / float(np.median(np.diff(t))))))
    out = np.full(len(y), np.nan)
    if len(y) >= n:
        c = np.cumsum(np.insert(y, 0, 0.0))
        out[n // 2:n // 2 + len(y) - n + 1] = (c[n:] - c[:-n]) / n
    return out


def window_speed(t: np.ndarray, com: np.ndarray, window: float) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal COM speed over the trailing `window` seconds: (t, |com(t) - com(t - window)| / window)."""
    n = max(1, int(round(window / float(np.median(np.diff(t))))))
    if len(t) <= n:
        return t[:0], t[:0]
    return t[n:], np.linalg.norm(com[n:, :2] - com[:-n, :2], axis=1) / (t[n:] - t[:-n])


def get(d: dict, *path: str) -> float:
    """A number from a nested summary entry; NaN when the run was too short to have it."""
    for k in path:
        d = d.get(k) if isinstance(d, dict) else None
    return float(d) if isinstance(d, (int, float)) else float("nan")


def stride_time(summary: dict, agent: str) -> float:
    return float(summary["diagnostics"]["controller"][agent]["walk"].get("stride_time", 1.2))


def designed_speed(summary: dict, agent: str) -> float | None:
    from .gait import load_gait

    sc = summary.get("scenario")
    gait = sc.get("agents", {}).get(agent, {}).get("gait") if isinstance(sc, dict) else None
    return float(load_gait(gait).speed) if gait else None


def status_note(summary: dict) -> str:
    return "" if summary.get("status", "ok") == "ok" else f" [STOPPED: {summary.get('reason', '')}]"


def title(fig, key: str, what: str, paper: str, measured: str) -> None:
    """Three parts: what the figure is, what the paper claims, what we measure (wrapped to the width)."""
    width = int(fig.get_figwidth() * 11.5)
    head = f"Fig. {key}: {what}" if key[0].isdigit() else f"Theorem 1 ({key}, not a figure of the paper): {what}"
    fig.suptitle("\n".join([textwrap.fill(head, width), textwrap.fill(f"Paper: {paper}", width),
                            textwrap.fill(f"Measured: {measured}", width)]), fontsize=10, x=0.01, ha="left")


def subplots(*args, **kw):
    """plt.subplots with constrained layout (room for the multi-line title)."""
    return plt.subplots(*args, layout="constrained", **kw)


def save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def stretched_y(ax, lo: float, hi: float, minimum: float = 0.5) -> None:
    mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo), minimum / 2)
    ax.set_ylim(mid - 1.1 * half, mid + 1.1 * half)


# ====================================================================================== figures
@dataclass
class FigureSpec:
    key: str
    file: str
    what: str
    paper: str
    runs: list[str] = field(default_factory=list)
    poincare: bool = False
    draw: Callable | None = None  # (spec, runs, out path, poincare json) -> (measured text, numbers)

    def command(self) -> str:
        parts = []
        for r in self.runs:
            s = RUNS[r].scenario
            parts.append(f"python -m runtime.simulate --scenario {s}")
        if self.poincare:
            parts.append("python " + " ".join(POINCARE_CMD))
        return "; ".join(parts) or "-"


def fig_3a(spec: FigureSpec, runs: Runs, out: Path, _) -> tuple[str, dict]:
    log, s = runs.get("unleashed")
    fig, ax = subplots(1, 2, figsize=(14, 5.2))
    num = {}
    for n in log.agents:
        t, com = com_path(log, n)
        ax[0].plot(com[:, 0], com[:, 1], color=COLOURS.get(n), label=f"{n} COM")
        yaw = np.degrees(log.agents[n].coordinate("yaw"))
        T = stride_time(s, n)
        ax[1].plot(log.t, yaw, color=COLOURS.get(n), lw=0.6, alpha=0.45)
        ax[1].plot(log.t, moving_average(log.t, yaw, T), color=COLOURS.get(n), lw=1.8,
                   label=f"{n} yaw, stride average ({T:g} s)")
        w = ("diagnostics", "controller", n, "walk")
        num[n] = {"yaw_start_deg": get(s, *w, "yaw_start_deg"), "yaw_last_stride_deg": get(s, *w, "yaw_last_stride_deg"),
                  "speed_last_5s": get(s, "walk_last_5s", n, "speed"),
                  "direction_last_5s_deg": get(s, "walk_last_5s", n, "direction_deg")}
    ax[0].set(xlabel="x (m)", ylabel="y (m)", title="COM paths in the xy plane (y stretched)")
    ax[1].axhline(0, color="k", lw=0.6)
    ax[1].set(xlabel="t (s)", ylabel="yaw (deg)", title="yaw (thin: raw, thick: stride average)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    d, h = num.get("dog", {}), num.get("human", {})
    measured = (f"dog yaw {d['yaw_start_deg']:.2f} -> {d['yaw_last_stride_deg']:.3f} deg (last-stride average), "
                f"{d['speed_last_5s']:.3f} m/s along {d['direction_last_5s_deg']:.2f} deg; human yaw "
                f"{h['yaw_start_deg']:.2f} -> {h['yaw_last_stride_deg']:.2f} deg (settles off zero: neutral), "
                f"{h['speed_last_5s']:.3f} m/s along {h['direction_last_5s_deg']:.2f} deg{status_note(s)}")
    title(fig, "3a", spec.what, spec.paper, measured)
    save(fig, out)
    return measured, num


def fig_3b(spec: FigureSpec, runs: Runs, out: Path, _) -> tuple[str, dict]:
    log, s = runs.get("leashed")
    if "leash" not in s or "leash/r" not in log.channels:
        raise FigureSkipped("the leashed run has no leash")
    fig, ax = subplots(3, 2, figsize=(14, 11))
    T = 1.2  # the common period N^d T^d = N^h T^h
    for n in log.agents:
        t, com = com_path(log, n)
        ax[0, 0].plot(com[:, 0], com[:, 1], color=COLOURS.get(n), label=f"{n} COM")
        tv, v = window_speed(t, com, T)
        ax[1, 1].plot(tv, v, color=COLOURS.get(n), label=f"{n} ({T:g} s average)")
        vd = designed_speed(s, n)
        if vd:
            ax[1, 1].axhline(vd, color=COLOURS.get(n), ls=":", lw=1, label=f"{n} unleashed gait {vd:g} m/s")
    band = s["leash"]["band"]
    r = log.channels["leash/r"]
    ax[0, 1].axhspan(*band, color="tab:green", alpha=0.15, label=f"safe zone [{band[0]:g}, {band[1]:g}] m")
    ax[0, 1].plot(log.t, r, color="k", lw=0.9, label="r")
    ax[1, 0].plot(log.t, np.degrees(log.channels["leash/theta"]), color="k", lw=0.8, label="theta")
    ax[1, 0].axhline(0, color="0.5", lw=0.6)
    yaw = np.degrees(log.agents["human"].coordinate("yaw"))
    ax[2, 0].plot(log.t, yaw, color=COLOURS["human"], lw=0.6, alpha=0.45, label="human yaw")
    ax[2, 0].plot(log.t, moving_average(log.t, yaw, stride_time(s, "human")), color=COLOURS["human"], lw=1.8,
                  label="stride average")
    ax[2, 0].axhline(0, color="0.5", lw=0.6)
    Fn = np.linalg.norm(log.F, axis=1)
    ax[2, 1].plot(log.t, Fn, color="tab:purple", lw=0.7, label="|F|")
    ax[2, 1].plot(log.t, moving_average(log.t, Fn, T), color="k", lw=1.5, label=f"{T:g} s average")
    labels = [("x (m)", "y (m)", "COM paths (y stretched)"), ("t (s)", "r (m)", "leash length r (hand to head, horizontal)"),
              ("t (s)", "theta (deg)", "leash angle theta"), ("t (s)", "speed (m/s)", "horizontal COM speeds"),
              ("t (s)", "yaw (deg)", "the human's yaw"), ("t (s)", "|F| (N)", "leash force |F|")]
    for a, (xl, yl, tl) in zip(ax.ravel(), labels):
        a.set(xlabel=xl, ylabel=yl, title=tl)
        a.grid(alpha=0.3)
        a.legend(fontsize=8, loc="best")
    L = ("leash", "last_5s")
    num = {"speed_last_5s": {n: get(s, "walk_last_5s", n, "speed") for n in log.agents},
           "direction_last_5s_deg": {n: get(s, "walk_last_5s", n, "direction_deg") for n in log.agents},
           "human_heading_last_5s_deg": get(s, "walk_last_5s", "human", "heading_deg"),
           "r_last_5s": [get(s, *L, "r_min"), get(s, *L, "r_max")], "band": band,
           "beyond_band_last_5s": get(s, *L, "distance_outside_band_max"),
           "F_mean_last_5s": get(s, *L, "F_mean"), "theta_mean_last_5s_deg": get(s, *L, "theta_mean_deg"),
           "human_yaw_first_stride_deg": get(s, "diagnostics", "controller", "human", "walk", "yaw_first_stride_deg")}
    v = num["speed_last_5s"]
    measured = (f"last 5 s: speeds dog {v['dog']:.3f}, human {v['human']:.3f} m/s (common speed; unleashed gaits "
                f"1.2 / 1.1 m/s); the human's stride-averaged yaw {num['human_yaw_first_stride_deg']:.2f} deg in the "
                f"first stride -> {num['human_heading_last_5s_deg']:.2f} deg; r in [{num['r_last_5s'][0]:.3f}, "
                f"{num['r_last_5s'][1]:.3f}] m, up to {100 * num['beyond_band_last_5s']:.1f} cm beyond the band (the "
                f"radial spring pulls only outside it); mean |F| {num['F_mean_last_5s']:.1f} N{status_note(s)}")
    title(fig, "3b", spec.what, spec.paper, measured)
    save(fig, out)
    return measured, num


def _safety_numbers(s: dict) -> dict:
    sf = s.get("safety") or {}
    return {"min_distance": sf.get("min_distance"), "h_min": sf.get("h_min"), "violation_ticks": sf.get("violations"),
            "first_violation": sf.get("first_violation"), "closest": sf.get("closest")}


def _draw_obstacle_run(ax, log: SimulationLog, s: dict, label: str) -> None:
    from matplotlib.patches import Circle

    from .animate import obstacles

    obs = obstacles(s)
    for o in obs:
        ax.add_patch(Circle((o.x, o.y), o.safety_radius, fc="#ffd633", ec="#b38f00", alpha=0.45, lw=0.8))
        ax.plot(o.x, o.y, "k.", ms=3)
    lo, hi = [], []
    for n in log.agents:
        t, com = com_path(log, n)
        ax.plot(com[:, 0], com[:, 1], color=COLOURS.get(n), lw=1.6, label=f"{n} COM")
        _, pts, names = point_tracks(log, n)
        for j in range(pts.shape[1]):
            ax.plot(pts[:, j, 0], pts[:, j, 1], color=COLOURS.get(n), lw=0.5, alpha=0.5,
                    label=f"{n} hips (critical points)" if j == 0 else None)
        lo.append(np.min(pts[:, :, 1]))
        hi.append(np.max(pts[:, :, 1]))
    c = (s.get("safety") or {}).get("closest") or {}
    if c.get("agent"):
        k = int(np.argmin(np.abs(log.t - c["time"])))
        import generated

        a = log.agents[c["agent"]]
        p = generated.load(a.model).frame_position(c["point"], a.q[k])
        ax.plot(p[0], p[1], "kx", ms=8, mew=2, label=f"closest: {c['agent']} {c['point']}, {c['distance']:.3f} m "
                f"at t = {c['time']:.1f} s")
    y = [o.y for o in obs]
    stretched_y(ax, min(lo + [v - 0.3 for v in y]), max(hi + [v + 0.3 for v in y]), 1.0)
    ax.set(xlabel="x (m)", ylabel="y (m)", title=label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, loc="upper left", ncol=3)


def fig_3c(spec: FigureSpec, runs: Runs, out: Path, _) -> tuple[str, dict]:
    (lq, sq), (ln, sn) = runs.get("obstacles"), runs.get("obstacles_noqp")
    fig, ax = subplots(2, 1, figsize=(15, 8.5), sharex=True)
    q, nq = _safety_numbers(sq), _safety_numbers(sn)
    _draw_obstacle_run(ax[0], lq, sq, f"with the safety layer (heading CBF + ECBF-QP): smallest hip-to-obstacle-edge "
                       f"distance {q['min_distance']:.3f} m, {q['violation_ticks']} ticks inside h_min = {q['h_min']:g} m")
    _draw_obstacle_run(ax[1], ln, sn, f"without the QP ([safety] qp = false): smallest distance {nq['min_distance']:.3f} m, "
                       f"{nq['violation_ticks']} ticks inside h_min")
    ax[0].set_xlabel("")
    human_y = {}
    for name, (lg, _) in (("qp", (lq, sq)), ("no_qp", (ln, sn))):
        _, com = com_path(lg, "human")
        human_y[name] = [float(com[:, 1].min()), float(com[:, 1].max())]
    num = {"qp": q, "no_qp": nq, "human_com_y_range": human_y}
    measured = (f"with the safety layer the hips stay {q['min_distance']:.3f} m >= h_min = {q['h_min']:g} m from every "
                f"obstacle edge ({q['violation_ticks']} ticks inside); without the QP they come to "
                f"{nq['min_distance']:.3f} m ({nq['violation_ticks']} ticks inside h_min). Human COM y in "
                f"[{human_y['qp'][0]:.2f}, {human_y['qp'][1]:.2f}] m with, [{human_y['no_qp'][0]:.2f}, "
                f"{human_y['no_qp'][1]:.2f}] m without the QP. Circles: obstacle radius + h_min, drawn to scale on "
                f"stretched y axes{status_note(sq)}{status_note(sn)}")
    title(fig, "3c", spec.what, spec.paper, measured)
    save(fig, out)
    return measured, num


def _passages(ax, log: SimulationLog, s: dict) -> None:
    """Shade the times when the dog's COM is within 1 m (in x) of an obstacle."""
    from .animate import obstacles

    t, com = com_path(log, "dog")
    near = np.zeros(len(t), dtype=bool)
    for o in obstacles(s):
        near |= np.abs(com[:, 0] - o.x) < 1.0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], near.astype(int), [0]])))
    for i, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
        ax.axvspan(t[a], t[b - 1], color="#ffd633", alpha=0.3, lw=0,
                   label="the dog within 1 m (in x) of an obstacle" if i == 0 else None)


def fig_4(coordinate: str) -> Callable:
    def draw(spec: FigureSpec, runs: Runs, out: Path, _) -> tuple[str, dict]:
        (lq, sq), (ln, sn) = runs.get("obstacles"), runs.get("obstacles_noqp")
        T = stride_time(sq, "dog")
        fig, ax = subplots(2, 1, figsize=(14, 8), sharex=True)
        num = {}
        for a in ax:
            _passages(a, lq, sq)
        for lg, label, colour in ((ln, "without the QP", "0.5"), (lq, "with the safety layer", COLOURS["dog"])):
            y = np.degrees(lg.agents["dog"].coordinate(coordinate))
            avg = moving_average(lg.t, y, T)
            ax[0].plot(lg.t, y, color=colour, lw=0.6, label=f"{label}")
            ax[1].plot(lg.t, avg, color=colour, lw=1.6, label=f"{label}")
            num["qp" if lg is lq else "no_qp"] = {"max_abs_deg": float(np.nanmax(np.abs(y))),
                                                  "stride_average_max_abs_deg": float(np.nanmax(np.abs(avg)))}
        if coordinate == "yaw" and "safety/psi_ref" in lq.channels:
            for a in ax:
                a.plot(lq.t, np.degrees(lq.channels["safety/psi_ref"]), "k--", lw=1.0,
                       label="psi_ref of the heading layer (reference of the yaw output)")
        ax[0].set(ylabel=f"{coordinate} (deg)", title=f"the dog's {coordinate} (raw: it oscillates with the trot)")
        ax[1].set(xlabel="t (s)", ylabel=f"{coordinate}, {T:g} s average (deg)",
                  title=f"the dog's {coordinate} averaged over a trot stride ({T:g} s)")
        for a in ax:
            a.axhline(0, color="k", lw=0.5)
            a.grid(alpha=0.3)
        ax[1].legend(fontsize=8, loc="upper right", framealpha=0.95)  # the same lines in both panels
        a, b = num["qp"], num["no_qp"]
        measured = (f"stride-averaged |{coordinate}| up to {a['stride_average_max_abs_deg']:.2f} deg with the safety "
                    f"layer against {b['stride_average_max_abs_deg']:.2f} deg without it (raw: {a['max_abs_deg']:.2f} / "
                    f"{b['max_abs_deg']:.2f} deg){status_note(sq)}")
        title(fig, spec.key, spec.what, spec.paper, measured)
        save(fig, out)
        return measured, num
    return draw


def fig_obstacle_paths(run: str) -> Callable:
    """COM paths among the obstacles of one run (any scenario with [safety] obstacles), e.g. 4c."""
    def draw(spec: FigureSpec, runs: Runs, out: Path, _) -> tuple[str, dict]:
        log, s = runs.get(run)
        fig, ax = subplots(figsize=(15, 5.5))
        q = _safety_numbers(s)
        if q["min_distance"] is None:
            raise FigureSkipped(f"run {run} has no [safety] obstacles")
        _draw_obstacle_run(ax, log, s, f"scenario {run}")
        measured = (f"smallest hip-to-obstacle-edge distance {q['min_distance']:.3f} m (h_min {q['h_min']:g} m), "
                    f"{q['violation_ticks']} ticks inside h_min{status_note(s)}")
        title(fig, spec.key, spec.what, spec.paper, measured)
        save(fig, out)
        return measured, q
    return draw


def fig_5(spec: FigureSpec, runs: Runs, out: Path, _) -> tuple[str, dict]:
    from .snapshot import plot_snapshots

    _, s = runs.get("obstacles")
    _, info = plot_snapshots(runs.dir("obstacles"), out, claim=f"Paper: {spec.paper}")
    sf = s.get("safety") or {}
    measured = (f"moments chosen from the run: t = {', '.join(f'{t:.2f}' for t in info['times'])} s around obstacle "
                f"{info['obstacle']} (the one that comes closest); {'; '.join(x for x in info['labels'] if x)}; "
                f"smallest distance over the run {sf.get('min_distance', float('nan')):.3f} m")
    return measured, info


def fig_walk(run: str) -> Callable:
    """The walk plot of a single-agent scenario (runtime/plots.py: plot_walk), as the simulate CLI draws it."""
    def draw(spec: FigureSpec, runs: Runs, out: Path, _) -> tuple[str, dict]:
        from .plots import plot_walk

        log, s = runs.get(run)
        out.parent.mkdir(parents=True, exist_ok=True)
        plot_walk(log, out, f"{run}: {s.get('description', '')}")
        w = {k: get(s, "diagnostics", "controller", run if run in log.agents else next(iter(log.agents)), "walk", k)
             for k in ("yaw_start_deg", "yaw_last_stride_deg", "speed_last_strides", "heading_last_strides_deg")}
        measured = (f"yaw {w['yaw_start_deg']:.2f} deg at the start -> {w['yaw_last_stride_deg']:.2f} deg (last-stride "
                    f"average); {w['speed_last_strides']:.3f} m/s along {w['heading_last_strides_deg']:.2f} deg over the "
                    f"last strides{status_note(s)}")
        return measured, w
    return draw


# ---------------------------------------------------------------------------------- Poincare
def read_poincare(path: Path) -> dict:
    """The JSON of `python -m runtime.poincare --complex --json`, checked."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise FigureSkipped(f"{path}: not readable JSON ({exc})") from None
    for k in ("multipliers", "spectral_radius"):
        if k not in data:
            raise FigureSkipped(f"{path}: no '{k}' (expected keys: multipliers, spectral_radius, kappa_sweep)")
    return data


def _unleashed_multipliers() -> dict[str, np.ndarray]:
    """The dog's and the person's own (unleashed) Poincare multipliers, restricted (runtime.poincare)."""
    from .poincare import analyse, setup

    out = {}
    for agent in ("dog", "human"):
        rm, gait = setup(agent)
        res = analyse(rm, gait.state(0), log=lambda *a: None)
        out[agent] = np.array([[z.real, z.imag] for z in res.multipliers])
    return out


def _unit_circle(ax) -> None:
    a = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(a), np.sin(a), "k-", lw=0.8, label="unit circle")
    ax.axhline(0, color="0.6", lw=0.5)
    ax.axvline(0, color="0.6", lw=0.5)
    ax.set_aspect("equal")
    ax.set(xlabel="Re", ylabel="Im")
    ax.grid(alpha=0.3)


def plot_multipliers(path: Path, out: Path, spec: FigureSpec) -> tuple[str, dict]:
    """Multipliers of the complex (leashed) return map in the complex plane (Theorem 1)."""
    data = read_poincare(path)
    if data["spectral_radius"] is None:  # no fixed point of the complex map: show what exists
        fig, ax = subplots(figsize=(8, 8.6))
        _unit_circle(ax)
        marks = {"dog": ("x", "tab:blue"), "human": ("+", "tab:orange")}
        numbers = {}
        for agent, z in _unleashed_multipliers().items():
            m, c = marks[agent]
            ax.plot(z[:, 0], z[:, 1], m, color=c, ms=9, mew=1.5,
                    label=f"{agent}, unleashed (rho {np.hypot(z[:, 0], z[:, 1]).max():.3f})")
            numbers[agent] = z.tolist()
        ax.legend(fontsize=8, loc="lower left")
        measured = ("no period-one fixed point of the leashed complex map: " + str(data.get("reason", ""))[:160]
                    + "; shown: each agent's own multipliers (inside the unit circle)")
        title(fig, spec.key, spec.what, spec.paper, measured)
        save(fig, out)
        return measured, {"complex": {"period_one": False, "reason": data.get("reason")}, "unleashed": numbers}
    z = np.array(data["multipliers"], dtype=float).reshape(-1, 2)
    rho = float(data["spectral_radius"])
    fig, ax = subplots(figsize=(8, 8.6))
    _unit_circle(ax)
    a = np.linspace(0, 2 * np.pi, 400)
    ax.plot(rho * np.cos(a), rho * np.sin(a), "b--", lw=0.8, label=f"spectral radius {rho:.3f}")
    trivial = np.isclose(z[:, 0], 1.0, atol=1e-9) & np.isclose(z[:, 1], 0.0, atol=1e-9)
    ax.plot(z[~trivial, 0], z[~trivial, 1], "x", color="tab:red", ms=8, mew=1.5, label=f"{np.sum(~trivial)} multipliers")
    if trivial.any():
        ax.plot([1.0], [0.0], "o", mfc="none", color="k", ms=10, label=f"{np.sum(trivial)} x 1 (invariant directions)")
    ax.legend(fontsize=8, loc="lower left")
    inside = int(np.sum(np.hypot(z[~trivial, 0], z[~trivial, 1]) < 1))
    measured = f"spectral radius {rho:.4f}; {inside} of {int(np.sum(~trivial))} non-trivial multipliers inside the unit circle"
    title(fig, spec.key, spec.what, spec.paper, measured)
    save(fig, out)
    return measured, {"spectral_radius": rho, "multipliers": z.tolist(), "inside": inside}


def plot_kappa_sweep(path: Path, out: Path, spec: FigureSpec) -> tuple[str, dict]:
    """Spectral radius of the complex return map against the leash gain scale kappa (Theorem 1)."""
    data = read_poincare(path)
    sweep = data.get("kappa_sweep")
    if not sweep:
        raise FigureSkipped(f"{path}: no 'kappa_sweep'")
    sweep = sorted(sweep, key=lambda r: r["kappa_scale"])
    s = np.array([r["kappa_scale"] for r in sweep], dtype=float)
    rho = np.array([r["spectral_radius"] if r.get("spectral_radius") is not None else np.nan for r in sweep], dtype=float)
    if np.all(np.isnan(rho)):  # no fixed point at any scale: what the sweep did find
        fig, ax = subplots(1, 2, figsize=(14, 6))
        drift = [r.get("relative_phase_drift_per_human_stride") or np.nan for r in sweep]
        res = [r.get("fixed_point_residual") or np.nan for r in sweep]
        ratio = [r.get("dog_strides_per_human_stride") or np.nan for r in sweep]
        ax[0].plot(s, drift, "o-", label="relative phase drift per human stride (strides)")
        ax[0].axhline(0, color="k", lw=0.6)
        ax[0].plot(s, np.array(ratio) - 3.0, "s--", label="dog strides per human stride - 3")
        ax[0].set(xlabel="kappa scale s (leash gains x s)", title="the phase lock (stride synchronisation on)")
        ax[1].semilogy(s, res, "o-", color="tab:red", label="|P(x) - x| after iteration and Newton")
        ax[1].axhline(1e-6, color="k", lw=0.8, ls="--", label="1e-6 (a fixed point)")
        ax[1].set(xlabel="kappa scale s", title="fixed-point residual of the complex map")
        for a in ax:
            a.grid(alpha=0.3)
            a.legend(fontsize=8)
        measured = (f"no fixed point at any s in [{s.min():g}, {s.max():g}] (residual "
                    f"{np.nanmin(res):.2g} to {np.nanmax(res):.2g}); the 3:1 phase lock holds (drift "
                    f"{np.nanmax(np.abs(drift)):.1e} stride per stride at most)")
        title(fig, spec.key, spec.what, spec.paper, measured)
        save(fig, out)
        return measured, {"kappa_scale": s.tolist(), "fixed_point_residual": res, "drift": drift}
    near = np.array([r["unconverged_jacobian"]["spectral_radius"] if np.isnan(v) and r.get("unconverged_jacobian")
                     else np.nan for r, v in zip(sweep, rho)], dtype=float)
    res = np.array([r.get("fixed_point_residual") or np.nan for r in sweep], dtype=float)
    fig, ax = subplots(1, 2, figsize=(14, 6))
    ax[0].plot(s, rho, "o-", color="tab:blue", label="spectral radius of the complex map at its fixed point")
    if not np.all(np.isnan(near)):  # the scales where no fixed point to 1e-6 was reached: the Jacobian there
        ax[0].plot(s, near, "o", mfc="none", color="tab:blue",
                   label="the Jacobian's at the best point found (no fixed point to 1e-6; |P(x) - x| beside it)")
        for a, v, r in zip(s, near, res):
            if not np.isnan(v):
                ax[0].annotate(f"{r:.0e}", (a, v), textcoords="offset points", xytext=(5, -3), fontsize=7)
    ax[0].axhline(1.0, color="k", lw=0.8, ls="--", label="1 (stability limit)")
    ax[0].set(xlabel="kappa scale s (kappa = s kappa_0; s = 1: the scenario's leash gains)",
              ylabel="spectral radius", title="spectral radius against the leash gains")
    ax[0].grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    _unit_circle(ax[1])
    cmap = plt.get_cmap("viridis")
    for i, r in enumerate(sweep):
        z = np.array(r.get("multipliers") or [], dtype=float).reshape(-1, 2)
        colour = cmap(i / max(len(sweep) - 1, 1))
        ax[1].plot(z[:, 0], z[:, 1], "x", color=colour, ms=6, label=f"s = {r['kappa_scale']:g}")
    ax[1].legend(fontsize=7, loc="lower left", ncol=2)
    ax[1].set_title("multipliers per kappa scale")
    stable = s[rho < 1]
    fixed = s[~np.isnan(rho)]
    measured = (f"fixed point (|P(x) - x| <= 1e-6) at s = {', '.join(f'{v:g}' for v in fixed)}: rho "
                + ", ".join(f"{v:.3f}" for v in rho[~np.isnan(rho)])
                + (f" (below 1 at s = {', '.join(f'{v:g}' for v in stable)})" if len(stable) else " (never below 1)"))
    if not np.all(np.isnan(near)):
        measured += ("; elsewhere the Jacobian at the best point: "
                     + ", ".join(f"s = {a:g}: {v:.3f} ({r:.0e} from a fixed point)"
                                 for a, v, r in zip(s, near, res) if not np.isnan(v)))
    title(fig, spec.key, spec.what, spec.paper, measured)
    save(fig, out)
    return measured, {"kappa_scale": s.tolist(), "spectral_radius": rho.tolist(),
                      "spectral_radius_near_fixed_point": near.tolist(), "fixed_point_residual": res.tolist()}


def fig_poincare(plot: Callable) -> Callable:
    def draw(spec: FigureSpec, runs: Runs, out: Path, poincare_json: Path | None) -> tuple[str, dict]:
        if "poincare" in runs.missing:  # the analysis failed just now: an older output is stale
            raise FigureSkipped(runs.missing["poincare"])
        if poincare_json is None or not Path(poincare_json).is_file():
            raise FigureSkipped(f"no Poincare JSON at {poincare_json} (python {' '.join(POINCARE_CMD)})")
        return plot(Path(poincare_json), out, spec)
    return draw


FIGURES = {f.key: f for f in [
    FigureSpec("3a", "fig3a_unleashed.png", "unleashed dog and human (scenario unleashed)",
               "the unleashed trot is exponentially stable (the dog walks parallel to x with yaw -> 0); the human "
               "gait is only stable modulo yaw", ["unleashed"], draw=fig_3a),
    FigureSpec("3b", "fig3b_leashed.png", "leashed, baseline controllers, no QP (scenario leashed)",
               "leash and agents with their local baseline controllers converge to a complex gait with a common "
               "speed and yaw stability; the leash keeps the human in the safe zone [1.25, 1.75] m", ["leashed"],
               draw=fig_3b),
    FigureSpec("3c", "fig3c_obstacles.png", "11 obstacles, with and without the safety QP (scenario obstacles)",
               "with the hierarchical controller (QP at 1 kHz) the trajectories are modified locally and no obstacle "
               "is hit; without it the human COM's lateral undershoot (about -0.3 m) can hit the obstacle there",
               ["obstacles", "obstacles_noqp"], draw=fig_3c),
    FigureSpec("4a", "fig4a_yaw.png", "the dog's yaw during avoidance (scenario obstacles)",
               "the dog's yaw changes to accommodate the obstacles", ["obstacles", "obstacles_noqp"],
               draw=fig_4("yaw")),
    FigureSpec("4b", "fig4b_roll.png", "the dog's roll during avoidance (scenario obstacles)",
               "the dog's roll changes to accommodate the obstacles", ["obstacles", "obstacles_noqp"],
               draw=fig_4("roll")),
    FigureSpec("4c", "fig4c_dense.png", "a denser set of obstacles (scenario dense)",
               "the closed loop also passes a more dense set of obstacles", ["dense"], draw=fig_obstacle_paths("dense")),
    FigureSpec("5", "fig5_snapshots.png", "snapshots of the close encounter (scenario obstacles)",
               "snapshots (a)-(e) of Vision 60 and the human having a close encounter with the obstacles; the leash's "
               "effect shows in the human's path", ["obstacles"], draw=fig_5),
    FigureSpec("dog_walk", "dog_walk.png", "the unleashed dog alone (scenario dog; README 'Controllers and stability')",
               "(supporting, not a paper panel) the dog's trot recovers from a 5 deg yaw and 0.2 m/s lateral push",
               ["dog"], draw=fig_walk("dog")),
    FigureSpec("human_walk", "human_walk.png", "the unleashed human alone (scenario human)",
               "(supporting, not a paper panel) the human is stable modulo yaw: its heading settles at a new value",
               ["human"], draw=fig_walk("human")),
    FigureSpec("multipliers", "poincare_multipliers.png", "multipliers of the leashed complex return map",
               "Theorem 1: for small leash gains kappa the complex gait is exponentially stable (multipliers inside "
               "the unit circle)", poincare=True, draw=fig_poincare(plot_multipliers)),
    FigureSpec("kappa", "kappa_sweep.png", "spectral radius against the leash gain scale",
               "Theorem 1: stability persists on an open neighbourhood of kappa = 0", poincare=True,
               draw=fig_poincare(plot_kappa_sweep)),
]}


# ====================================================================================== outputs
def write_tables(out: Path, results: dict) -> None:
    """OUT/figures.json and OUT/README.md (paper figure -> command -> file -> claim -> measured)."""
    (out / "figures.json").write_text(json.dumps(results, indent=1, default=float) + "\n")
    rows = ["# Figures of the paper's results", "",
            "Written by `make figures` (`python -m runtime.figures`); the numbers come from each run's "
            "`summary.json` (out/figures/<run>/) and, for the Poincare figures, from `python -m runtime.poincare "
            "--complex --json`; all of them are in `figures.json`.", "",
            "| paper figure | command | file | the paper claims | we measure |", "|---|---|---|---|---|"]
    for key, r in results.items():
        f = f"[{r['file']}]({r['file']})" if r["status"] == "ok" else f"{r['file']} (not written)"
        measured = r["measured"] if r["status"] == "ok" else f"skipped: {r['reason']}"
        cell = measured.replace("|", "\\|")  # a literal | inside a markdown table cell
        rows.append(f"| {key} | `{r['command']}` | {f} | {r['paper']} | {cell} |")
    (out / "README.md").write_text("\n".join(rows) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m runtime.figures", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", help=f"comma-separated figures (default: all): {','.join(FIGURES)}")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder of the PNGs (default: docs/figures)")
    ap.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help="folder of the simulations (default: out/figures)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="parallel simulations (default 2)")
    ap.add_argument("--rerun", action="store_true", help="run every simulation again, even with a matching stamp")
    ap.add_argument("--poincare-json", type=Path,
                    help="use this output of python -m runtime.poincare --complex --json instead of running it")
    ap.add_argument("--list", action="store_true", help="list the figures and exit")
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    args = ap.parse_args(argv)
    if args.list:
        for f in FIGURES.values():
            print(f"{f.key:12s} {f.file:26s} {f.what}")
        return 0
    keys = list(FIGURES) if not args.only else [k.strip() for k in args.only.split(",") if k.strip()]
    unknown = [k for k in keys if k not in FIGURES]
    if unknown:
        print(f"figures: error: unknown figure(s) {unknown}; figures: {', '.join(FIGURES)}", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print("figures: error: --jobs must be at least 1", file=sys.stderr)
        return 2
    specs = [FIGURES[k] for k in keys]
    code = code_hash()
    missing: dict[str, str] = {}
    jobs: list[Job] = []
    for name in dict.fromkeys(r for f in specs for r in f.runs):
        try:
            job = simulation_job(RUNS[name], args.runs, code)
        except FigureSkipped as exc:
            missing[name] = str(exc)
            continue
        if args.rerun or not fresh(job.out, job.stamp):
            jobs.append(job)
    poincare_json = args.poincare_json
    if any(f.poincare for f in specs) and poincare_json is None:
        job = poincare_job(args.runs, code)
        poincare_json = job.result
        if args.rerun or not fresh(job.out, job.stamp, job.result.name):
            jobs.append(job)
    reused = len({r for f in specs for r in f.runs}) - len(missing) - len([j for j in jobs if j.name != "poincare"])
    bar = Progress(len(jobs) + len(specs), "figures", unit="steps", enabled=not args.quiet, min_interval=30.0)
    bar.write(f"figures: {len(specs)} figure(s), {len(jobs)} job(s) to run "
              f"({', '.join(j.name for j in jobs) or 'none'}), {reused} run(s) reused from {args.runs}")
    run_jobs(jobs, args.jobs, bar)
    for j in jobs:
        if j.error:
            missing[j.name] = j.error
    results = {}
    if (args.out / "figures.json").is_file() and args.only:  # keep the other figures' entries
        results = json.loads((args.out / "figures.json").read_text())
    runs = Runs(args.runs, missing)
    for f in specs:
        entry = {"file": f.file, "command": f.command(), "paper": f.paper, "runs": {r: str(args.runs / r) for r in f.runs}}
        try:
            measured, numbers = f.draw(f, runs, args.out / f.file, poincare_json)
            entry.update(status="ok", measured=measured, numbers=numbers)
            bar.write(f"figures: {f.key}: wrote {args.out / f.file}")
        except FigureSkipped as exc:
            entry.update(status="skipped", reason=str(exc), measured="")
            bar.write(f"figures: {f.key}: skipped: {exc}")
        results[f.key] = entry
        bar.update(1, lambda: f"drew {f.key}")
    bar.close()
    args.out.mkdir(parents=True, exist_ok=True)
    write_tables(args.out, {k: results[k] for k in FIGURES if k in results})
    done = [k for k in keys if results[k]["status"] == "ok"]
    print(f"figures: {len(done)} of {len(keys)} written to {args.out}; "
          + (f"skipped: {', '.join(k for k in keys if k not in done)}" if len(done) < len(keys) else "none skipped"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
