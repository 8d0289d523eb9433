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
                        crash.txt for a crash, always); --keep all keeps every run, --keep none none
                        (a kept run takes about 0.8 MB per simulated second)

An interrupted campaign (Ctrl-C) keeps the rows finished so far; running it again with the same
options and DIR, or `--resume --out DIR`, computes only the missing runs.

Outcome categories (column `category`, from the simulator's stop reasons, runtime/simulator.py):
  ok          finished the duration
  fall        "<agent> fell: base height ... below ..."
  trip        a swing foot "went ... into the ground" (the touchdown order left the designed cycle, or
              the foot was driven back down before its guard armed) or a designed simultaneous
              touchdown that was not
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
import hashlib
import json
import math
import signal
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from . import variations as V
from .campaign_report import plot, summarize
from .campaign_rows import (CATEGORIES, COLUMNS, FALLS, NAMES, VOLATILE, CampaignError, RowWriter, categorize,
                            format_row, keep_files, read_rows, write_rows)
from .campaign_run import _base_row, apply_options, build_run, execute

__all__ = ["main", "run_campaign", "parser", "execute", "build_run", "categorize", "summarize", "plot", "read_rows",
           "write_rows", "format_row", "RowWriter", "keep_files", "CampaignError", "COLUMNS", "NAMES", "CATEGORIES",
           "FALLS", "VOLATILE"]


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
    ap.add_argument("--leash", choices=("scenario", "rigid", "cable"), default="scenario",
                    help="leash kind of every run: the scenario's own (default), the rigid actuated leash, or a cable "
                         "that only pulls ([leash] kind)")
    ap.add_argument("--resume", action="store_true", help="continue the campaign in --out with its stored options")
    ap.add_argument("--keep", choices=("failing", "all", "none"), default="failing",
                    help="which runs keep DIR/runs/run_NNNNN (log.npz + summary.json; ~0.8 MB per simulated second): "
                         "failing ones (default), all, none")
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    g = ap.add_argument_group("obstacle field (runtime/variations.py: ObstacleField)")
    g.add_argument("--obstacles", action=argparse.BooleanOptionalAction, default=True,
                   help="random obstacle fields (--no-obstacles: the scenario's own)")
    g.add_argument("--obstacle-density", type=_pair, default=d.obstacles.density, metavar="LO,HI",
                   help=f"obstacles per metre of path (default {d.obstacles.density[0]:g},{d.obstacles.density[1]:g})")
    g.add_argument("--obstacle-radius", type=_pair, default=d.obstacles.radius, metavar="LO,HI",
                   help=f"radius range, m (default {d.obstacles.radius[0]:g},{d.obstacles.radius[1]:g})")
    g.add_argument("--obstacle-lateral", type=float, default=d.obstacles.lateral, help=f"|y| of the centres, m (default {d.obstacles.lateral:g})")
    g.add_argument("--obstacle-gap", type=float, default=d.obstacles.gap, help=f"free path ahead of the dog's start, m (default {d.obstacles.gap:g}: the time the person needs to follow "
                   "the dog sideways)")
    g.add_argument("--obstacle-spacing", type=float, default=d.obstacles.spacing, help=f"smallest centre distance, m (default {d.obstacles.spacing:g})")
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
        apply_options(sc, config)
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
           "keep": args.keep, "leash": getattr(args, "leash", "scenario"), "variations": _variations(args).as_dict()}
    from .scenario import ScenarioError, load_scenario

    try:
        sc = load_scenario(args.scenario)
        apply_options(sc, cfg)
    except (ScenarioError, ValueError) as exc:
        raise CampaignError(str(exc)) from None
    duration = sc.duration if args.duration is None else args.duration
    if not math.isfinite(duration) or duration <= 0:
        raise CampaignError(f"--duration: must be > 0, got {duration:g}")
    cfg["duration"] = float(duration)
    cfg["scenario_resolved"] = json.loads(json.dumps(sc.resolved(), default=str))
    return cfg


def _same(a: dict, b: dict) -> list[str]:
    keys = ("scenario", "seed", "qp", "keep", "leash", "duration", "variations", "scenario_resolved")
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
                                            "leash": stored.get("leash", "scenario"),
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
             + ("" if config["qp"] else ", no QP")
             + (f", {config['leash']} leash" if config.get("leash", "scenario") != "scenario" else ""))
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
                        "keep": config["keep"]}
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
                  f"h_min {h_min:g} m; {s['inside_an_obstacle']} runs inside an obstacle); collisions by agent "
                  f"{json.dumps(s['collisions_by_agent'])}")
        sf = s["stops_and_fallbacks"]
        if sf["stopped"] and sf["with_fallback"]:
            print(f"campaign: {sf['with_fallback']} of {sf['stopped']} stopped runs had a QP fallback before the stop "
                  f"(first fallback to stop: median {sf['first_fallback_to_stop']['median']:.2f} s)")
        if s["by_field_margin"]:  # runtime/passable.py: the clearance the field leaves within the heading limits
            print("campaign: by the field's margin (m beyond h_min that a path within the heading limits keeps): "
                  + ", ".join(f"{b['field_margin']}: {b['runs']} runs, {b['collisions']} collisions, {b['falls']} falls"
                              for b in s["by_field_margin"]))
        if s["by_plan_margin"]:  # runtime/passable.py: what the planned path predicts the points keep
            def _bin(b):
                lo, hi = b["plan_margin"]
                return f"<{hi:g}" if lo is None else f">={lo:g}" if hi is None else f"{lo:g}..{hi:g}"

            print("campaign: by the plan's predicted margin (m beyond h_min + the layer's margins): "
                  + ", ".join(f"{_bin(b)}: {b['runs']} runs, {b['collisions']} collisions, {b['falls']} falls"
                              for b in s["by_plan_margin"] if b["runs"]))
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
