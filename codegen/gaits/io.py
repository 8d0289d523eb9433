"""Gait files in generated/gaits/ (format: docs/gait_format.md): write, read, warm-start data.

A gait file is plain JSON (floats written with Python's repr, so they round-trip exactly);
every array is a nested list with the collocation points along the first axis, so that
``np.array(domain["q"])`` is points x coordinates.
"""
from __future__ import annotations

import functools
import hashlib
import json
import subprocess
from pathlib import Path

import numpy as np

FORMAT = "guidedog.gait/1"
REPO = Path(__file__).resolve().parents[2]
GAITS_DIR = REPO / "generated" / "gaits"
SOURCES = ["codegen/gaits/collocation.py", "codegen/gaits/__main__.py", "codegen/gaits/model.py",
           "codegen/gaits/phase.py", "codegen/gaits/guess.py", "codegen/gaits/result.py", "codegen/gaits/io.py",
           "codegen/control/bezier.py", "codegen/model/dynamics.py", "codegen/model/spatial.py",
           "codegen/model/tree.py", "codegen/model/urdf.py", "codegen/model/spec.py"]


@functools.lru_cache(maxsize=1)
def git_describe() -> str | None:
    """`git describe --always --dirty` of the checkout, taken once per process (a run that writes
    several gaits must not call its own first output a dirty tree)."""
    try:
        return subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=12"], cwd=REPO,
                              capture_output=True, text=True, timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def source_info(extra: list[Path]) -> dict:
    """git describe of the repository and a sha256 over the sources, URDF and spec that made the gait."""
    h = hashlib.sha256()
    files = [REPO / s for s in SOURCES] + list(extra)
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return {"git": git_describe(), "sha256": h.hexdigest(),
            "files": [str(f.relative_to(REPO)) if f.is_relative_to(REPO) else str(f) for f in files]}


def to_jsonable(x):
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def write_gait(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(to_jsonable(data), indent=1) + "\n")
    tmp.replace(path)


def read_gait(path: Path) -> dict:
    data = json.loads(Path(path).read_text())
    if data.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} file (format {data.get('format')!r})")
    return data


def warm_start_blocks(data: dict, col) -> dict[str, np.ndarray]:
    """Physical block values of `col` from a stored gait (its first col.H domains), resampled in
    normalised domain time when the number of intervals differs."""
    doms = data["domains"]
    if [tuple(d["contact"]) for d in doms[:col.H]] != [col.contact(d) for d in range(col.H)]:
        raise ValueError("the stored gait has a different contact sequence")
    out: dict[str, np.ndarray] = {}
    for d in range(col.H):
        dm = doms[d]
        P = col.points(d)
        s_old = np.linspace(0.0, 1.0, len(dm["t"]))
        s_new = np.linspace(0.0, 1.0, P)
        for key, name in (("q", "q"), ("dq", "dq"), ("ddq", "ddq"), ("u", "u"), ("lambda", "lambda")):
            arr = np.array(dm[key], float).T  # rows x points
            if arr.size == 0:
                out[f"d{d}.{name}"] = np.zeros((0, P))
                continue
            out[f"d{d}.{name}"] = np.stack([np.interp(s_new, s_old, r) for r in arr])
        out[f"d{d}.T"] = np.array([[dm["duration"]]])
        if f"e{d}.impulse" in col.blocks and dm["next"]["impulse"] is not None:
            out[f"e{d}.impulse"] = np.array(dm["next"]["impulse"], float)[:, None]
    return out
