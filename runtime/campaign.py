"""`python -m runtime.campaign`: a robustness campaign, N seeded variations of a scenario run in
parallel on Dask (a LocalCluster on this machine by default, an existing cluster with --scheduler).

    python -m runtime.campaign --scenario obstacles --runs N --seed S --out DIR [--workers K]
                               [--scheduler ADDRESS] [--duration T] [--no-qp] [variation options]
    python -m runtime.campaign --resume --out DIR [--runs N]     # continue (or extend) a campaign

Run i has the seed SeedSequence([S, i]) and draws its variations from it (runtime/variations.py:
obstacle field, a push, mass / inertia scale, leash measurement noise, optionally a plant variant
of runtime/model_variants.py), so a run's row depends only on (S, i, the options) and the code.
Writes, as the runs finish:

    DIR/campaign.json   the options (a later call with the same DIR must match them, or --resume them)
    DIR/runs.csv        one row per run (COLUMNS below), sorted by run at the end
    DIR/summary.json    counts and rates (runs, collisions, falls, crashes, qp_infeasible, ...)
    DIR/distributions.png, DIR/rates.png
    DIR/runs/run_NNNNN/ log.npz + summary.json of every failing run (not ok, or a safety violation;
                        crash.txt for a crash); --keep-all keeps every run

An interrupted campaign (Ctrl-C) keeps the rows finished so far; running it again with the same
options and DIR, or `--resume --out DIR`, computes only the missing runs.

Outcome categories (column `category`, from the simulator's stop reasons, runtime/simulator.py):
  ok          finished the duration
  fall        "<agent> fell: base height ... below ..."
  trip        a swing foot "went ... into the ground" (touchdown order left the designed cycle) or a
              designed simultaneous touchdown that was not
  overdue     "touchdown ... is overdue": the swing foot did not reach the ground in time
  diverged    "runaway velocity" or "the state became NaN/Inf"
  error       the controller raised or returned a bad input (the simulator stopped the run)
  crash       the run raised instead of finishing or stopping with a reason (build or code error,
              a lost worker); the traceback is kept
  other       any other stop reason
falls = fall + trip + overdue; a collision is a run with at least one tick below h_min.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import math
import os
import re
import shutil
import signal
import sys
import tempfile
import time
import traceback
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from . import variations as V

FALLS = ("fall", "trip", "overdue")
CATEGORIES = ("ok", *FALLS, "diverged", "error", "crash", "other")
COLUMNS: list[tuple[str, str]] = [
    ("run", "int"), ("seed", "int"), ("status", "str"), ("category", "str"), ("fall", "bool"),
    ("fall_agent", "str"), ("collision", "bool"), ("reason", "str"), ("sim_time", "float"),
    ("min_distance", "float"), ("closest_agent", "str"), ("violations", "int"), ("first_violation", "float"),
    ("qp_infeasible", "int"), ("fallback_slack", "int"), ("fallback_baseline", "int"), ("qp_active_ticks", "int"),
    ("heading_conflicts", "int"), ("speed_dog", "float"), ("speed_human", "float"), ("leash_r_max", "float"),
    ("leash_F_max", "float"), ("n_obstacles", "int"), ("obstacle_density", "float"),
    ("push_agent", "str"), ("push_time", "float"), ("push_angle_deg", "float"), ("push_force", "float"),
    ("push_duration", "float"), ("mass_scale_dog", "float"), ("mass_scale_human", "float"),
    ("noise_sigma_r", "float"), ("noise_sigma_theta", "float"), ("noise_bias_r", "float"),
    ("noise_bias_theta", "float"), ("variant_dog", "int"), ("variant_human", "int"), ("wall_time", "float"),
    ("kept", "str"), ("obstacles", "json"),
]
NAMES = [c for c, _ in COLUMNS]
VOLATILE = ("wall_time",)  # the only columns that differ between two runs of the same seed


class CampaignError(Exception):
    """Bad input or an unusable output folder: `campaign: error: <message>`, exit 2."""


# ---------------------------------------------------------------------- outcome categories
_AGENT = re.compile(r"^t = [-\d.e]+ s: (\w+)")


def categorize(status: str, reason: str) -> tuple[str, str]:
    """(category, agent) of a run from its log status and stop reason (module docstring)."""
    if status == "ok":
        return "ok", ""
    if status == "crash":
        return "crash", ""
    m = _AGENT.match(reason or "")
    agent = m.group(1) if m else ""
    r = reason or ""
    if " fell: " in r:
        cat = "fall"
    elif "into the ground" in r or "designed to be simultaneous" in r:
        cat = "trip"
    elif "is overdue" in r:
        cat = "overdue"
    elif "runaway velocity" in r or "became NaN" in r:
        cat = "diverged"
    elif "controller raised" in r or "the controller's" in r:
        cat, agent = "error", ""
    elif "interrupted by the user" in r:
        cat = "interrupted"
    else:
        cat = "other"
    return cat, agent


# ---------------------------------------------------------------------- one run (on a worker)
def execute(task: dict) -> dict:
    """Run one task; never raises: a failure becomes a `crash` row with its traceback."""
    t0 = time.perf_counter()
    try:
        row, files = _execute(task)
    except Exception as exc:  # noqa: BLE001 - a campaign must survive any single run
        row = _base_row(task)
        row.update(status="crash", category="crash", reason=f"{type(exc).__name__}: {exc}".splitlines()[0][:300])
        files = {"crash.txt": traceback.format_exc().encode()}
    row["wall_time"] = round(time.perf_counter() - t0, 3)
    return {"row": row, "files": files}


def _base_row(task: dict) -> dict:
    p = task["params"]
    row = {c: None for c in NAMES}
    row.update(run=task["run"], seed=task["seed"], fall=False, collision=False)
    ob = p.get("obstacles")
    if ob is not None:
        row.update(n_obstacles=ob["count"], obstacle_density=ob["density"], obstacles=ob["list"])
    push = p.get("push")
    if push is not None:
        row.update(push_agent=push["agent"], push_time=push["time"], push_angle_deg=push["angle_deg"],
                   push_force=push["force"], push_duration=push["duration"])
    for a, s in (p.get("mass") or {}).items():
        if f"mass_scale_{a}" in row:
            row[f"mass_scale_{a}"] = s
    n = p.get("noise")
    if n is not None:
        row.update(noise_sigma_r=n["sigma_r"], noise_sigma_theta=n["sigma_theta"], noise_bias_r=n["bias_r"],
                   noise_bias_theta=n["bias_theta"])
    for a, k in (p.get("variant") or {}).items():
        if f"variant_{a}" in row:
            row[f"variant_{a}"] = k
    return row


def build_run(task: dict):
    """(built, installed) for a task: the scenario with the run's variations applied."""
    from .scenario import build, load_scenario

    cfg = task["config"]
    v = V.Variations.from_dict(cfg["variations"])
    sc = load_scenario(cfg["scenario"])
    sc.duration = float(cfg["duration"])
    if not cfg["qp"] and sc.safety is not None:
        sc.safety.qp = False
    V.prepare(sc, task["params"], v)
    built = build(sc)
    built.simulator.opt.progress = False
    models = None
    if task["params"].get("variant"):
        from .model_variants import load_variants, variant_name

        models = load_variants(cfg["variants_dir"], {a: variant_name(sc.agents[a].model, k)
                                                     for a, k in task["params"]["variant"].items()})
    return built, V.install(built, task["params"], models)


