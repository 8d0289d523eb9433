"""runtime/output_design.Design.run writes the best candidate it evaluated (not Nelder-Mead's x).

Nelder-Mead (scipy) stops when its evaluation budget is used up; when the last evaluation is a
reflection that improved on the best vertex, the expansion's call raises before that point enters
the simplex and scipy returns the previous best vertex.  The stored human_walk_matched_lift design
was written that way (rho 0.594, while its history held 0.5226).  Here the objective is a cheap
quadratic "spectral radius" so that the search is exact and fast; the budget of 6 evaluations
(after the initial candidate) is one where scipy's x is not the best evaluated point.
"""
from types import SimpleNamespace

import numpy as np

from runtime.output_design import Design

TARGET = np.array([0.7, -0.4])


class QuadraticDesign(Design):
    """A Design whose 'return map' is replaced by rho(xi) = 0.3 + |xi - TARGET|^2 (fixed point located)."""

    def __init__(self) -> None:  # none of the gait / model / simulator machinery
        self.agent = "human"
        self.chart = "exact"
        self.gait = SimpleNamespace(name="quadratic")
        self.model = SimpleNamespace(name="none")
        self.family = SimpleNamespace(pairs=[(0, "a", "b"), (0, "c", "d")])
        self.base = {}
        self.plant = SimpleNamespace(graph=SimpleNamespace(edges=[SimpleNamespace(impact=True)]))
        self.log = lambda *a: None
        self.evaluations = 0
        self.history = []
        self.x_last = None
        self.fixed_points = {}
        self.residual_ok = 1e-6
        self.progress = None

    def rho(self, xi):
        return 0.3 + float(np.sum((np.asarray(xi) - TARGET) ** 2))

    def jacobian(self, xi, newton=4, eps=1e-6):
        self.evaluations += 1
        r = self.rho(xi)
        x = np.asarray(xi, float).copy()
        self.x_last = x
        self.fixed_points[tuple(np.round(xi, 12))] = x
        return r, np.diag([r, 0.0]), 0.0, x

    def controller(self, xi):
        return None, {}


def test_run_writes_the_best_evaluated_candidate():
    d = QuadraticDesign()
    out = d.run(iterations=6)
    best = min(d.history, key=lambda h: h["rho"])
    # the premise: with this budget scipy's own answer is worse than a point it evaluated
    from scipy.optimize import minimize

    from runtime.output_design import _simplex

    opt = minimize(d.rho, np.zeros(2), method="Nelder-Mead",
                   options={"maxfev": 6, "initial_simplex": _simplex(np.zeros(2), 0.3), "xatol": 1e-3, "fatol": 1e-4})
    assert opt.fun > best["rho"] + 1e-3
    # the written design is the best evaluated candidate, its rho re-measured at it
    assert np.allclose(out["xi"], best["xi"])
    assert abs(out["rho"] - best["rho"]) < 1e-12
    assert out["rho"] == min(h["rho"] for h in d.history)


def test_best_candidate_ignores_unlocated_fixed_points():
    d = QuadraticDesign()
    d.history = [{"xi": [0.0, 0.0], "rho": 0.9, "residual": 1e-9},
                 {"xi": [1.0, 1.0], "rho": 0.1, "residual": 1e-3},  # no fixed point: its rho is no multiplier
                 {"xi": [0.5, 0.5], "rho": 0.6, "residual": 1e-8}]
    assert np.allclose(d.best_candidate(np.zeros(2)), [0.5, 0.5])
    d.history = []
    assert np.allclose(d.best_candidate(np.array([2.0, 3.0])), [2.0, 3.0])
