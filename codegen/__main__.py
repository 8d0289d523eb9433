"""`python -m codegen`: URDF -> CasADi -> C -> generated/lib<name>.so (+ manifest, wrapper).

    python -m codegen                          # every spec in codegen/robots/, the leash library and the C kernels (= make codegen)
    python -m codegen codegen/robots/human.toml
    python -m codegen any.urdf --name NAME     # any tree-structured URDF: all links as frames
    python -m codegen arm.urdf --fixed-base    # an arm or a hand: the root link welded to the world
    options: --out DIR  --force  --jobs N  --opt -O1  --strict-inertia
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .library.emit import DEFAULT_CFLAGS, DEFAULT_OUT, generate_leash, generate_model, load_manifest
from .library.kernels import generate_kernels
from .model.errors import ModelError
from .model.spec import RobotSpec, load_spec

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
    ap.add_argument("--fixed-base", action="store_true",
                    help="weld the root link to the world (arms, hands): no floating-base coordinates")
    ap.add_argument("--strict-inertia", action="store_true",
                    help="make every inertia warning an error (a link lumped with others, a tiny violation)")
    args = ap.parse_args(argv)
    sources = [Path(s) for s in args.source] or sorted(ROBOTS.glob("*.toml"))
    if args.name and (len(sources) != 1 or sources[0].suffix == ".toml"):
        ap.error("--name goes with exactly one .urdf source")
    cflags = (args.opt, *DEFAULT_CFLAGS[1:])
    t0 = time.perf_counter()
    built = []
    try:
        for src in sources:
            if src.suffix == ".toml":
                spec = load_spec(src)
                spec.fixed_base = spec.fixed_base or args.fixed_base
                spec.strict_inertia = spec.strict_inertia or args.strict_inertia
            elif src.suffix in (".urdf", ".xacro", ".xml"):
                if not src.is_file():
                    raise ModelError(src, "file not found")
                # a bare URDF: every link a frame, no feet, unconstrained forward dynamics ("flight")
                spec = RobotSpec(name=args.name or src.stem.split(".")[0], urdf=src.resolve(),
                                 gravity=9.81 if args.gravity is None else args.gravity, extra_sets=[()],
                                 fixed_base=args.fixed_base, strict_inertia=args.strict_inertia)
            else:
                raise ModelError(src, "expected a robot spec (.toml) or a URDF (.urdf)")
            if generate_model(spec, args.out, force=args.force, cflags=cflags, jobs=args.jobs):
                built.append(spec.name)
        if not args.source:
            generate_leash(args.out, force=args.force, cflags=cflags, jobs=args.jobs)
            generate_kernels(args.out, force=args.force, cflags=cflags)
    except (ModelError, RuntimeError, OSError) as exc:
        print(f"codegen: error: {exc}", file=sys.stderr)
        return 2
    if built:
        print(cost_summary(load_manifest(args.out), built))
    print(f"codegen: done in {time.perf_counter() - t0:.1f} s")
    return 0


def cost_summary(manifest: dict, names: list[str]) -> str:
    """One line per built model: coordinates, bodies, SX instructions, C size, timings."""
    lines = ["codegen cost:  model                n  (mimic)  frames  SX instr.   C MB  symbolic  C emit    gcc   total"]
    for name in names:
        m = manifest["models"][name]
        t, c = m["timings_s"], m.get("cost", {})
        total = t["symbolic"] + t["c_emission"] + t["gcc"]
        lines.append(f"               {name:<18s} {m['n']:3d}  {len(m.get('mimic') or {}):5d}  {len(m['frames']):7d}  "
                     f"{c.get('sx_instructions', 0):9d}  {c.get('c_bytes', 0) / 1e6:5.2f}  {t['symbolic']:7.1f} s "
                     f"{t['c_emission']:5.1f} s {t['gcc']:5.1f} s {total:5.1f} s")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
