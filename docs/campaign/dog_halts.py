"""Which stopped campaign runs ended after the dog had come to rest (README "Robustness campaign",
"The 1000-run campaign"):

    python docs/campaign/dog_halts.py DIR        # DIR: a campaign --out folder with kept runs

A run's dog has *halted* when its base's horizontal speed stayed below HALT_SPEED for at least
HALT_TIME before the run stopped (the ECBF rows hold a hip at h_min in front of an obstacle the
heading layer did not steer around, and the trot's phase stops with it).  Per outcome category and
agent: halted runs among the stopped runs with a kept log, how long the dog stood, and the leash
length at the stop (the person, whose gait keeps its speed, walks on into the dog).
"""
from __future__ import annotations

import collections
import csv
import sys
from pathlib import Path

import numpy as np

HALT_SPEED = 0.2  # m/s
HALT_TIME = 0.3  # s


def halts(out: Path) -> list[dict]:
    """One entry per stopped run with a kept log."""
    found = []
    with open(out / "runs.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            p = out / "runs" / f"run_{int(r['run']):05d}" / "log.npz"
            if r["status"] != "stopped" or not p.exists():
                continue
            z = np.load(p)
            t, v, rr = z["t"], z["dog/dq"][:, :2], z["leash/r"]
            fast = np.flatnonzero(np.hypot(v[:, 0], v[:, 1]) > HALT_SPEED)
            stood = t[-1] - (t[fast[-1]] if fast.size else t[0])
            found.append({"run": int(r["run"]), "outcome": (r["category"], r["fall_agent"] or "-"),
                          "halted": bool(stood >= HALT_TIME), "stood": float(stood), "r_end": float(rr[-1]),
                          "r_min_1s": float(rr[t > t[-1] - 1.0].min())})
    return found


def main(out: str) -> None:
    found = halts(Path(out))
    h = [f for f in found if f["halted"]]
    print(f"{len(found)} stopped runs with a kept log; the dog had halted before the stop in {len(h)}")
    every = collections.Counter(f["outcome"] for f in found)
    hc = collections.Counter(f["outcome"] for f in h)
    print("| outcome (category, agent) | stopped runs | dog halted before the stop |")
    print("|---|---|---|")
    for k in sorted(every):
        print(f"| {k[0]}, {k[1]} | {every[k]} | {hc.get(k, 0)} |")
    if h:
        st = np.array([f["stood"] for f in h])
        print(f"halted runs: the dog stood {np.median(st):.2f} s (median; {st.min():.2f}-{st.max():.2f} s) before the stop; "
              f"leash r at the stop median {np.median([f['r_end'] for f in h]):.2f} m, its least over the last second "
              f"median {np.median([f['r_min_1s'] for f in h]):.2f} m")
    rest = [f for f in found if not f["halted"]]
    if rest:
        print(f"other stopped runs: least leash r over the last second median {np.median([f['r_min_1s'] for f in rest]):.2f} m")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
