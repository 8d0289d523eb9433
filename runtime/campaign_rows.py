"""The campaign's rows (runtime/campaign.py): columns, outcome categories from the simulator's
stop reasons, and runs.csv on disk (appended as runs finish, a partial last line dropped)."""
from __future__ import annotations

import csv
import io
import json
import os
import re
import shutil
from pathlib import Path


class CampaignError(Exception):
    """Bad input or an unusable output folder: `campaign: error: <message>`, exit 2."""


FALLS = ("fall", "trip", "overdue")
CATEGORIES = ("ok", *FALLS, "diverged", "error", "crash", "other")
COLUMNS: list[tuple[str, str]] = [
    ("run", "int"), ("seed", "int"), ("status", "str"), ("category", "str"), ("fall", "bool"),
    ("fall_agent", "str"), ("collision", "bool"), ("reason", "str"), ("sim_time", "float"),
    ("min_distance", "float"), ("closest_agent", "str"), ("violations", "int"), ("first_violation", "float"),
    ("qp_infeasible", "int"), ("fallback_slack", "int"), ("fallback_baseline", "int"), ("first_fallback", "float"),
    ("last_fallback", "float"), ("qp_active_ticks", "int"),
    ("heading_conflicts", "int"), ("speed_dog", "float"), ("speed_human", "float"), ("leash_r_min", "float"), ("leash_r_max", "float"),
    ("leash_F_max", "float"), ("leash_kind", "str"), ("n_obstacles", "int"), ("obstacle_density", "float"),
    ("field_margin", "float"), ("field_passable", "bool"), ("plan_margin", "float"), ("plan_straight", "float"),
    ("push_agent", "str"), ("push_time", "float"), ("push_angle_deg", "float"), ("push_force", "float"),
    ("push_duration", "float"), ("mass_scale_dog", "float"), ("mass_scale_human", "float"),
    ("noise_sigma_r", "float"), ("noise_sigma_theta", "float"), ("noise_bias_r", "float"),
    ("noise_bias_theta", "float"), ("variant_dog", "int"), ("variant_human", "int"), ("wall_time", "float"),
    ("kept", "str"), ("obstacles", "json"),
]
NAMES = [c for c, _ in COLUMNS]
VOLATILE = ("wall_time",)  # the only columns that differ between two runs of the same seed
ADDED = ("leash_r_min", "plan_margin", "plan_straight")  # columns added since the first 1000-run campaign (2026-12-22): read_rows(older=True)
#                          reads a folder written before them (the column left empty); --resume refuses it


# ---------------------------------------------------------------------- outcome categories
_AGENT = re.compile(r"^t = [-\d.e]+ s: (\w+)")


def categorize(status: str, reason: str) -> tuple[str, str]:
    """(category, agent) of a run from its log status and stop reason (module docstring)."""
    if status == "ok":
        return "ok", ""
    if status == "crash":
        return "crash", ""
    m = _AGENT.match(reason or "")
    agent = m.group(1) if m else ""
    r = reason or ""
    if " fell: " in r:
        cat = "fall"
    elif "into the ground" in r or "designed to be simultaneous" in r:
        cat = "trip"
    elif "is overdue" in r:
        cat = "overdue"
    elif "runaway velocity" in r or "became NaN" in r:
        cat = "diverged"
    elif "controller raised" in r or "the controller's" in r:
        cat, agent = "error", ""
    elif "interrupted by the user" in r:
        cat = "interrupted"
    else:
        cat = "other"
    return cat, agent


# ---------------------------------------------------------------------- rows on disk
def _fmt(v, kind: str) -> str:
    if v is None:
        return ""
    if kind == "bool":
        return "1" if v else "0"
    if kind == "json":
        return json.dumps(v, separators=(",", ":"))
    if kind == "float":
        return repr(float(v))
    return str(v)


def format_row(row: dict) -> dict[str, str]:
    return {c: _fmt(row.get(c), k) for c, k in COLUMNS}


def _parse(v: str, kind: str):
    if v == "":
        return None
    if kind == "int":
        return int(v)
    if kind == "float":
        return float(v)
    if kind == "bool":
        return v == "1"
    if kind == "json":
        return json.loads(v)
    return v


def read_rows(path: Path, older: bool = False) -> list[dict]:
    """The complete rows of a runs.csv (a partial last line from an interrupted write is dropped).
    older: also a runs.csv written before the columns ADDED (those left None), for reading only."""
    if not path.exists():
        return []
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    rows, seen = [], set()
    reader = csv.DictReader(io.StringIO(text))
    missing = ()
    if reader.fieldnames is not None and reader.fieldnames != NAMES:
        missing = tuple(c for c in ADDED if c not in reader.fieldnames)  # written before these were added
        if not (older and missing and reader.fieldnames == [c for c in NAMES if c not in missing]):
            raise CampaignError(f"{path}: its columns are not this version's ({len(reader.fieldnames)} vs "
                                f"{len(NAMES)}); use another --out")
    for r in reader:
        for c in missing:
            r[c] = ""
        if None in r or any(r[c] is None for c in NAMES):
            continue
        try:
            row = {c: _parse(r[c], k) for c, k in COLUMNS}
        except (ValueError, json.JSONDecodeError):
            continue
        if row["run"] not in seen:
            seen.add(row["run"])
            rows.append(row)
    return rows


def write_rows(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, NAMES)
        w.writeheader()
        for r in rows:
            w.writerow(format_row(r))
    os.replace(tmp, path)


class RowWriter:
    """Appends rows to runs.csv as they finish (flushed and synced: an interrupt keeps them)."""

    def __init__(self, path: Path, rows: list[dict]) -> None:
        write_rows(path, rows)  # a clean file (drops a partial line of an earlier interrupt)
        self.f = path.open("a", newline="")
        self.w = csv.DictWriter(self.f, NAMES)

    def add(self, row: dict) -> None:
        self.w.writerow(format_row(row))
        self.f.flush()
        os.fsync(self.f.fileno())

    def close(self) -> None:
        self.f.close()


def keep_files(out: Path, run: int, files: dict) -> str:
    if not files:
        return ""
    d = out / "runs" / f"run_{run:05d}"
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    for name, data in files.items():
        (d / name).write_bytes(data)
    return str(d.relative_to(out))
