"""Campaigns side by side: `python -m runtime.campaign_compare DIR [DIR ...] [--common]`.

One markdown row per campaign folder (runtime/campaign.py writes them), from its runs.csv through
the same summary as its summary.json (runtime/campaign_report.py: summarize): ok, collisions (by
the agent that came closest), runs inside an obstacle, falls by agent, runaways, crashes, runs with
an infeasible QP tick, stopped runs with a QP fallback before the stop, and the smallest distance.
Run i of every campaign with the same --seed has the same variations (runtime/variations.py), so
with `--common` only the runs present in every folder are counted and a paired table follows:
for each campaign after the first, the runs whose collision / fall outcome differs from the
first's.  Bad input (no runs.csv): `campaign_compare: error: ...`, exit 2.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .campaign_report import summarize
from .campaign_rows import CampaignError, read_rows


def load(folder: Path) -> tuple[dict, list[dict]]:
    """(campaign.json, rows) of a campaign folder."""
    csv = folder / "runs.csv"
    if not csv.exists():
        raise CampaignError(f"{folder}: no runs.csv (not a campaign folder)")
    cfg_path = folder / "campaign.json"
    cfg = json.loads(cfg_path.read_text()) if cfg_path.exists() else {}
    return cfg, read_rows(csv, older=True)


def _label(folder: Path, cfg: dict) -> str:
    parts = [folder.name]
    if cfg.get("qp") is False:
        parts.append("no QP")
    if cfg.get("leash") not in (None, "scenario"):
        parts.append(f"{cfg['leash']} leash")
    sc = cfg.get("scenario")
    if sc and sc != "obstacles":
        parts.append(Path(str(sc)).stem)
    return ", ".join(dict.fromkeys(parts))


def row(label: str, s: dict) -> str:
    """One markdown row of a summary (summarize)."""
    n = s["runs"]
    fa = s["falls_by_agent"]
    sf = s["stops_and_fallbacks"]
    md = s["min_distance"]
    ci = s["rates"]["collision_ci95"]
    coll = ", ".join(f"{a} {k}" for a, k in s["collisions_by_agent"].items())
    dist = "-" if md is None else f"{md['min']:.3f} m ({md['median']:.3f} m)"
    return (f"| {label} | {n} | {s['ok']} | {s['collisions']} ({coll or '-'}; "
            f"{100 * ci[0]:.0f}-{100 * ci[1]:.0f} %) | {s['inside_an_obstacle']} | "
            f"{s['falls']} (" + ", ".join(f"{a} {k}" for a, k in fa.items()) + f") | {s['categories']['diverged']} | "
            f"{s['crashes']} | {s['qp_infeasible']} | {sf['with_fallback']} of {sf['stopped']} | {dist} |"
            if n else f"| {label} | 0 | | | | | | | | | |")


HEADER = ("| campaign | runs | ok (no violation) | collisions (closest agent; 95 % CI) | inside an obstacle | falls "
          "| diverged | crashes | QP infeasible (runs) | stopped with a QP fallback before | min distance (median) |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|")


def paired(rows_a: list[dict], rows_b: list[dict]) -> dict:
    """Outcome changes from campaign a to b on the runs both have: collisions and falls."""
    a = {r["run"]: r for r in rows_a}
    b = {r["run"]: r for r in rows_b}
    common = sorted(a.keys() & b.keys())
    out = {"runs": len(common)}
    for key in ("collision", "fall"):
        out[key] = {"both": sum(a[i][key] and b[i][key] for i in common),
                    "only_first": sum(a[i][key] and not b[i][key] for i in common),
                    "only_second": sum(b[i][key] and not a[i][key] for i in common)}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m runtime.campaign_compare", description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", type=Path, help="campaign folders (runtime.campaign --out)")
    ap.add_argument("--common", action="store_true", help="count only the runs every folder has, and pair them")
    args = ap.parse_args(argv)
    try:
        loaded = [(f, *load(f)) for f in args.folders]
    except CampaignError as exc:
        print(f"campaign_compare: error: {exc}", file=sys.stderr)
        return 2
    if args.common:
        keep = set.intersection(*({r["run"] for r in rows} for _, _, rows in loaded))
        loaded = [(f, cfg, [r for r in rows if r["run"] in keep]) for f, cfg, rows in loaded]
    print(HEADER)
    for f, cfg, rows in loaded:
        print(row(_label(f, cfg), summarize(rows, cfg, len(rows))))
    if args.common and len(loaded) > 1:
        f0, _, r0 = loaded[0]
        print(f"\npaired with {f0.name} (runs both have; first = {f0.name}):\n")
        print("| campaign | runs | collisions: both / only first / only this | falls: both / only first / only this |\n"
              "|---|---|---|---|")
        for f, cfg, rows in loaded[1:]:
            p = paired(r0, rows)
            c, fl = p["collision"], p["fall"]
            print(f"| {_label(f, cfg)} | {p['runs']} | {c['both']} / {c['only_first']} / {c['only_second']} | "
                  f"{fl['both']} / {fl['only_first']} / {fl['only_second']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
