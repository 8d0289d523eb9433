"""What came before each stopped campaign run, from its row alone (README "Robustness campaign",
"1000 runs of the planned path"):

    python docs/campaign/why_stopped.py DIR        # DIR: a campaign --out folder (runs.csv)

A stop is put down to a *push* when one acted on either agent within PUSH_WINDOW before it; else
to a *heavy dog* when the agent that fell is the dog and its simulated plant is at least HEAVY
times the model (the mass / inertia mismatch variation); else *neither*.  Then the rate of the
dog's falls and runaways per fifth of its plant scale, with and without a push before them.
"""
from __future__ import annotations

import collections
import csv
import sys
from pathlib import Path

import numpy as np

PUSH_WINDOW = 3.0  # s
HEAVY = 1.02


def causes(rows: list[dict]) -> collections.Counter:
    """(agent, category, cause) -> number of stopped runs."""
    out = collections.Counter()
    for r in rows:
        if r["category"] == "ok":
            continue
        stop = float(r["sim_time"])
        pushed = bool(r["push_time"]) and 0.0 <= stop - float(r["push_time"]) <= PUSH_WINDOW
        agent = r["fall_agent"] or ("dog" if r["category"] == "diverged" else "-")
        if pushed:
            cause = f"push on the {r['push_agent']} within {PUSH_WINDOW:g} s"
        elif agent == "dog" and r["mass_scale_dog"] and float(r["mass_scale_dog"]) >= HEAVY:
            cause = f"heavy dog (plant >= {HEAVY:g} x model)"
        else:
            cause = "neither"
        out[(agent, r["category"], cause)] += 1
    return out


def main(out: Path) -> None:
    with open(out / "runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    print(f"{len(rows)} runs, {sum(r['category'] != 'ok' for r in rows)} stopped")
    for (agent, cat, cause), n in sorted(causes(rows).items(), key=lambda kv: -kv[1]):
        print(f"  {n:4d}  {agent:5s} {cat:9s} {cause}")
    s = np.array([float(r["mass_scale_dog"]) if r["mass_scale_dog"] else np.nan for r in rows])
    stop = np.array([float(r["sim_time"]) for r in rows])
    pushed = np.array([bool(r["push_time"]) and 0.0 <= t - float(r["push_time"]) <= PUSH_WINDOW
                       for r, t in zip(rows, stop)])
    dog = np.array([r["category"] == "diverged" or (r["fall"] == "True" or r["fall"] == "1") and r["fall_agent"] == "dog"
                    for r in rows])
    edges = np.linspace(0.9, 1.1, 6)
    print("the dog's falls and runaways by its plant scale:")
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (s >= lo) & (s < hi if hi < edges[-1] else s <= hi)
        if m.any():
            print(f"  [{lo:.2f}, {hi:.2f}): {int(m.sum()):4d} runs, {int(dog[m].sum()):3d} ({dog[m].mean():.0%}); "
                  f"without a push {int((dog & ~pushed)[m].sum()):3d}")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