def _execute(task: dict) -> tuple[dict, dict]:
    from .gait import window_metrics
    from .simulate import add_results

    built, inst = build_run(task)
    sc = built.scenario
    log = built.simulator.run(built.initial, sc.duration, meta={
        "scenario": sc.resolved(), "description": sc.description,
        "campaign": {"run": task["run"], "seed": task["seed"], "variation": task["params"]}})
    inst.remove()
    add_results(built, log)
    row = _base_row(task)
    cat, agent = categorize(log.status, log.reason)
    res = log.results
    S, Q, L = res.get("safety") or {}, res.get("qp") or {}, res.get("leash") or {}
    md = S.get("min_distance")
    row.update(status=log.status, category=cat, fall=cat in FALLS, fall_agent=agent if cat in FALLS else "",
               reason=log.reason, sim_time=float(log.t[-1]) if len(log.t) else 0.0,
               min_distance=md if md is not None and math.isfinite(md) else None,
               closest_agent=(S.get("closest") or {}).get("agent", ""), violations=S.get("violations"),
               first_violation=S.get("first_violation"), collision=bool(S.get("violations")))
    if Q:
        row.update(qp_infeasible=Q["infeasible"], fallback_slack=Q["fallback"]["slack"],
                   fallback_baseline=Q["fallback"]["baseline"], qp_active_ticks=Q["ticks_with_active_row"],
                   heading_conflicts=(Q.get("heading") or {}).get("conflicts", 0))
    if L:
        row.update(leash_r_max=L["whole_run"]["r_max"], leash_F_max=L["whole_run"]["F_max"])
    for n, c in built.controllers.items():
        if f"speed_{n}" in row:
            a = log.agents[n]
            w = window_metrics(log.t, a.q, a.coordinates, c.gait.period, min(5.0, max(0.5 * sc.duration, c.gait.period)))
            row[f"speed_{n}"] = w.get("speed")
    files = {}
    if task["keep_all"] or cat != "ok" or row["collision"]:
        with tempfile.TemporaryDirectory() as tmp:
            log.save(tmp)
            files = {f: (Path(tmp) / f).read_bytes() for f in ("log.npz", "summary.json")}
    return row, files


# ---------------------------------------------------------------------- rows on disk
def _fmt(v, kind: str) -> str:
    if v is None:
        return ""
    if kind == "bool":
        return "1" if v else "0"
    if kind == "json":
        return json.dumps(v, separators=(",", ":"))
    if kind == "float":
        return repr(float(v))
    return str(v)


def format_row(row: dict) -> dict[str, str]:
    return {c: _fmt(row.get(c), k) for c, k in COLUMNS}


