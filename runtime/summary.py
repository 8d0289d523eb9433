"""`python -m runtime.summary`: what the generated library holds (models, sizes, functions)."""
from __future__ import annotations

import sys

import numpy as np


def main() -> int:
    import generated

    try:
        names = generated.available()
        if not names:
            generated.manifest()
    except generated.GeneratedLibraryMissing as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for name in names:
        m = generated.load(name)
        info = m.info
        print(f"{name}: n = {m.n} coordinates, m = {m.m} inputs, mass {m.mass:.3f} kg, "
              f"library generated/{info['library']} (from {info['urdf']})")
        print(f"  coordinates: {', '.join(m.coordinates)}")
        print(f"  frames: {', '.join(m.frames)}")
        if m.contact_sets:
            print(f"  contact sets: {', '.join(m.contact_sets)}")
        if m.leash:
            print(f"  leash point: {m.leash['frame']} (feels {'+' if m.leash['sign'] > 0 else '-'}F)")
        q = np.zeros(m.n)
        ev = np.linalg.eigvalsh(m.mass_matrix(q))
        print(f"  D(0): eigenvalues in [{ev[0]:.4g}, {ev[-1]:.4g}]; "
              f"{len(m.functions)} functions, {sum(f['instructions'] for f in info['functions'].values())} "
              f"SX instructions; build {sum(info['timings_s'].values()):.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
