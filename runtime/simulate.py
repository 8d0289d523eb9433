"""`python -m runtime.simulate`: run a scenario, write its log, summary and plot.

    python -m runtime.simulate [--scenario NAME|file.toml] [--duration S] [--out DIR] [--quiet]
    python -m runtime.simulate --list

Writes DIR/log.npz (time series), DIR/summary.json (status, events per edge, drift, wall time,
diagnostics) and DIR/overview.png.  Default DIR: out/<scenario>.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .plant import MissingModel
from .scenario import SCENARIO_SCHEMA, ScenarioError, build, builtin_names, load_scenario
from .schema import SchemaError, check_value

DEFAULT_SCENARIO = "dog"  # the leashed obstacle scenario replaces it once it exists


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m runtime.simulate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=DEFAULT_SCENARIO, help=f"built-in name or .toml file (default: {DEFAULT_SCENARIO})")
    ap.add_argument("--duration", type=float, help="override the scenario's duration (s)")
    ap.add_argument("--out", type=Path, help="output folder (default: out/<scenario>)")
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    ap.add_argument("--list", action="store_true", help="list the built-in scenarios and exit")
    args = ap.parse_args(argv)
    if args.list:
        for n in builtin_names():
            print(f"{n:12s} {load_scenario(n).description}")
        return 0
    try:
        sc = load_scenario(args.scenario)
        if args.duration is not None:
            sc.duration = check_value(args.duration, SCENARIO_SCHEMA.fields["duration"], "command line", "",
                                      "--duration")
        built = build(sc)
    except (ScenarioError, SchemaError, MissingModel, ValueError) as exc:
        print(f"simulate: error: {exc}", file=sys.stderr)
        return 2
    built.simulator.opt.progress = not args.quiet
    out = args.out or Path("out") / sc.name
    print(f"scenario '{sc.name}': {sc.description}")
    print(f"  {sc.duration:g} s at {1e3 * sc.control_period:g} ms control period; agents: "
          + ", ".join(f"{n} ({p.model.name}, {len(p.graph.domains)} domains)" for n, p in built.plants.items()))
    t0 = time.perf_counter()
    log = built.simulator.run(built.initial, sc.duration, meta={"scenario": sc.name, "description": sc.description})
    from .gait import walk_metrics

    for n, c in built.controllers.items():
        a = log.agents[n]
        log.diagnostics.setdefault("controller", {})[n] = {
            "type": "hzd", "design": getattr(c, "design", "default"), "saturated_ticks": c.stats.saturated_ticks,
            "saturated_joints": c.stats.saturated_joints,
            "walk": walk_metrics(log.t, a.q, built.plants[n].model.coordinates, c.gait.period)}
    log.save(out)
    from .plots import plot_overview, plot_walk

    plot = plot_overview(log, out / "overview.png", f"{sc.name}: {sc.description}")
    if built.controllers:
        plot = plot_walk(log, out / "walk.png", f"{sc.name}: {sc.description}")
    s = log.summary()
    print(f"  status: {s['status']}" + (f" ({s['reason']})" if s["reason"] else ""))
    print(f"  simulated {s['duration']:.3f} s in {s['wall_time']:.2f} s wall "
          f"({s['real_time_factor'] or 0:.2f}x real time), {s['n_events']} events: {json.dumps(s['events'])}")
    print(f"  max contact drift {s['max_constraint_drift']:.2e} m, projections {s['diagnostics']['projections']}")
    for n, c in s["diagnostics"].get("controller", {}).items():
        print(f"  {n}: hzd outputs '{c['design']}', torque saturated in {c['saturated_ticks']} ticks")
        w = c.get("walk", {})
        if "yaw_last_stride_deg" in w:
            print(f"  {n}: yaw {w['yaw_start_deg']:.2f} deg at the start; stride-averaged {w['yaw_first_stride_deg']:.2f} "
                  f"in the first stride, {w['yaw_last_stride_deg']:.2f} in the last; "
                  f"speed over the last strides {w['speed_last_strides']:.3f} m/s along {w['heading_last_strides_deg']:.2f} deg")
    for key in ("negative_normal_force", "slipping", "penetration"):
        if s["diagnostics"].get(key):
            print(f"  warning: {key.replace('_', ' ')}: {json.dumps(s['diagnostics'][key])}")
    print(f"  wrote {out / 'log.npz'}, {out / 'summary.json'}, {plot}  ({time.perf_counter() - t0:.1f} s)")
    return 0 if log.status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