def _parse(v: str, kind: str):
    if v == "":
        return None
    if kind == "int":
        return int(v)
    if kind == "float":
        return float(v)
    if kind == "bool":
        return v == "1"
    if kind == "json":
        return json.loads(v)
    return v


def read_rows(path: Path) -> list[dict]:
    """The complete rows of a runs.csv (a partial last line from an interrupted write is dropped)."""
    if not path.exists():
        return []
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    rows, seen = [], set()
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is not None and reader.fieldnames != NAMES:
        raise CampaignError(f"{path}: its columns are not this version's ({len(reader.fieldnames)} vs "
                            f"{len(NAMES)}); use another --out")
    for r in reader:
        if None in r or any(r[c] is None for c in NAMES):
            continue
        try:
            row = {c: _parse(r[c], k) for c, k in COLUMNS}
        except (ValueError, json.JSONDecodeError):
            continue
        if row["run"] not in seen:
            seen.add(row["run"])
            rows.append(row)
    return rows


def write_rows(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, NAMES)
        w.writeheader()
        for r in rows:
            w.writerow(format_row(r))
    os.replace(tmp, path)


class RowWriter:
    """Appends rows to runs.csv as they finish (flushed and synced: an interrupt keeps them)."""

    def __init__(self, path: Path, rows: list[dict]) -> None:
        write_rows(path, rows)  # a clean file (drops a partial line of an earlier interrupt)
        self.f = path.open("a", newline="")
        self.w = csv.DictWriter(self.f, NAMES)

    def add(self, row: dict) -> None:
        self.w.writerow(format_row(row))
        self.f.flush()
        os.fsync(self.f.fileno())

    def close(self) -> None:
        self.f.close()


def keep_files(out: Path, run: int, files: dict) -> str:
    if not files:
        return ""
    d = out / "runs" / f"run_{run:05d}"
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    for name, data in files.items():
        (d / name).write_bytes(data)
    return str(d.relative_to(out))


# ---------------------------------------------------------------------- summary and plots
def wilson(k: int, n: int, z: float = 1.96) -> list[float] | None:
    """95 % Wilson score interval of a rate k / n."""
    if n == 0:
        return None
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return [max(0.0, c - h), min(1.0, c + h)]


def _stats(vals) -> dict | None:
    a = np.array([v for v in vals if v is not None], float)
    if not len(a):
        return None
    return {"min": float(a.min()), "p05": float(np.percentile(a, 5)), "median": float(np.median(a)),
            "max": float(a.max()), "mean": float(a.mean())}


def density_bins(rows: list[dict], k: int = 5) -> list[dict]:
    d = np.array([r["obstacle_density"] for r in rows if r["obstacle_density"] is not None], float)
    if not len(d):
        return []
    edges = np.linspace(d.min(), d.max(), k + 1) if d.max() > d.min() else np.array([d.min(), d.min() + 1e-9])
    out = []
    for i in range(len(edges) - 1):
        last = i == len(edges) - 2
        sel = [r for r in rows if r["obstacle_density"] is not None and edges[i] <= r["obstacle_density"]
               and (r["obstacle_density"] <= edges[i + 1] if last else r["obstacle_density"] < edges[i + 1])]
        n = len(sel)
        c = sum(r["collision"] for r in sel)
        f = sum(r["fall"] for r in sel)
        out.append({"density": [float(edges[i]), float(edges[i + 1])], "runs": n, "collisions": c, "falls": f,
                    "collision_rate": c / n if n else None, "fall_rate": f / n if n else None,
                    "collision_ci95": wilson(c, n), "fall_ci95": wilson(f, n)})
    return out


def summarize(rows: list[dict], config: dict, requested: int) -> dict:
    n = len(rows)
    cat = {c: sum(r["category"] == c for r in rows) for c in CATEGORIES}
    coll = sum(r["collision"] for r in rows)
    falls = sum(r["fall"] for r in rows)
    agents = sorted({r["fall_agent"] for r in rows if r["fall"] and r["fall_agent"]})
    return {
        "runs": n, "requested": requested, "complete": n >= requested,
        "ok": sum(r["category"] == "ok" and not r["collision"] for r in rows),
        "collisions": coll, "falls": falls, "crashes": cat["crash"], "qp_infeasible": sum(bool(r["qp_infeasible"])
                                                                                          for r in rows),
        "qp_infeasible_ticks": sum(r["qp_infeasible"] or 0 for r in rows),
        "fallbacks": {"slack": sum(r["fallback_slack"] or 0 for r in rows),
                      "baseline": sum(r["fallback_baseline"] or 0 for r in rows)},
        "categories": cat,
        "falls_by_agent": {a: sum(r["fall"] and r["fall_agent"] == a for r in rows) for a in agents},
        "falls_by_category_and_agent": {f"{c}:{a}": k for c in FALLS for a in agents
                                        if (k := sum(r["category"] == c and r["fall_agent"] == a for r in rows))},
        "collisions_with_push": sum(r["collision"] and r["push_agent"] is not None for r in rows),
        "rates": {"collision": coll / n if n else None, "collision_ci95": wilson(coll, n),
                  "fall": falls / n if n else None, "fall_ci95": wilson(falls, n)},
        "min_distance": _stats(r["min_distance"] for r in rows),
        "speed_dog": _stats(r["speed_dog"] for r in rows if r["category"] == "ok"),
        "speed_human": _stats(r["speed_human"] for r in rows if r["category"] == "ok"),
        "wall_time": {**(_stats(r["wall_time"] for r in rows) or {}), "total": sum(r["wall_time"] or 0 for r in rows)},
        "by_density": density_bins(rows),
        "failing_runs": [r["run"] for r in rows if r["category"] != "ok" or r["collision"]],
        "config": config,
    }


