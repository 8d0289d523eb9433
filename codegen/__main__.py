"""`python -m codegen`: URDF -> CasADi -> C -> generated/lib<name>.so (+ manifest, wrapper).

    python -m codegen                          # every spec in codegen/robots/ and the leash library (= make codegen)
    python -m codegen codegen/robots/human.toml
    python -m codegen any.urdf --name NAME     # any tree-structured URDF: all links as frames
    options: --out DIR  --force  --jobs N  --opt -O1
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .emit import DEFAULT_CFLAGS, DEFAULT_OUT, generate_leash, generate_model
from .errors import ModelError
from .spec import RobotSpec, load_spec

ROBOTS = Path(__file__).resolve().parent / "robots"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m codegen", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("source", nargs="*", help="robot spec (.toml) or URDF (.urdf) files; default: codegen/robots/*.toml")
    ap.add_argument("--name", help="model name for a bare URDF (default: the URDF file stem)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (default: generated/)")
    ap.add_argument("--force", action="store_true", help="rebuild even if up to date")
    ap.add_argument("--jobs", type=int, default=None, help="parallel gcc jobs (default: all cores)")
    ap.add_argument("--gravity", type=float, default=None, help="gravity for a bare URDF (default 9.81 m/s^2)")
    ap.add_argument("--opt", default=DEFAULT_CFLAGS[0], help="gcc optimisation flag (default: -O1)")
    args = ap.parse_args(argv)
    sources = [Path(s) for s in args.source] or sorted(ROBOTS.glob("*.toml"))
    if args.name and (len(sources) != 1 or sources[0].suffix != ".urdf"):
        ap.error("--name goes with exactly one .urdf source")
    cflags = (args.opt, *DEFAULT_CFLAGS[1:])
    t0 = time.perf_counter()
    try:
        for src in sources:
            if src.suffix == ".toml":
                spec = load_spec(src)
            elif src.suffix == ".urdf":
                if not src.is_file():
                    raise ModelError(src, "file not found")
                spec = RobotSpec(name=args.name or src.stem, urdf=src.resolve(),
                                 gravity=9.81 if args.gravity is None else args.gravity)
            else:
                raise ModelError(src, "expected a robot spec (.toml) or a URDF (.urdf)")
            generate_model(spec, args.out, force=args.force, cflags=cflags, jobs=args.jobs)
        if not args.source:
            generate_leash(args.out, force=args.force, cflags=cflags, jobs=args.jobs)
    except (ModelError, RuntimeError) as exc:
        print(f"codegen: error: {exc}", file=sys.stderr)
        return 2
    print(f"codegen: done in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
