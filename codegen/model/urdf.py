"""The URDF front end: a URDF file -> a checked kinematic tree (issue 14).

`tree.read_tree` parses the URDF (its XML first checked by `urdf_check.py`) and lumps fixed links
into their moving bodies, whose inertias `inertia.py` checks; `build_tree` adds the one check
that needs the symbolic recursions of `dynamics.py`: the mass matrix, evaluated at random states,
must be regular.  It sits here, above both, so that the tree (numeric data) never imports the
dynamics built on it.
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from . import inertia as inertia_checks
from .dynamics import SymbolicModel
from .tree import KinematicTree, read_tree


def build_tree(path: str | Path, name: str | None = None, fixed_base: bool = False,
               strict_inertia: bool = False, check_regular: bool = True) -> KinematicTree:
    """Read a tree-structured URDF and return its kinematic tree (floating base unless
    `fixed_base`); `strict_inertia` turns inertia warnings into errors; `check_regular`
    evaluates the mass matrix at random states and rejects a singular one."""
    tree = read_tree(path, name, fixed_base=fixed_base, strict_inertia=strict_inertia)
    if check_regular:
        check_regular_mass_matrix(path, tree)
    return tree


def check_regular_mass_matrix(path: object, tree: KinematicTree) -> None:
    """Evaluate D(q) numerically and reject a singular one, naming the massless coordinates."""
    model = SymbolicModel(tree, gravity=0.0)
    D = ca.Function("D", [model.q], [model.crba()])
    lo = np.array([v if np.isfinite(v) else -np.pi for v in tree.limits("lower")])
    hi = np.array([v if np.isfinite(v) else np.pi for v in tree.limits("upper")])
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    if tree.floating_base:
        lo[:6], hi[:6] = -1.0, 1.0  # pitch away from the Euler singularity at +-pi/2

    def sample(rng):
        return rng.uniform(lo, hi)

    massless: dict[str, list[str]] = {}
    empty_links = set(tree.massless_links)
    for b in tree.bodies:
        if b.coord < 0:
            continue
        name = tree.coordinates[b.coord]
        massless.setdefault(name, []).extend(x for x in b.links if x in empty_links)
    inertia_checks.check_mass_matrix(path, tree.coordinates, lambda q: np.asarray(D(q)), sample, massless)