def plot(rows: list[dict], out: Path, title: str, h_min: float | None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    fig, ax = plt.subplots(2, 4, figsize=(18, 7.5))
    md = [r["min_distance"] for r in rows if r["min_distance"] is not None]
    ax[0, 0].hist(md, bins=30, color="tab:blue")
    if h_min is not None:
        ax[0, 0].axvline(h_min, color="r", ls="--", label=f"h_min = {h_min:g} m")
        ax[0, 0].legend()
    ax[0, 0].set(xlabel="min distance to an obstacle's edge (m)", ylabel="runs")
    for a, col in (("dog", "tab:orange"), ("human", "tab:green")):
        v = [r[f"speed_{a}"] for r in rows if r[f"speed_{a}"] is not None and r["category"] == "ok"]
        ax[0, 1].hist(v, bins=30, alpha=0.6, color=col, label=a)
    ax[0, 1].set(xlabel="final speed, runs that finished (m/s)", ylabel="runs")
    ax[0, 1].legend()
    ax[0, 2].hist([r["wall_time"] for r in rows if r["wall_time"] is not None], bins=30, color="tab:gray")
    ax[0, 2].set(xlabel="wall time per run (s)", ylabel="runs")
    inf = [r["qp_infeasible"] for r in rows if r["qp_infeasible"] is not None]
    ax[0, 3].hist(inf, bins=30, color="tab:brown")
    ax[0, 3].set(xlabel="QP infeasible ticks per run", ylabel="runs")
    cats = [c for c in CATEGORIES if any(r["category"] == c for r in rows)]
    ax[1, 0].bar(cats, [sum(r["category"] == c for r in rows) for c in cats], color="tab:purple")
    ax[1, 0].set(ylabel="runs", title="outcome")
    for a, mk in (("dog", "o"), ("human", "s")):
        sel = [r for r in rows if r["push_agent"] == a]
        after = [r for r in sel if r["fall"] and r["fall_agent"] == a and 0 <= r["sim_time"] - r["push_time"] <= 1.5]
        other = [r for r in sel if r["fall"] and r not in after]
        ok = [r for r in sel if not r["fall"]]
        for group, col, lab in ((ok, "tab:green", "walked on"), (after, "tab:red", "fell within 1.5 s"),
                                (other, "tab:orange", "another fall")):
            ax[1, 1].scatter([r["push_angle_deg"] for r in group], [r["push_force"] for r in group], marker=mk, c=col,
                             s=14, label=f"push on {a}: {lab}")
    ax[1, 1].set(xlabel="push direction (deg, world; 90 = left)", ylabel="push force (N)")
    if any(r["push_agent"] for r in rows):
        ax[1, 1].legend(fontsize=6)
    for key, col in (("mass_scale_dog", "tab:orange"), ("mass_scale_human", "tab:green")):
        sel = [r for r in rows if r[key] is not None]
        ax[1, 2].scatter([r[key] for r in sel], [1 if r["fall"] else 0 for r in sel], c=col, s=12, alpha=0.6,
                         label=key.replace("mass_scale_", ""))
    ax[1, 2].set(xlabel="plant mass / inertia scale", ylabel="fell (1) or not (0)", ylim=(-0.2, 1.2))
    if any(r["mass_scale_dog"] is not None for r in rows):
        ax[1, 2].legend(fontsize=7)
    sel = [r for r in rows if r["obstacles"] and r["min_distance"] is not None]
    for group, col, lab in (([r for r in sel if r["category"] == "ok" and not r["collision"]], "tab:green", "ok"),
                            ([r for r in sel if r["collision"]], "tab:red", "collision"),
                            ([r for r in sel if r["fall"] and not r["collision"]], "tab:blue", "fall")):
        ax[1, 3].scatter([min(abs(o[1]) - o[2] for o in r["obstacles"]) for r in group],
                         [r["min_distance"] for r in group], c=col, s=14, label=lab)
    if h_min is not None:
        ax[1, 3].axhline(h_min, color="r", ls="--", lw=0.8)
    ax[1, 3].set(xlabel="nearest obstacle edge to the path line y = 0 (m)", ylabel="min distance (m)")
    if sel:
        ax[1, 3].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    p = out / "distributions.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    written.append(p)
    bins = density_bins(rows)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    if bins:
        x = [0.5 * sum(b["density"]) for b in bins if b["runs"]]
        for key, col, lab in (("collision", "tab:red", "collision rate"), ("fall", "tab:blue", "fall rate")):
            y = [b[f"{key}_rate"] for b in bins if b["runs"]]
            ci = [b[f"{key}_ci95"] for b in bins if b["runs"]]
            err = [[yy - c[0] for yy, c in zip(y, ci)], [c[1] - yy for yy, c in zip(y, ci)]]
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, color=col, label=f"{lab} (95 % Wilson)")
        for b in bins:
            if b["runs"]:
                ax.annotate(f"n={b['runs']}", (0.5 * sum(b["density"]), 1.02), ha="center", fontsize=7)
        ax.legend()
    ax.set(xlabel="obstacle density (obstacles per m of path)", ylabel="rate", ylim=(-0.02, 1.08), title=title)
    fig.tight_layout()
    p = out / "rates.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    written.append(p)
    return written


