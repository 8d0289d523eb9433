"""`python -m runtime.simulate`: run a scenario, write its log, summary and plot.

    python -m runtime.simulate [--scenario NAME|file.toml] [--duration S] [--out DIR] [--quiet] [--no-animate]
                               [--reference]
    python -m runtime.simulate --list

Writes DIR/log.npz (time series), DIR/summary.json (status, events per edge, drift, wall time,
diagnostics), DIR/overview.png and DIR/animation.html (offline meshcat animation, see
runtime/animate.py; --no-animate skips it).  Default DIR: out/<scenario>.
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import sys
import time
from pathlib import Path

from .plant import MissingModel
from .scenario import SCENARIO_SCHEMA, ScenarioError, build, builtin_names, load_scenario
from .schema import SchemaError, check_value

DEFAULT_SCENARIO = "obstacles"  # the leashed pair through obstacles with the safety layer (paper Fig. 3c)


def add_results(built, log) -> None:
    """The run's results in `log.diagnostics` / `log.results` (summary.json): per-agent controller
    statistics and walk metrics, the leash statistics, the QP statistics and the safety distances.
    Shared by `python -m runtime.simulate` and `python -m runtime.campaign`."""
    from .gait import walk_metrics, window_metrics

    for n, c in built.controllers.items():
        a = log.agents[n]
        coords = built.plants[n].model.coordinates
        log.diagnostics.setdefault("controller", {})[n] = {
            "type": "hzd", "design": getattr(c, "design", "default"), "saturated_ticks": c.stats.saturated_ticks,
            "saturated_joints": c.stats.saturated_joints,
            "correction_time": c.correction, "corrections": c.stats.corrections,
            "correction_skipped": c.stats.correction_skipped, "correction_max": c.stats.correction_max,
            "correction_max_rate": c.stats.correction_max_rate, "mass_estimate": getattr(c, "mass_estimate", 0.0), "mass_scale": c.mass_scale,
            "walk": walk_metrics(log.t, a.q, coords, c.gait.period)}
        log.results.setdefault("walk_last_5s", {})[n] = window_metrics(log.t, a.q, coords, c.gait.period, 5.0)
    if built.leash is not None:
        from .leash import summarize

        log.results["leash"] = summarize(log, built.leash.params)
    if built.safety is not None:
        q = built.safety
        log.results["qp"] = q.summary()
        d = log.channels["safety/min_distance"]
        log.results["safety"] = {"min_distance": float(np.min(d)) if len(d) else None, "h_min": q.p.h_min,
                                 "violations": int(np.count_nonzero(d < q.p.h_min)),
                                 "first_violation": float(log.t[np.argmax(d < q.p.h_min)]) if np.any(d < q.p.h_min)
                                 else None, "closest": q.closest}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m runtime.simulate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=DEFAULT_SCENARIO, help=f"built-in name or .toml file (default: {DEFAULT_SCENARIO})")
    ap.add_argument("--duration", type=float, help="override the scenario's duration (s)")
    ap.add_argument("--out", type=Path, help="output folder (default: out/<scenario>)")
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    ap.add_argument("--animate", action=argparse.BooleanOptionalAction, default=True,
                    help="write DIR/animation.html, an offline browser animation of the run (default: on)")
    ap.add_argument("--list", action="store_true", help="list the built-in scenarios and exit")
    ap.add_argument("--reference", action="store_true",
                    help="run the reference path (SimOptions(fast=False)): slower, the same results (README 'Speed')")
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
        if args.reference:
            sc.options = {**sc.options, "fast": False}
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
    log = built.simulator.run(built.initial, sc.duration, meta={"scenario": sc.resolved(), "description": sc.description})
    add_results(built, log)
    log.save(out)
    from .plots import plot_overview, plot_walk

    plot = plot_overview(log, out / "overview.png", f"{sc.name}: {sc.description}")
    if built.controllers:
        plot = plot_walk(log, out / "walk.png", f"{sc.name}: {sc.description}")
    if built.leash is not None:
        from .plots import plot_leash

        plot = plot_leash(log, out / "leash.png", (built.leash.params.r_min, built.leash.params.r_max),
                          f"{sc.name}: {sc.description}")
    if built.safety is not None and len(built.safety.track):
        from .plots import plot_safety

        plot = plot_safety(log, out / "safety.png", built.safety.p.track(), built.safety.p.h_min,
                           f"{sc.name}: {sc.description}")
    written = [out / "log.npz", out / "summary.json", plot]
    if args.animate:
        from .animate import AnimateError, write_animation

        try:
            written.append(write_animation(out))
        except AnimateError as exc:
            print(f"  animate: skipped: {exc}")
    s = log.summary()
    print(f"  status: {s['status']}" + (f" ({s['reason']})" if s["reason"] else ""))
    print(f"  simulated {s['duration']:.3f} s in {s['wall_time']:.2f} s wall "
          f"({s['real_time_factor'] or 0:.2f}x real time), {s['n_events']} events: {json.dumps(s['events'])}")
    print(f"  max contact drift {s['max_constraint_drift']:.2e} m, projections {s['diagnostics']['projections']}")
    for n, c in s["diagnostics"].get("controller", {}).items():
        corr = (f"; post-impact corrections: {c['corrections']} (largest |y| {c['correction_max']:.3g}, |dy| "
                f"{c['correction_max_rate']:.3g}), {c['correction_skipped']} entries too short for "
                f"{c['correction_time']:g} s" if c.get("correction_time") else "; post-impact correction off")
        print(f"  {n}: hzd outputs '{c['design']}', torque saturated in {c['saturated_ticks']} ticks{corr}")
        w = c.get("walk", {})
        if "yaw_last_stride_deg" in w:
            print(f"  {n}: yaw {w['yaw_start_deg']:.2f} deg at the start; stride-averaged {w['yaw_first_stride_deg']:.2f} "
                  f"in the first stride, {w['yaw_last_stride_deg']:.2f} in the last; "
                  f"speed over the last strides {w['speed_last_strides']:.3f} m/s along {w['heading_last_strides_deg']:.2f} deg")
    for n, w in s.get("walk_last_5s", {}).items():
        if w.get("window_s"):
            print(f"  {n}: over the last {w['window_s']:.1f} s: speed {w['speed']:.4f} m/s along {w['direction_deg']:.2f} deg, "
                  f"stride-averaged heading {w['heading_deg']:.2f} deg")
    if "leash" in s:
        for part in ("whole_run", "last_5s"):
            L = s["leash"][part]
            print(f"  leash ({part.replace('_', ' ')}): r in [{L['r_min']:.3f}, {L['r_max']:.3f}] m (band {s['leash']['band']}), "
                  f"{L['time_outside_band']:.2f} s outside the band (at most {100 * L['distance_outside_band_max']:.1f} cm), "
                  f"|F| max {L['F_max']:.1f} N, mean {L['F_mean']:.2f} N, mean theta {L['theta_mean_deg']:.2f} deg")
    if "qp" in s:
        Q, S = s["qp"], s["safety"]
        print(f"  qp ({Q['formulation']}{', exact' if Q.get('exact') else ''}): {Q['ticks_with_active_row']} ticks with an "
              f"active row ({Q.get('warm_started', 0)} solved from the previous active set), {Q['solves']} PIQP solves, "
              f"shortcut {100 * Q['shortcut_share']:.1f} % of ticks, infeasible {Q['infeasible']} "
              f"(fallbacks {Q['fallback']}), iterations median {Q['iterations_median']:g} max {Q['iterations_max']}, "
              f"solve median {Q['solve_time_median_us']:.0f} us p99 {Q['solve_time_p99_us']:.0f} us")
        if S["min_distance"] is not None and S["closest"].get("agent"):
            c = S["closest"]
            print(f"  safety: min distance {S['min_distance']:.3f} m (h_min {S['h_min']:g} m), {S['violations']} ticks "
                  f"violating; closest: {c['agent']} {c['point']} to obstacle {c['obstacle']} {c['obstacle_xy']} at "
                  f"t = {c['time']:.3f} s")
    for key in ("negative_normal_force", "slipping", "penetration"):
        if s["diagnostics"].get(key):
            print(f"  warning: {key.replace('_', ' ')}: {json.dumps(s['diagnostics'][key])}")
    print(f"  wrote {', '.join(str(w) for w in written)}  ({time.perf_counter() - t0:.1f} s)")
    return 0 if log.status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
