"""Physical validity of the inertias of a kinematic tree (issue 14).

What the dynamics need is that every *moving body* -- the child link of a non-fixed joint plus
every link lumped into it through fixed joints, as the tree builder does -- has a mass >= 0 and
a rotational inertia about its centre of mass whose principal moments a <= b <= c are >= 0 and
satisfy the triangle inequality a + b >= c (the condition for a real mass distribution).  So:

  * a value that is not a finite number, or a negative mass, is an error at once;
  * each *lumped body* is checked with a tolerance relative to its own scale (the largest
    principal moment): violations below `NOISE` are rounding (a virtual link with moments
    -2e-22, 8e-23, 3e-6 lumped into a trunk), up to `TINY` they are warned about, beyond that
    (e.g. a principal moment of -0.02 kg m^2 on a leg) they are errors;
  * an individual link that is lumped with others only gets a warning when it violates the
    conditions on its own (a camera link whose tensor is fine once lumped), since only the
    lumped body enters the dynamics;
  * with ``strict`` (``--strict-inertia``, spec key ``strict_inertia = true``) every warning is
    an error;
  * finally the mass matrix must be regular: `check_mass_matrix` evaluates D(q) at random states
    and names the coordinates that carry no inertia (links without ``<inertial>`` are massless,
    as in Pinocchio, which is fine as long as something below them has mass).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ModelError

NOISE = 1e-9  # relative violation treated as rounding
TINY = 1e-3  # relative violation of a lumped body that is only warned about


def principal_moments(inertia: np.ndarray) -> np.ndarray:
    return np.linalg.eigvalsh(0.5 * (inertia + inertia.T))


def violation(inertia: np.ndarray) -> tuple[np.ndarray, float, float, str]:
    """(principal moments ascending, absolute violation, violation relative to the largest
    |moment|, what is violated) of an inertia about the COM; (.., 0, 0, "") when physical."""
    ev = principal_moments(inertia)
    scale = float(np.max(np.abs(ev))) if ev.size else 0.0
    if scale == 0.0:
        return ev, 0.0, 0.0, ""
    neg = max(-float(ev[0]), 0.0)
    tri = max(float(ev[2] - ev[0] - ev[1]), 0.0)
    if neg == 0.0 and tri == 0.0:
        return ev, 0.0, 0.0, ""
    if neg > NOISE * scale or neg >= tri:  # a negative moment is the more basic fault: name it first
        return ev, neg, neg / scale, "a negative principal moment"
    return ev, tri, tri / scale, "a violated triangle inequality (a + b < c)"


def _moments(ev: np.ndarray) -> str:
    return ", ".join(f"{v:.4g}" for v in ev)


def check_values(path: object, link: str, mass: float, inertia: np.ndarray) -> None:
    """Hard errors: values that are not finite, a negative mass."""
    if not np.isfinite(mass) or mass < 0:
        raise ModelError(path, f"link '{link}': mass {mass} is not a finite non-negative number; fix its <mass>")
    if not np.all(np.isfinite(inertia)):
        raise ModelError(path, f"link '{link}': the inertia tensor is not finite; fix its <inertia>")


@dataclass
class InertiaReport:
    """Warnings collected while checking one tree (each a one-line message)."""

    warnings: list[str] = field(default_factory=list)


def check_link(path: object, link: str, inertia: np.ndarray, body: str, others: int, strict: bool,
               report: InertiaReport) -> None:
    """An individual link that shares its body with `others` links: warn (error when strict)."""
    ev, absv, rel, what = violation(inertia)
    if rel <= NOISE:
        return
    msg = (f"link '{link}': principal moments {_moments(ev)} kg m^2 have {what} of {absv:.3g} kg m^2 "
           f"({100 * rel:.3g}% of the largest)")
    if strict:
        raise ModelError(path, msg + "; fix its <inertia> (or drop --strict-inertia / strict_inertia)")
    report.warnings.append(msg + f"; it is lumped with {others} other link(s) into the rigid body moved by {body}, "
                                 "which is checked instead (--strict-inertia makes this an error)")


def check_body(path: object, joint: str, links: list[str], mass: float, inertia: np.ndarray, strict: bool,
               report: InertiaReport) -> None:
    """A lumped moving body: rounding passes, a tiny violation warns, a larger one is an error."""
    ev, absv, rel, what = violation(inertia)
    if rel <= NOISE:
        return
    who = (f"link '{links[0]}'" if len(links) == 1
           else f"the body of {len(links)} links {', '.join(repr(x) for x in links)} (lumped by fixed joints)")
    msg = (f"{who}, moved by {joint}: mass {mass:.4g} kg, principal moments {_moments(ev)} kg m^2 about its COM, "
           f"{what} of {absv:.3g} kg m^2 ({100 * rel:.3g}% of the largest)")
    if rel > TINY or strict:
        raise ModelError(path, msg + ": no real body has this inertia; fix the <inertial> of "
                               + ("this link" if len(links) == 1 else "these links")
                               + ("" if rel > TINY else " (or drop --strict-inertia / strict_inertia)"))
    report.warnings.append(msg + "; continuing (--strict-inertia makes this an error)")


def check_mass_matrix(path: object, coordinates: list[str], mass_matrix, sample_q, massless: dict[str, list[str]],
                      states: int = 3) -> None:
    """Raise when D(q) is singular at every one of `states` random configurations.

    `mass_matrix(q)` gives D as an array, `sample_q(rng)` a configuration, `massless` maps a
    coordinate to the massless links it moves (for the message).  Coordinates whose diagonal
    entry vanishes carry no inertia; otherwise the null direction of the diagonally scaled D
    names the coordinates involved.
    """
    rng = np.random.default_rng(14)
    worst = None
    for _ in range(states):
        D = np.asarray(mass_matrix(sample_q(rng)), dtype=float)
        diag = np.diag(D).copy()
        top = float(np.max(np.abs(diag))) if diag.size else 0.0
        if top == 0.0:
            worst = (list(range(len(diag))), "carry no inertia")
            continue
        zero = [i for i, d in enumerate(diag) if d <= 1e-12 * top]
        if zero:
            worst = (zero, "carry no inertia")
            continue
        s = 1.0 / np.sqrt(diag)
        ev, vec = np.linalg.eigh(D * s[:, None] * s[None, :])
        if ev[0] > 1e-10 * ev[-1]:
            return  # regular here: the model is fine (singular configurations are not a modelling error)
        v = np.abs(vec[:, 0])
        worst = ([i for i in np.argsort(-v) if v[i] > 0.1 * v.max()], "carry no inertia in one combination")
    idx, what = worst
    names = [coordinates[i] for i in idx]
    links = sorted({link for c in names for link in massless.get(c, [])})
    hint = (f" (the links they move include {', '.join(repr(x) for x in links)}, without <inertial> or with zero mass)"
            if links else "")
    one = len(names) == 1
    raise ModelError(path, f"{'coordinate' if one else 'coordinates'} {', '.join(repr(c) for c in names)} "
                           f"{what.replace('carry', 'carries') if one else what}{hint}: the mass matrix is singular; "
                           "give the links below them an <inertial> with mass and inertia")