# ---------------------------------------------------------------------- the client
class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (never a usage dump or a traceback)
        print(f"campaign: error: {message}", file=sys.stderr)
        sys.exit(2)


def _pair(s: str) -> tuple[float, float]:
    return tuple(float(x) for x in s.split(","))  # type: ignore[return-value]


def parser() -> argparse.ArgumentParser:
    d = V.Variations()
    ap = _Parser(prog="python -m runtime.campaign", description=__doc__,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="obstacles", help="built-in name or .toml file (default: obstacles)")
    ap.add_argument("--runs", type=int, help="number of runs (default 20; with --resume: the stored number)")
    ap.add_argument("--seed", type=int, default=0, help="campaign seed S (run i: SeedSequence([S, i]); default 0)")
    ap.add_argument("--out", type=Path, default=Path("out/campaign"), help="output folder (default: out/campaign)")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes (1 thread each; default 2)")
    ap.add_argument("--scheduler", help="address of an existing Dask scheduler (e.g. tcp://host:8786) instead of a "
                                        "LocalCluster; its workers need this repository installed and `make codegen`")
    ap.add_argument("--duration", type=float, help="seconds per run (default: the scenario's)")
    ap.add_argument("--no-qp", dest="qp", action="store_false", help="baseline controllers only (obstacles monitored)")
    ap.add_argument("--resume", action="store_true", help="continue the campaign in --out with its stored options")
    ap.add_argument("--keep-all", action="store_true", help="keep the run folder of every run, not only failing ones")
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    g = ap.add_argument_group("obstacle field (runtime/variations.py: ObstacleField)")
    g.add_argument("--obstacles", action=argparse.BooleanOptionalAction, default=True,
                   help="random obstacle fields (--no-obstacles: the scenario's own)")
    g.add_argument("--obstacle-density", type=_pair, default=d.obstacles.density, metavar="LO,HI",
                   help=f"obstacles per metre of path (default {d.obstacles.density[0]:g},{d.obstacles.density[1]:g})")
    g.add_argument("--obstacle-radius", type=_pair, default=d.obstacles.radius, metavar="LO,HI",
                   help=f"radius range, m (default {d.obstacles.radius[0]:g},{d.obstacles.radius[1]:g})")
    g.add_argument("--obstacle-lateral", type=float, default=d.obstacles.lateral, help="|y| of the centres (m)")
    g.add_argument("--obstacle-gap", type=float, default=d.obstacles.gap, help="free path ahead of the dog's start (m)")
    g.add_argument("--obstacle-spacing", type=float, default=d.obstacles.spacing, help="smallest centre distance (m)")
    g.add_argument("--obstacle-mode", choices=("replace", "add"), default=d.obstacles.mode,
                   help="replace the scenario's obstacles (default) or add to them")
    g = ap.add_argument_group("pushes (Pushes)")
    g.add_argument("--pushes", action=argparse.BooleanOptionalAction, default=True, help="one push per run")
    g.add_argument("--push-agents", default=",".join(d.push.agents), help="agents a push may hit (default dog,human)")
    g.add_argument("--push-force-dog", type=_pair, default=d.push.force_dog, metavar="LO,HI", help="N (default 0,150)")
    g.add_argument("--push-force-human", type=_pair, default=d.push.force_human, metavar="LO,HI", help="N (default 0,60)")
    g.add_argument("--push-duration", type=float, default=d.push.duration, help="s (default 0.1)")
    g.add_argument("--push-window", type=_pair, default=None, metavar="LO,HI",
                   help="push start times, s (default [1, duration - 1 - push duration])")
    g = ap.add_argument_group("model mismatch (MassScale; --variants: runtime/model_variants.py)")
    g.add_argument("--mass", action=argparse.BooleanOptionalAction, default=True,
                   help="scale every link's mass and inertia of each simulated agent (not the controller's model)")
    g.add_argument("--mass-range", type=float, default=d.mass.range, help="s ~ U[1 - r, 1 + r] (default 0.1)")
    g.add_argument("--variants", type=int, default=0,
                   help="K regenerated plant variants per agent (per-link masses / inertias within --mass-range, "
                        "leash attachment offsets), built once into DIR/models (default 0: off)")
    g.add_argument("--leash-offset", type=float, default=d.leash_offset,
                   help="variants: leash attachment moved by U[-o, o] per axis, m (default 0.05)")
    g = ap.add_argument_group("leash measurement noise (LeashNoise)")
    g.add_argument("--noise", action=argparse.BooleanOptionalAction, default=True, help="noise on the measured (r, theta)")
    g.add_argument("--noise-r", type=float, default=d.noise.sigma_r, help="sigma of r per sample, m (default 0.01)")
    g.add_argument("--noise-theta", type=float, default=d.noise.sigma_theta, help="sigma of theta, rad (default 0.02)")
    g.add_argument("--bias-r", type=float, default=d.noise.bias_r, help="per-run bias of r ~ U[-b, b], m (default 0.01)")
    g.add_argument("--bias-theta", type=float, default=d.noise.bias_theta, help="bias of theta, rad (default 0.02)")
    return ap


