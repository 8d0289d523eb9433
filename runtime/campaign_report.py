"""The campaign's summary.json and plots (runtime/campaign.py)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .campaign_rows import CATEGORIES, FALLS


def wilson(k: int, n: int, z: float = 1.96) -> list[float] | None:
    """95 % Wilson score interval of a rate k / n."""
    if n == 0:
        return None
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    # the interval holds its rate exactly at the ends (c + h rounds to just below 1 at k = n)
    return [0.0 if k == 0 else max(0.0, c - h), 1.0 if k == n else min(1.0, c + h)]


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


def margin_bins(rows: list[dict]) -> list[dict]:
    """Runs, collisions and falls by `field_margin` (runtime/passable.py: the clearance beyond h_min
    that some path within the heading limits keeps; "impassable": none, even at h_min)."""
    keys = sorted({r["field_margin"] for r in rows if r.get("field_margin") is not None})
    out = []
    for k in [None] + keys:
        sel = [r for r in rows if r.get("field_passable") is not None and r.get("field_margin") == k]
        if not sel:
            continue
        n, c, f = len(sel), sum(r["collision"] for r in sel), sum(r["fall"] for r in sel)
        out.append({"field_margin": "impassable" if k is None else k, "runs": n, "collisions": c, "falls": f,
                    "ok": sum(r["category"] == "ok" and not r["collision"] for r in sel)})
    return out


PLAN_BINS = (-0.1, 0.0, 0.1)  # m: the edges of `plan_bins`


def plan_bins(rows: list[dict]) -> list[dict]:
    """Runs, collisions and falls by `plan_margin` (what the planned path predicts every critical
    point keeps beyond h_min and the heading layer's own margin, the person where its lag model puts
    it: runtime/passable.py, plan), in the bins below -0.1, -0.1..0, 0..0.1 and from 0.1 m."""
    sel_all = [r for r in rows if r.get("plan_margin") is not None]
    if not sel_all:
        return []
    edges = (-np.inf, *PLAN_BINS, np.inf)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = [r for r in sel_all if lo <= r["plan_margin"] < hi]
        n, c, f = len(sel), sum(r["collision"] for r in sel), sum(r["fall"] for r in sel)
        out.append({"plan_margin": [None if np.isinf(lo) else float(lo), None if np.isinf(hi) else float(hi)],
                    "runs": n, "collisions": c, "falls": f, "collision_ci95": wilson(c, n)})
    return out


def _stopped_with_fallback(rows: list[dict]) -> tuple[list[dict], list[dict]]:
    """The stopped runs (a fall, trip, overdue touchdown or runaway), and those of them with a QP
    fallback before the stop."""
    stopped = [r for r in rows if r["category"] in (*FALLS, "diverged")]
    return stopped, [r for r in stopped if r["first_fallback"] is not None and r["first_fallback"] <= r["sim_time"]]


def fallback_before_stop(rows: list[dict]) -> dict:
    """How the stopped runs (a fall, trip, overdue touchdown or runaway) relate to the safety QP's
    fallbacks (runtime/safety.py: an infeasible QP solved again with slack, else the clipped
    baseline): how many had one before the stop, and the times from the first and from the last
    one to the stop (s)."""
    stopped, fb = _stopped_with_fallback(rows)
    with_fb = {r["run"] for r in fb}
    return {"stopped": len(stopped), "with_fallback": len(fb),
            "without_fallback": {c: sum(r["category"] == c and r["run"] not in with_fb for r in stopped)
                                 for c in (*FALLS, "diverged")},
            "first_fallback_to_stop": _stats(r["sim_time"] - r["first_fallback"] for r in fb),
            "last_fallback_to_stop": _stats(r["sim_time"] - r["last_fallback"] for r in fb
                                            if r["last_fallback"] is not None)}


def summarize(rows: list[dict], config: dict, requested: int) -> dict:
    n = len(rows)
    cat = {c: sum(r["category"] == c for r in rows) for c in CATEGORIES}
    coll = sum(r["collision"] for r in rows)
    falls = sum(r["fall"] for r in rows)
    agents = sorted({r["fall_agent"] for r in rows if r["fall"] and r["fall_agent"]})
    return {
        "runs": n, "requested": requested, "complete": n >= requested, "leash": config.get("leash", "scenario"),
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
        "collisions_by_agent": {a: sum(r["collision"] and r["closest_agent"] == a for r in rows)
                                for a in sorted({r["closest_agent"] for r in rows if r["collision"] and r["closest_agent"]})},
        "inside_an_obstacle": sum(r["min_distance"] is not None and r["min_distance"] < 0 for r in rows),
        "stops_and_fallbacks": fallback_before_stop(rows),
        "collisions_with_push": sum(r["collision"] and r["push_agent"] is not None for r in rows),
        "rates": {"collision": coll / n if n else None, "collision_ci95": wilson(coll, n),
                  "fall": falls / n if n else None, "fall_ci95": wilson(falls, n)},
        "min_distance": _stats(r["min_distance"] for r in rows),
        "leash_r_min": _stats(r["leash_r_min"] for r in rows),  # the person at the dog: a short leash
        "speed_dog": _stats(r["speed_dog"] for r in rows if r["category"] == "ok"),
        "speed_human": _stats(r["speed_human"] for r in rows if r["category"] == "ok"),
        "wall_time": {**(_stats(r["wall_time"] for r in rows) or {}), "total": sum(r["wall_time"] or 0 for r in rows)},
        "by_density": density_bins(rows),
        "by_field_margin": margin_bins(rows),
        "by_plan_margin": plan_bins(rows),
        "failing_runs": [r["run"] for r in rows if r["category"] != "ok" or r["collision"]],
        "config": config,
    }


def plot(rows: list[dict], out: Path, title: str, h_min: float | None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    fig, ax = plt.subplots(2, 5, figsize=(22, 7.5))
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
    # the stopped runs against the safety QP's fallbacks (fallback_before_stop)
    stopped, fb = _stopped_with_fallback(rows)
    if fb:
        lead = np.array([r["sim_time"] - r["first_fallback"] for r in fb])
        ax[0, 4].hist(np.clip(lead, 0.0, 3.0), bins=30, color="tab:red",
                      label=f"{len(fb)} of {len(stopped)} stopped runs had a fallback")
        ax[0, 4].legend(fontsize=7)
    ax[0, 4].set(xlabel="first QP fallback to the stop (s, clipped at 3)", ylabel="runs")
    for c, col in (("fall", "tab:blue"), ("trip", "tab:orange"), ("overdue", "tab:purple"), ("diverged", "tab:gray")):
        sel = [r for r in stopped if r["category"] == c]
        if sel:
            ax[1, 4].scatter([r["sim_time"] for r in sel], [(r["fallback_slack"] or 0) + (r["fallback_baseline"] or 0)
                                                             for r in sel], c=col, s=12, label=c)
    ax[1, 4].set(xlabel="stop time (s)", ylabel="QP fallback ticks in the run", yscale="symlog")
    if stopped:
        ax[1, 4].legend(fontsize=7)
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
            err = [[max(yy - c[0], 0.0) for yy, c in zip(y, ci)], [max(c[1] - yy, 0.0) for yy, c in zip(y, ci)]]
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
