"""`python -m runtime.robustness`: how large a brief torque correction the dog's trot survives
(issue 10, step 0; the baseline of DESIGN section 7).

Each trial runs the unperturbed `dog` scenario (the stored trot from its designed state, HZD
controller) for `--duration` seconds and adds, for `--width` seconds at a random time in
`--window`, a torque correction of norm N N m in a random direction over the actuated joints
(then the URDF limits clip, as always).  A trial survives when the run ends with status ok; it is
clean when besides no stance foot pulled on the ground or slipped past the friction cone.

    python -m runtime.robustness [--norms 0.5 2 5 10 20 40 80] [--seeds 10] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from common.progress import Progress


def trial(norm: float, seed: int, duration: float = 4.0, width: float = 0.01,
          window: tuple[float, float] = (1.0, 2.0), swing_height: bool | None = None,
          landing_orders: bool = True, keep: bool = False, fast: bool | None = None) -> dict:
    """One run; returns {norm, seed, t0, status, reason, reversed, clean} (reversed: touchdowns out
    of the designed order, runtime/hybrid.py; clean: no stance foot pulled or slipped), and with
    `keep` the run's `built` scenario and `log`; `fast`: the simulator's path (None: its default)."""
    from .scenario import build, load_scenario

    sc = load_scenario("dog")
    sc.duration = duration
    spec = sc.agents["dog"]
    spec.perturb_q, spec.perturb_dq = {}, {}
    spec.landing_orders = landing_orders
    if swing_height is not None:
        from . import outputs

        old = outputs.SWING_HEIGHT["dog"]
        outputs.SWING_HEIGHT["dog"] = swing_height
    try:
        b = build(sc)
    finally:
        if swing_height is not None:
            outputs.SWING_HEIGHT["dog"] = old
    rng = np.random.default_rng(seed)
    t0 = float(rng.uniform(*window))
    d = rng.normal(size=b.plants["dog"].m)
    du = norm * d / np.linalg.norm(d)
    limit = b.controllers["dog"].limit
    inner = b.simulator.controller

    def ctrl(t, domains, x):
        us, F = inner(t, domains, x)
        if t0 <= t < t0 + width:
            us = dict(us)
            us["dog"] = np.clip(us["dog"] + du, -limit, limit)
        return us, F

    if hasattr(inner, "on_reset"):
        ctrl.on_reset = inner.on_reset  # domain entries still reach the laws (phase, estimate)
    b.simulator.controller = ctrl
    b.simulator.opt.progress = False
    if fast is not None:
        b.simulator.opt.fast = fast
    log = b.simulator.run(b.initial, duration)
    graph = b.plants["dog"].graph
    reversed_ = sum(graph.domains[e["domain_after"]].phase_of is not None for e in log.events)
    diag = log.diagnostics
    out = {"norm": norm, "seed": seed, "t0": t0, "status": log.status, "reason": log.reason, "reversed": reversed_,
           "clean": not diag["negative_normal_force"] and not diag["slipping"]}
    if keep:
        out.update(built=b, log=log)
    return out


def survival(norms, seeds: int, **kw) -> dict[float, int]:
    return {n: sum(trial(n, s, **kw)["status"] == "ok" for s in range(seeds)) for n in norms}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m runtime.robustness", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--norms", type=float, nargs="+", default=[0.5, 2, 5, 10, 20, 40, 80])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--width", type=float, default=0.01, help="duration of the correction (s)")
    ap.add_argument("--joint-space", action="store_true", help="joint-space swing outputs only (no foot heights)")
    ap.add_argument("--designed-order", action="store_true",
                    help="no reversed touchdown orders (the designed cycle only; runtime/hybrid.py)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    kw = dict(duration=args.duration, width=args.width, swing_height=False if args.joint_space else None,
              landing_orders=not args.designed_order)
    rows = []
    bar = Progress(len(args.norms) * args.seeds, "robustness", unit="runs")  # stderr: --json output stays clean
    for n in args.norms:
        res = []
        for s in range(args.seeds):
            res.append(trial(n, s, **kw))
            bar.update(1, lambda: f"norm {n:g} N m")
        ok = sum(r["status"] == "ok" for r in res)
        clean = sum(r["status"] == "ok" and r["clean"] for r in res)
        rows.append({"norm": n, "survived": ok, "clean": clean, "trials": args.seeds,
                     "reversed": sum(r["reversed"] for r in res),
                     "failures": [{"seed": r["seed"], "t0": round(r["t0"], 3), "reason": r["reason"]}
                                  for r in res if r["status"] != "ok"]})
        if not args.json:
            bar.write(f"  {n:6g} N m for {1e3 * args.width:g} ms: {ok}/{args.seeds} survive, {clean} of them with "
                      f"no stance foot pulling or slipping ({rows[-1]['reversed']} touchdowns out of the designed order)")
    bar.close()
    if args.json:
        print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