def _variations(args) -> V.Variations:
    def rng(name, v, lo=0.0):
        if len(v) != 2 or not all(math.isfinite(x) for x in v) or v[0] > v[1] or v[0] < lo:
            raise CampaignError(f"--{name}: needs LO,HI with {lo:g} <= LO <= HI, got {','.join(map(str, v))}")
        return tuple(float(x) for x in v)

    def pos(name, v, strict=False):
        if not math.isfinite(v) or v < 0 or (strict and v == 0):
            raise CampaignError(f"--{name}: must be {'>' if strict else '>='} 0, got {v:g}")
        return float(v)

    ob = V.ObstacleField(args.obstacles, rng("obstacle-density", args.obstacle_density),
                         rng("obstacle-radius", args.obstacle_radius), pos("obstacle-lateral", args.obstacle_lateral),
                         pos("obstacle-gap", args.obstacle_gap), pos("obstacle-spacing", args.obstacle_spacing),
                         mode=args.obstacle_mode)
    agents = tuple(a for a in args.push_agents.split(",") if a)
    pu = V.Pushes(args.pushes, agents, rng("push-force-dog", args.push_force_dog),
                  rng("push-force-human", args.push_force_human), pos("push-duration", args.push_duration, True),
                  None if args.push_window is None else rng("push-window", args.push_window))
    if args.mass_range < 0 or args.mass_range >= 1:
        raise CampaignError(f"--mass-range: must be in [0, 1), got {args.mass_range:g}")
    ms = V.MassScale(args.mass, float(args.mass_range))
    no = V.LeashNoise(args.noise, pos("noise-r", args.noise_r), pos("noise-theta", args.noise_theta),
                      pos("bias-r", args.bias_r), pos("bias-theta", args.bias_theta))
    if args.variants < 0:
        raise CampaignError(f"--variants: must be >= 0, got {args.variants}")
    return V.Variations(ob, pu, ms, no, int(args.variants), pos("leash-offset", args.leash_offset))


def _start(config: dict) -> tuple[V.Start, object]:
    """One build of the scenario on the client: checks it and gives the draws their start."""
    from .plant import MissingModel
    from .scenario import ScenarioError, build, load_scenario

    v = V.Variations.from_dict(config["variations"])
    try:
        sc = load_scenario(config["scenario"])
        sc.duration = float(config["duration"])
        built = build(sc)
    except (ScenarioError, MissingModel, ValueError) as exc:
        raise CampaignError(str(exc)) from None
    agents = list(sc.agents)
    if v.obstacles.enabled and sc.safety is None:
        raise CampaignError(f"scenario '{sc.name}' has no [safety] table: random obstacle fields need it "
                            "(or pass --no-obstacles)")
    if v.noise.enabled and built.leash is None:
        raise CampaignError(f"scenario '{sc.name}' has no leash: leash noise needs one (or pass --no-noise)")
    if v.push.enabled:
        bad = [a for a in v.push.agents if a not in agents]
        if bad or not v.push.agents:
            raise CampaignError(f"--push-agents: {bad or 'none'} not in the scenario's agents {agents}")
        for a in v.push.agents:
            if not built.plants[a].model.leash:
                raise CampaignError(f"--push-agents: '{a}' ({built.plants[a].model.name}) has no leash point to push at")
        if v.push.window is not None and v.push.window[1] + v.push.duration > sc.duration:
            raise CampaignError(f"--push-window: ends at {v.push.window[1] + v.push.duration:g} s (with the push), "
                                f"after the run ({sc.duration:g} s)")
    lead = sc.leash.head if sc.leash is not None else agents[0]
    cps = []
    for a, st in built.initial.items():
        model = built.plants[a].model
        pts = model.info.get("critical_points") or []
        if pts:
            P = model.function("frame_positions")(st.x[:model.n])
            cps += [P[:2, model.frame_index(c)].tolist() for c in pts]
    start = V.Start(float(sc.duration), float(built.initial[lead].x[0]), cps,
                    sc.safety.h_min if sc.safety is not None else 0.25, agents,
                    {a: v.variants for a in agents} if v.variants else {})
    return start, sc


