"""The hand-written C kernels of the runtime (issue 11): `codegen/library/qp_kernels.c` (the safety
QP's cost, rows and exact optimum, paper eq. QP_otptimization) compiled by `make codegen` into
`generated/libqp_kernels.so`, registered in the manifest's `kernels` section with the hash of its
source and flags (rebuilt only when they change).  runtime/qp_kernels.py loads it with ctypes."""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import time
from pathlib import Path

from .emit import CODEGEN_DIR, DEFAULT_CFLAGS, DEFAULT_OUT, load_manifest, log

KERNELS = {"qp_kernels": "library/qp_kernels.c",  # library name -> its C source in codegen/
           "heading_rate": "library/heading_rate.c"}


def generate_kernels(out_dir: Path = DEFAULT_OUT, force: bool = False,
                     cflags: tuple[str, ...] = DEFAULT_CFLAGS) -> list[str]:
    """Compile every kernel library whose source or flags changed; returns the names built."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    built = []
    for name, src in KERNELS.items():
        source = CODEGEN_DIR / src
        h = hashlib.sha256(source.read_bytes())
        h.update(" ".join(cflags).encode())
        bh = h.hexdigest()
        lib = out_dir / f"lib{name}.so"
        old = load_manifest(out_dir).get("kernels", {}).get(name)
        if not force and old and old.get("build_hash") == bh and lib.exists():
            log(f"{name}: up to date ({lib.name})")
            continue
        t0 = time.perf_counter()
        tmp = lib.with_suffix(".so.tmp")
        cmd = ["gcc", *cflags, "-shared", str(source), "-o", str(tmp), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"gcc failed on {source.name}:\n{res.stderr[-4000:]}")
        os.replace(tmp, lib)
        manifest = load_manifest(out_dir)
        manifest.setdefault("kernels", {})[name] = {"library": lib.name, "source": f"codegen/{src}",
                                                    "build_hash": bh, "cflags": list(cflags)}
        (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
        log(f"{name}: gcc {time.perf_counter() - t0:.1f} s -> generated/{lib.name}")
        built.append(name)
    return built
