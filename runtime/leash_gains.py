"""`python -m runtime.leash_gains`: how the leash baseline gains kappa = (k_r, c_r, k_theta, c_theta)
are chosen (issue 9: "by a documented method, not by hand").

Method: a grid over the four gains; for each point the `leashed` scenario is simulated and
scored on the issue's acceptance numbers over its last 5 s:
    |v_dog - v_person| <= 0.01 m/s, |person's stride-averaged heading - psi_ref| <= 1 deg,
    r at most 5 cm outside the band, status ok,
and the person's comfort, the mean |F| (smaller is better; a person tolerates tens of newtons
but should not be tugged more than needed).  Among the points that pass, the one with the
smallest mean |F| is chosen (ties: the smallest excursion outside the band).  The table
(`--out DIR/leash_gains.csv`, `.json`) is what the README's gain choice cites.

    python -m runtime.leash_gains [--duration 40] [--workers 2] [--out out/leash_gains]
"""
from __future__ import annotations

import argparse
import csv
import itertools
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

GRID = {"k_r": [300.0, 500.0, 800.0], "c_r": [30.0, 60.0], "k_theta": [5.0, 15.0], "c_theta": [15.0]}
LIMITS = {"speed_difference": 0.01, "heading_deg": 1.0, "outside_band_m": 0.05}


def evaluate(gains: dict, duration: float = 40.0, scenario: str = "leashed") -> dict:
    """One grid point: the scenario's last-5-s acceptance numbers and mean |F|."""
    import numpy as np

    from .gait import window_metrics
    from .leash import summarize
    from .scenario import build, load_scenario

    sc = load_scenario(scenario)
    sc.duration = duration
    for k, v in gains.items():
        setattr(sc.leash, k, float(v))
    b = build(sc)
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, duration)
    row = {**gains, "status": log.status, "reason": log.reason}
    if log.status != "ok":
        return {**row, "pass": False}
    w = {n: window_metrics(log.t, log.agents[n].q, b.plants[n].model.coordinates, c.gait.period, 5.0)
         for n, c in b.controllers.items()}
    L = summarize(log, sc.leash)["last_5s"]
    dv = abs(w[sc.leash.head]["speed"] - w[sc.leash.hand]["speed"])
    hd = abs(w[sc.leash.hand]["heading_deg"] - float(np.degrees(sc.leash.psi_ref)))
    row.update({"speed_difference": dv, "heading_deg": hd, "outside_band_m": L["distance_outside_band_max"],
                "F_mean": L["F_mean"], "F_max": L["F_max"]})
    row["pass"] = bool(dv <= LIMITS["speed_difference"] and hd <= LIMITS["heading_deg"]
                       and L["distance_outside_band_max"] <= LIMITS["outside_band_m"])
    return row


def choose(rows: list[dict]) -> dict | None:
    ok = [r for r in rows if r["pass"]]
    return min(ok, key=lambda r: (round(r["F_mean"], 2), r["outside_band_m"])) if ok else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m runtime.leash_gains", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scenario", default="leashed")
    ap.add_argument("--out", type=Path, default=Path("out/leash_gains"))
    args = ap.parse_args(argv)
    points = [dict(zip(GRID, v)) for v in itertools.product(*GRID.values())]
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futs = [pool.submit(evaluate, p, args.duration, args.scenario) for p in points]
        for i, f in enumerate(futs):
            r = f.result()
            rows.append(r)
            print(f"  [{i + 1}/{len(points)}] " + ", ".join(f"{k} {r[k]:g}" for k in GRID) + ": "
                  + (f"dv {r['speed_difference']:.4f} m/s, heading {r['heading_deg']:.2f} deg, outside "
                     f"{100 * r['outside_band_m']:.1f} cm, mean |F| {r['F_mean']:.2f} N" if r["status"] == "ok"
                     else f"stopped: {r['reason'][:80]}") + ("  PASS" if r["pass"] else ""), flush=True)
    best = choose(rows)
    keys = list(GRID) + ["status", "pass", "speed_difference", "heading_deg", "outside_band_m", "F_mean", "F_max", "reason"]
    with open(args.out / "leash_gains.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        wr.writeheader()
        wr.writerows(rows)
    (args.out / "leash_gains.json").write_text(json.dumps({"limits": LIMITS, "grid": GRID, "chosen": best,
                                                           "rows": rows}, indent=1) + "\n")
    print("chosen: " + (", ".join(f"{k} = {best[k]:g}" for k in GRID) if best else "none passes"))
    return 0 if best else 1


if __name__ == "__main__":
    sys.exit(main())