def _code_version() -> dict:
    """What the rows depend on besides the options: the runtime sources and the generated models."""
    import generated

    h = hashlib.sha256()
    for p in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(p.read_bytes())
    man = generated.manifest()
    return {"runtime_sha256": h.hexdigest()[:16],
            "models": {n: m.get("build_hash", "")[:16] for n, m in sorted(man.get("models", {}).items())}}


@contextmanager
def _sigint_ignored():
    """Worker processes started inside inherit SIGINT ignored (Python keeps an ignored SIGINT), so a
    Ctrl-C reaches only this process, which then stops the cluster itself."""
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _client(args):
    import logging

    import dask
    from distributed import Client, LocalCluster

    if args.scheduler:
        try:
            client = Client(args.scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"--scheduler {args.scheduler}: cannot connect ({exc})") from None
        return client, None
    if args.workers < 1:
        raise CampaignError(f"--workers: must be >= 1, got {args.workers}")
    dask.config.set({"distributed.scheduler.allowed-failures": 1})  # a run that kills its worker twice is a crash
    with _sigint_ignored():
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
    return Client(cluster), cluster


def _worker_versions() -> dict:
    return _code_version()


class _Progress:
    def __init__(self, total: int, done: int, quiet: bool) -> None:
        self.total, self.done, self.quiet = total, done, quiet
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="run", file=sys.stderr, dynamic_ncols=True)

    def update(self, row: dict, counts: dict) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(counts, refresh=False)
        elif not self.quiet:
            md = row["min_distance"]
            print(f"campaign: [{self.done}/{self.total}] run {row['run']}: {row['category']}"
                  + (" + collision" if row["collision"] else "")
                  + (f", min distance {md:.3f} m" if md is not None else "")
                  + f", {row['wall_time']:.1f} s  ({', '.join(f'{k} {v}' for k, v in counts.items())})", flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _config(args, stored: dict | None) -> dict:
    if args.resume:
        if stored is None:
            raise CampaignError(f"--resume: {args.out} holds no campaign (no campaign.json)")
        return stored
    cfg = {"format": 1, "scenario": args.scenario, "seed": int(args.seed), "qp": bool(args.qp),
           "keep_all": bool(args.keep_all), "variations": _variations(args).as_dict()}
    from .scenario import ScenarioError, load_scenario

    try:
        sc = load_scenario(args.scenario)
    except ScenarioError as exc:
        raise CampaignError(str(exc)) from None
    duration = sc.duration if args.duration is None else args.duration
    if not math.isfinite(duration) or duration <= 0:
        raise CampaignError(f"--duration: must be > 0, got {duration:g}")
    cfg["duration"] = float(duration)
    cfg["scenario_resolved"] = json.loads(json.dumps(sc.resolved(), default=str))
    return cfg


def _same(a: dict, b: dict) -> list[str]:
    keys = ("scenario", "seed", "qp", "keep_all", "duration", "variations", "scenario_resolved")
    return [k for k in keys if json.dumps(a.get(k), sort_keys=True) != json.dumps(b.get(k), sort_keys=True)]


def run_campaign(args) -> int:
    out: Path = args.out
    cfg_path = out / "campaign.json"
    if out.exists() and not out.is_dir():
        raise CampaignError(f"--out {out}: not a folder")
    try:
        stored = json.loads(cfg_path.read_text()) if cfg_path.exists() else None
        if stored is not None and (not isinstance(stored, dict) or stored.get("format") != 1):
            raise ValueError("not a campaign of this version")
    except ValueError as exc:
        raise CampaignError(f"{cfg_path}: unreadable ({exc}); choose another --out") from None
    config = _config(args, stored)
    if stored is not None and not args.resume:
        diff = _same(config, stored)
        if diff:
            raise CampaignError(f"{out} holds a campaign with other options ({', '.join(diff)} differ): continue it "
                                f"with --resume --out {out}, or choose another --out")
    if stored is not None and args.resume:
        now = _config(argparse.Namespace(**{**vars(args), "resume": False, "scenario": stored["scenario"],
                                            "duration": stored["duration"]}), None)["scenario_resolved"]
        if json.dumps(now, sort_keys=True) != json.dumps(stored.get("scenario_resolved"), sort_keys=True):
            raise CampaignError(f"scenario '{stored['scenario']}' changed since {out} was started (its resolved "
                                "keys differ): its rows would not be comparable; choose another --out")
    requested = args.runs if args.runs is not None else (stored or {}).get("runs", 20)
    if requested < 1:
        raise CampaignError(f"--runs: must be >= 1, got {requested}")
    start, sc = _start(config)
    version = _code_version()
    if stored is not None and stored.get("code") != version:
        print(f"campaign: warning: the code or the generated models changed since {out} was started; "
              "earlier rows come from the old version", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    if config["variations"].get("variants"):
        from .model_variants import build_variants

        vv = config["variations"]
        config["variants_dir"] = str((out / "models").resolve())
        try:
            build_variants(sc, vv["variants"], config["seed"], Path(config["variants_dir"]), vv["mass"]["range"],
                           vv["leash_offset"], quiet=args.quiet)
        except (RuntimeError, ValueError) as exc:
            raise CampaignError(str(exc)) from None
    config["runs"] = max(requested, (stored or {}).get("runs", 0))
    config["code"] = version
    cfg_path.write_text(json.dumps(config, indent=1) + "\n")
    rows = [r for r in read_rows(out / "runs.csv")]
    done = {r["run"] for r in rows}
    todo = [i for i in range(requested) if i not in done]
    v = V.Variations.from_dict(config["variations"])
    h_min = sc.safety.h_min if sc.safety is not None else None
    title = (f"{config['scenario']}: {len(rows) + len(todo)} runs of {config['duration']:g} s, seed {config['seed']}"
             + ("" if config["qp"] else ", no QP"))
    if not args.quiet:
        print(f"campaign: {out}: {len(done & set(range(requested)))} of {requested} runs done, {len(todo)} to run "
              f"({config['scenario']}, {config['duration']:g} s each, seed {config['seed']}"
              + ("" if config["qp"] else ", no QP") + ")", flush=True)
    interrupted = False
    t_session = time.perf_counter()
    computed = 0
    if todo:
        client, cluster = _client(args)
        writer = RowWriter(out / "runs.csv", rows)
        progress = _Progress(requested, len(done & set(range(requested))), args.quiet)
        try:
            from distributed import as_completed

            if args.scheduler:
                try:
                    wv = client.submit(_worker_versions, pure=False).result(timeout=120)
                except Exception as exc:  # noqa: BLE001
                    raise CampaignError(f"--scheduler {args.scheduler}: no worker answered ({type(exc).__name__}: "
                                        f"{exc}); workers need this repository installed and `make codegen`") from None
                if wv != version:
                    print("campaign: warning: the workers' code or models differ from this checkout's", file=sys.stderr)
            tag = hashlib.sha256(json.dumps([config["seed"], time.time()]).encode()).hexdigest()[:8]
            futures = {}
            for i in todo:
                seed = V.run_seed(config["seed"], i)
                task = {"run": i, "seed": seed, "params": V.draw(v, seed, start), "config": config,
                        "keep_all": config["keep_all"]}
                futures[client.submit(execute, task, key=f"guidedog-run-{i}-{tag}", pure=False)] = task
            counts = {"collisions": sum(r["collision"] for r in rows), "falls": sum(r["fall"] for r in rows),
                      "crashes": sum(r["category"] == "crash" for r in rows)}
            for fut in as_completed(futures):
                task = futures.pop(fut)
                if fut.status == "finished":
                    res = fut.result()
                else:  # the worker died (e.g. a segfault) or the task failed outside execute()
                    try:
                        exc = fut.exception()
                        msg = f"{type(exc).__name__}: {exc}"
                    except Exception as e2:  # noqa: BLE001
                        msg = f"{type(e2).__name__}: {e2}"
                    row = _base_row(task)
                    row.update(status="crash", category="crash", reason=f"worker: {msg}"[:300])
                    res = {"row": row, "files": {"crash.txt": msg.encode()}}
                row = res["row"]
                if row["category"] == "interrupted":
                    continue
                row["kept"] = keep_files(out, row["run"], res["files"])
                writer.add(row)
                rows.append(row)
                computed += 1
                counts["collisions"] += row["collision"]
                counts["falls"] += row["fall"]
                counts["crashes"] += row["category"] == "crash"
                progress.update(row, counts)
        except KeyboardInterrupt:
            interrupted = True
            for f in futures:
                f.cancel()
        finally:
            progress.close()
            writer.close()
            client.close()
            if cluster is not None:
                cluster.close()
    rows = sorted((r for r in read_rows(out / "runs.csv")), key=lambda r: r["run"])
    write_rows(out / "runs.csv", rows)
    summary = summarize([r for r in rows if r["run"] < requested], config, requested)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    written = plot(rows, out, title, h_min) if rows else []
    if not args.quiet or interrupted:
        s = summary
        print(f"campaign: {s['runs']} of {requested} runs: {s['ok']} ok, {s['collisions']} with a collision, "
              f"{s['falls']} falls {json.dumps(s['falls_by_category_and_agent'])}, {s['crashes']} crashes, "
              f"{s['categories']['diverged']} diverged, {s['categories']['error']} controller errors, "
              f"{s['qp_infeasible']} with an infeasible QP ({s['qp_infeasible_ticks']} ticks)")
        if s["min_distance"]:
            print(f"campaign: min distance {s['min_distance']['min']:.3f} m (median {s['min_distance']['median']:.3f} m; "
                  f"h_min {h_min:g} m)")
        print(f"campaign: {computed} runs computed in {time.perf_counter() - t_session:.0f} s elapsed; the wall times "
              f"of all {s['runs']} rows add up to {s['wall_time']['total']:.0f} s")
        print(f"campaign: wrote {out / 'runs.csv'}, {out / 'summary.json'}"
              + "".join(f", {p}" for p in written))
    if interrupted:
        print(f"campaign: interrupted: {len(rows)} rows kept; continue with: python -m runtime.campaign --resume "
              f"--out {out}", file=sys.stderr)
        return 130
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return run_campaign(args)
    except (CampaignError, OSError) as exc:
        print(f"campaign: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
