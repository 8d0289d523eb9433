"""What each limit of the planned path costs in a campaign's tight fields (README "Robustness
campaign", "1000 runs with the straight start shortened where the field needs it"):

    python docs/campaign/plan_limits.py DIR [--below 0.1] [--runs 3,23,...]

For every run of DIR/runs.csv whose `plan_margin` is below --below (or the runs given), the run's
field (its `obstacles` column) is planned as the campaign's scenario plans it (runtime/heading.py:
the sweep's plan, then runtime/plan_refine.py), and the largest margin the lag model allows
(`plan_refine.best_margin`, over the candidate sides of `plan_refine.best_sides`) is computed with
the scenario's limits and the full straight start (`plan_straight`), then with one limit relaxed
at a time.  Prints one line per run and, per relaxation, the median gain and how many runs reach
0 and 0.1 m.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

RELAXED = {  # name -> (what the limits become, the person in the dog's track)
    "half-width unbounded": (dict(half_width=None), False),
    "omega_max 0.15 rad/s": (dict(omega_max=0.15), False),
    "the person in the dog's track": ({}, True),
    "psi_max 0.15 rad": (dict(psi_max=0.15), False),
    "straight start 2 m": (dict(straight=2.0), False),
    "no straight start": (dict(straight=0.0), False),
}


def refine_inputs(scenario: str, leash: str | None, obstacles: list) -> dict | None:
    """The arguments runtime/heading.py passes to plan_refine.refine for this field (None: the
    scenario does not refine, or the field has no plan)."""
    from runtime import plan_refine
    from runtime.scenario import build, load_scenario

    seen = {}
    refine = plan_refine.refine

    def spy(obstacles, offsets, person, path, lim, lag, **kw):
        seen.update(ob=np.asarray(obstacles, float), off=np.asarray(offsets, float), person=np.asarray(person, bool),
                    path=path, lim=lim, lag=lag)
        return refine(obstacles, offsets, person, path, lim, lag, **kw)

    sc = load_scenario(scenario)
    if leash not in (None, "scenario"):
        sc.leash.kind = leash
    sc.safety.obstacles = [list(o) for o in obstacles]
    plan_refine.refine = spy
    try:
        build(sc)
    finally:
        plan_refine.refine = refine
    return seen or None


def largest_margin(a: dict, lim, in_track: bool = False) -> float | None:
    """The largest margin over the candidate sides with the limits lim (None: none keeps -0.4 m)."""
    from runtime.plan_refine import best_sides, lag_matrix, sides

    x, y = a["path"]["x"], a["path"]["y"]
    L = np.eye(len(x)) if in_track else lag_matrix(len(x), lim.dx, a["lag"], lim.speed)
    s = sides(a["ob"], a["off"], a["person"], x, y, L)
    return best_sides(a["ob"], a["off"], a["person"], x, L, lim, float(y[0]), s, -0.4)[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--below", type=float, default=0.1)
    ap.add_argument("--runs", default=None, help="comma-separated run numbers (default: plan_margin < --below)")
    args = ap.parse_args()
    cfg = json.loads((args.dir / "campaign.json").read_text())
    with open(args.dir / "runs.csv", newline="") as fh:
        rows = {int(r["run"]): r for r in csv.DictReader(fh)}
    if args.runs:
        runs = [int(v) for v in args.runs.split(",")]
    else:
        runs = sorted(i for i, r in rows.items() if r["plan_margin"] and float(r["plan_margin"]) < args.below)
    gains = {k: [] for k in RELAXED}
    base_all = []
    for i in runs:
        a = refine_inputs(cfg["scenario"], cfg.get("leash"), json.loads(rows[i]["obstacles"]))
        if a is None:
            print(f"run {i}: no refined plan")
            continue
        base = largest_margin(a, a["lim"])
        if base is None:
            print(f"run {i}: no path keeps -0.4 m")
            continue
        base_all.append(base)
        out = []
        for k, (change, in_track) in RELAXED.items():
            t = largest_margin(a, dataclasses.replace(a["lim"], **change), in_track)
            gains[k].append(np.nan if t is None else t)
            out.append(f"{k}: {t:+.3f}" if t is not None else f"{k}: -")
        print(f"run {i}: {base:+.3f} m with the scenario's limits; " + ", ".join(out), flush=True)
    b = np.array(base_all)
    print(f"\n{len(b)} runs; with the scenario's limits {int((b >= 0.1 - 1e-9).sum())} reach 0.1 m, "
          f"{int((b >= -1e-9).sum())} reach 0")
    for k, v in gains.items():
        v = np.array(v)
        print(f"  {k:<30s} median gain {np.nanmedian(v - b):+.3f} m; reach 0.1 m: {int((v >= 0.1 - 1e-9).sum()):3d}, "
              f"reach 0: {int((v >= -1e-9).sum()):3d}")


if __name__ == "__main__":
    main()
