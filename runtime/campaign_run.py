"""One campaign run on a worker (runtime/campaign.py): the scenario with the run's variations,
simulated, summarised by the normal simulate machinery (runtime.simulate.add_results), and its
row; a failing run's log.npz + summary.json travel back as bytes (workers need not share the
client's filesystem)."""
from __future__ import annotations

import math
import tempfile
import time
import traceback
from pathlib import Path

from . import variations as V
from .campaign_rows import FALLS, NAMES, categorize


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


def apply_options(sc, cfg: dict) -> None:
    """The campaign-wide scenario options: `leash` ("rigid" / "cable": the leash kind; absent or
    "scenario": the scenario's own)."""
    kind = cfg.get("leash", "scenario")
    if kind not in (None, "scenario"):
        if sc.leash is None:
            raise ValueError(f"scenario '{sc.name}' has no [leash]: --leash {kind} needs one")
        sc.leash.kind = kind


def build_run(task: dict):
    """(built, installed) for a task: the scenario with the run's variations applied."""
    from .scenario import build, load_scenario

    cfg = task["config"]
    v = V.Variations.from_dict(cfg["variations"])
    sc = load_scenario(cfg["scenario"])
    apply_options(sc, cfg)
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
    ob = task["params"].get("obstacles")
    fm = None
    if ob is not None and built.safety is not None:  # what the field leaves the pair (runtime/passable.py)
        from .passable import field_margin

        fm = field_margin(built, ob["list"], ob["path"][1])
    log = built.simulator.run(built.initial, sc.duration, meta={
        "scenario": sc.resolved(), "description": sc.description,
        "campaign": {"run": task["run"], "seed": task["seed"], "variation": task["params"]}})
    inst.remove()
    add_results(built, log)
    row = _base_row(task)
    if ob is not None:
        row.update(field_margin=fm, field_passable=fm is not None)
    cat, agent = categorize(log.status, log.reason)
    res = log.results
    S, Q, L = res.get("safety") or {}, res.get("qp") or {}, res.get("leash") or {}
    md = S.get("min_distance")
    row.update(leash_kind=sc.leash.kind if sc.leash is not None else "")
    row.update(status=log.status, category=cat, fall=cat in FALLS, fall_agent=agent if cat in FALLS else "",
               reason=log.reason, sim_time=float(log.t[-1]) if len(log.t) else 0.0,
               min_distance=md if md is not None and math.isfinite(md) else None,
               closest_agent=(S.get("closest") or {}).get("agent", ""), violations=S.get("violations"),
               first_violation=S.get("first_violation"), collision=bool(S.get("violations")))
    if Q:
        row.update(qp_infeasible=Q["infeasible"], fallback_slack=Q["fallback"]["slack"],
                   fallback_baseline=Q["fallback"]["baseline"],
                   first_fallback=(Q["first_fallbacks"][0]["time"] if Q["first_fallbacks"] else None),
                   last_fallback=Q.get("last_fallback"), qp_active_ticks=Q["ticks_with_active_row"],
                   heading_conflicts=(Q.get("heading") or {}).get("conflicts", 0))
        pl = (Q.get("heading") or {}).get("plan")
        if pl:  # what the planned path predicts every point keeps beyond h_min and its layer margin (m)
            row.update(plan_margin=pl.get("predicted_margin", pl["margin"]), plan_straight=pl.get("straight"))
    if L:
        row.update(leash_r_min=L["whole_run"]["r_min"], leash_r_max=L["whole_run"]["r_max"],
                   leash_F_max=L["whole_run"]["F_max"])
    for n, c in built.controllers.items():
        if f"speed_{n}" in row:
            a = log.agents[n]
            w = window_metrics(log.t, a.q, a.coordinates, c.gait.period, min(5.0, max(0.5 * sc.duration, c.gait.period)))
            row[f"speed_{n}"] = w.get("speed")
    files = {}
    failing = cat != "ok" or row["collision"]
    if task["keep"] == "all" or (task["keep"] == "failing" and failing):
        with tempfile.TemporaryDirectory() as tmp:
            log.save(tmp)
            files = {f: (Path(tmp) / f).read_bytes() for f in ("log.npz", "summary.json")}
    return row, files
