"""Poincare return maps, fixed points and Floquet multipliers (paper Theorem 1, Assumption 1;
reference/hzd_output_design.md section 1.3).

The section is the set of states right after a chosen touchdown (the impact of `section_edge`):
the new stance feet are on the ground and at rest.  Chart on the section around a reference
state x*: perturbations of q tangent to the stance-foot height constraints and of dq in the
null space of the stance-foot Jacobian, minus the directions that are invariant by symmetry
(planar translation x, y; for an agent whose controller ignores the heading, also yaw).  Those
invariant directions are removed from every returned state (translate / rotate it back about
the vertical) and named in the result: each contributes a multiplier 1.

    P(xi) = chart(return(x(xi)))        DP by central differences,   fixed point by Newton.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import null_space

from common.progress import Progress

from .gait import DEFAULT_GAITS, load_gait
from .hybrid import Edge
from .plant import Plant
from .simulator import SimOptions, Simulator


# the section charts (--chart): "exact" corrects the finite-difference Jacobian by M = d(coords o point)
# (chart_tangent; its eigenvalues are the multipliers), "stance" is the earlier releases' uncorrected M DP
CHARTS = ("exact", "stance")
DEFAULT_CHART = "exact"


@dataclass
class PoincareResult:
    fixed_point: np.ndarray
    fixed_point_residual: float
    period: float
    jacobian: np.ndarray
    multipliers: np.ndarray  # of the map restricted to the non-invariant directions
    invariant_directions: list[str]
    spectral_radius: float
    newton_iterations: int
    dimension: int
    state_residual: float | None = None  # max |reduce(P(x)) - x| over the state entries at the returned point
    grid_offset: float | None = None  # the sample grid's offset used [s] (Simulator.run)
    event_margin: float | None = None  # smallest distance of an event of P(x) to a sample instant [s]
    # the multipliers of M^-1 D in one coordinate system (chart_tangent; = multipliers with `--chart exact`)
    multipliers_exact: np.ndarray | None = None

    def as_json(self) -> dict:
        all_mult = [[float(z.real), float(z.imag)] for z in self.multipliers] + [[1.0, 0.0]] * len(
            self.invariant_directions)
        return {
            "fixed_point_residual": self.fixed_point_residual,
            "multipliers": all_mult,
            "multipliers_restricted": [[float(z.real), float(z.imag)] for z in self.multipliers],
            "invariant_directions": [
                {"name": d, "multiplier": [1.0, 0.0]} for d in self.invariant_directions],
            "spectral_radius": self.spectral_radius,
            "section_dimension": self.dimension,
            "period": self.period,
            "newton_iterations": self.newton_iterations,
            "state_residual": self.state_residual,
            "grid_offset": self.grid_offset,
            "event_margin": self.event_margin,
            "multipliers_exact": None if self.multipliers_exact is None else
            [[float(z.real), float(z.imag)] for z in self.multipliers_exact],
            "spectral_radius_exact": None if self.multipliers_exact is None else
            float(np.max(np.abs(self.multipliers_exact))),
            "fixed_point": self.fixed_point.tolist(),
        }


class ReturnMap:
    """x+ (just after `section_edge`) -> x+ at the next occurrence of `section_edge`."""

    def __init__(self, plant: Plant, law, section_edge: Edge, yaw_invariant: bool,
                 options: SimOptions | None = None, max_time: float = 5.0, period: float | None = None) -> None:
        """`period`: the designed stride time.  The 1 kHz zero-order hold makes the map kink
        wherever an event crosses a sample instant, and a designed gait whose domain durations
        are whole control periods puts its own events exactly there; the sample grid is
        therefore shifted so that an event at the designed period falls half a control period
        after a sample (`Simulator.run(grid_offset=...)`)."""
        self.plant = plant
        self.law = law  # (domain, x) -> u
        self.chart_exact = DEFAULT_CHART == "exact"  # SectionChart(exact=...): M^-1 D (chart_tangent); False: `--chart stance`
        self.edge = section_edge
        self.yaw_invariant = yaw_invariant
        self.max_time = max_time
        opts = options or SimOptions()
        opts.progress = False
        name = plant.name

        def ctrl(t, domains, xs):
            return {name: law(domains[name], xs[name])}, np.zeros(3)

        enter = getattr(law, "enter", None)  # a law with a domain-entry state (HZDController's correction)
        if enter is not None:
            ctrl.on_reset = lambda agent, d, x, kind: enter(d, x, kind)
        self.sim = Simulator({name: plant}, ctrl, opts)
        dt = opts.control_period
        self.grid_offset = float((0.5 * dt - period) % dt) if period else 0.0
        self.n = plant.n
        self.domain = section_edge.target
        self.stance = [plant.foot_index[f] for f in plant.graph.domains[self.domain].contacts]
        self.evaluations = 0
        self.progress = None  # a common.progress.Progress counting return maps, or None

    def __call__(self, x0: np.ndarray) -> tuple[np.ndarray, float]:
        name = self.plant.name
        st = self.sim.initial_state(name, self.domain, x0)
        edge = self.edge.name
        log = self.sim.run({name: st}, self.max_time, stop_on=lambda ev: ev["edge"] == edge,
                           grid_offset=self.grid_offset)
        self.evaluations += 1
        self.event_times = [float(e["time"]) for e in log.events]
        if self.progress is not None:
            self.progress.update()
        if log.status != "ok" or not log.events or log.events[-1]["edge"] != edge:
            raise RuntimeError(f"return map: no return to the section {edge} within {self.max_time} s "
                               f"({log.status}: {log.reason})")
        ev = log.events[-1]
        return np.array(ev["x_plus"]), float(ev["time"])

    # ------------------------------------------------------------------ symmetry
    def centroid(self, x: np.ndarray) -> np.ndarray:
        fp, _ = self.plant.feet_kinematics(x)
        return fp[:2, self.stance].mean(axis=1)

    def reduce(self, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """x moved by the symmetry group so that its stance-feet centroid (and, when invariant,
        its yaw) equal those of `ref`."""
        x = x.copy()
        n = self.n
        if self.yaw_invariant:
            c = self.centroid(x)
            d = x[3] - ref[3]
            R = np.array([[np.cos(-d), -np.sin(-d)], [np.sin(-d), np.cos(-d)]])
            x[0:2] = c + R @ (x[0:2] - c)
            x[n:n + 2] = R @ x[n:n + 2]
            x[3] -= d
        x[0:2] += self.centroid(ref) - self.centroid(x)
        return x


def chart_tangent(chart, xi0: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """M = d(coords o point) at xi0 by central differences (kinematics and projections only): the
    identity only if point's projection onto the stance constraints leaves the coordinates alone;
    it does not (the velocities are projected at the perturbed positions), so a finite-difference
    D = d(coords o P o point) is M DP in the chart, and `jacobian` with `chart.exact` returns M^-1 D."""
    M = np.zeros((chart.dim, chart.dim))
    for i in range(chart.dim):
        e = np.zeros(chart.dim)
        e[i] = h
        M[:, i] = (chart.coords(chart.point(xi0 + e)) - chart.coords(chart.point(xi0 - e))) / (2 * h)
    return M


class SectionChart:
    """Coordinates xi on the section around x*: x = project(x* + B xi), xi = B^T (reduce(x) - x*).
    `exact`: `jacobian` corrects the finite differences by M = d(coords o point) (`chart_tangent`)."""

    def __init__(self, rmap: ReturnMap, x_ref: np.ndarray, exact: bool = True) -> None:
        self.exact = bool(exact)
        self.rmap = rmap
        p = rmap.plant
        n = p.n
        self.n = n
        self.x_ref = x_ref.copy()
        q = x_ref[:n]
        fr = [p.model.frame_index(p.model.feet[f]) for f in p.graph.domains[rmap.domain].contacts]
        J = p.model.function("frame_jacobians")(q)
        Jc = np.vstack([J[3 * k:3 * k + 3] for k in fr])
        Jh = Jc[2::3]  # heights
        inv = ["x", "y"] + (["yaw"] if rmap.yaw_invariant else [])
        G = np.zeros((n, len(inv)))
        for j, name in enumerate(inv):
            G[p.model.coordinate_index(name), j] = 1.0
        Nq = null_space(Jh)
        Nq = Nq - G @ (G.T @ Nq)  # remove the invariant directions
        U, s, _ = np.linalg.svd(Nq, full_matrices=False)
        Bq = U[:, s > 1e-9]
        Bv = null_space(Jc)
        self.Bq, self.Bv = Bq, Bv
        self.invariant = inv
        self.dim = Bq.shape[1] + Bv.shape[1]

    def point(self, xi: np.ndarray) -> np.ndarray:
        n = self.n
        kq = self.Bq.shape[1]
        x = self.x_ref.copy()
        x[:n] += self.Bq @ xi[:kq]
        x[n:] += self.Bv @ xi[kq:]
        p = self.rmap.plant
        fp, _ = p.feet_kinematics(x)
        anchors = fp.copy()
        anchors[2] = 0.0  # stance feet exactly on the ground
        return p.project(self.rmap.domain, x, anchors)

    def tangent(self, xi0: np.ndarray, h: float = 1e-6) -> np.ndarray:
        return chart_tangent(self, xi0, h)

    def coords(self, x: np.ndarray) -> np.ndarray:
        d = self.rmap.reduce(x, self.x_ref) - self.x_ref
        n = self.n
        return np.concatenate([self.Bq.T @ d[:n], self.Bv.T @ d[n:]])


def chart_image(chart, xi: np.ndarray, P: np.ndarray, M: np.ndarray | None = None) -> np.ndarray:
    """The image coords P of the map at the chart point xi, in the chart's own coordinates when the
    chart is `exact` (xi + M^-1 (P - coords(point(xi))), M = chart.tangent(xi), given or computed:
    ComplexChart docstring); P itself otherwise."""
    if getattr(chart, "exact", False):
        return xi + np.linalg.solve(chart.tangent(xi) if M is None else M, P - chart.coords(chart.point(xi)))
    return P


def jacobian(rmap: ReturnMap, chart: SectionChart, xi0: np.ndarray, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(P(xi0), DP(xi0)) with central differences."""
    x1, _ = rmap(chart.point(xi0))
    P0 = chart.coords(x1)
    D = np.zeros((chart.dim, chart.dim))
    for i in range(chart.dim):
        e = np.zeros(chart.dim)
        e[i] = eps
        xp, _ = rmap(chart.point(xi0 + e))
        xm, _ = rmap(chart.point(xi0 - e))
        D[:, i] = (chart.coords(xp) - chart.coords(xm)) / (2 * eps)
    if getattr(chart, "exact", False):  # in the chart's own coordinates (ComplexChart docstring)
        M = chart.tangent(xi0)
        P0 = chart_image(chart, xi0, P0, M)
        D = np.linalg.solve(M, D)
    return P0, D


def event_margin(times, dt: float, offset: float) -> float:
    """Smallest distance [s] from the event times (from the map's start) to a sample instant of the
    grid 0, k dt - offset (Simulator.run)."""
    f = np.mod(np.asarray(times, float) + offset, dt)
    return float(np.min(np.minimum(f, dt - f))) if len(f) else dt / 2


def best_grid_offset(times, dt: float, resolution: int = 1000) -> tuple[float, float]:
    """(offset, margin): the sample-grid offset that keeps every event farthest from a sample
    instant (the zero-order hold makes the map kink where an event crosses one)."""
    cands = (np.arange(resolution) + 0.5) * dt / resolution
    margins = np.array([event_margin(times, dt, o) for o in cands])
    k = int(np.argmax(margins))
    return float(cands[k]), float(margins[k])


def auto_grid_offset(rmap, x: np.ndarray, strides: int = 5, log=print) -> np.ndarray:
    """Iterate the map `strides` times from x (with its current grid), then move its sample grid
    so that the events of the last stride are as far as possible from sample instants (the
    designed-period rule of ReturnMap puts only the section event mid-sample; closed-loop events
    drift from the designed times and can land microseconds from a sample).  Returns the last
    state, from which the analysis goes on."""
    dt = rmap.sim.opt.control_period
    x0 = x
    for _ in range(strides):
        try:
            x1, _ = rmap(x)
        except RuntimeError:
            break
        x = rmap.reduce(x1, x)
    times = getattr(rmap, "event_times", [])
    old = event_margin(times, dt, rmap.grid_offset)
    rmap.grid_offset, margin = best_grid_offset(times, dt)
    log(f"  sample grid: offset {rmap.grid_offset * 1e3:.3f} ms (events >= {margin * 1e6:.0f} us from a sample; "
        f"the designed-period offset: {old * 1e6:.0f} us)")
    return x if x is not x0 else x0


def analyse(rmap: ReturnMap, x_guess: np.ndarray, newton_steps: int = 6, tol: float = 1e-9,
            eps: float = 1e-6, log=print, warmup: int = 30, recenter: bool = False,
            grid: str = "designed") -> PoincareResult:
    """Fixed point, then the multipliers at it.

    The designed gait is only approximately the closed-loop orbit (Bezier fit, zero-order
    hold), so first iterate the map itself (x <- P(x), which converges when the orbit is
    stable) while the residual decreases, then polish by damped Newton on the chart
    (backtracking when a step increases the residual or makes the walker fall).

    The chart's velocity basis is the stance null space at its reference point, so away from
    that point coords(point(xi)) = xi holds only to first order: a zero of coords(P(point(xi)))
    - xi far from the reference is not a zero of P(x) - x.  `state_residual` is therefore
    measured at the returned point in the state itself; `recenter` moves the chart to the
    accepted point after every Newton step (so the residual Newton drives to 0 is P(x) - x).
    `grid`: "designed" (the map's sample grid as constructed) or "auto" (`auto_grid_offset`).
    """
    x = rmap.reduce(x_guess, x_guess)
    if grid == "auto":
        x = auto_grid_offset(rmap, x, log=log)
    best_x, best_r = x, np.inf
    for k in range(warmup):
        try:
            x1, _ = rmap(x)
        except RuntimeError:
            break
        r = np.max(np.abs(rmap.reduce(x1, x) - x))
        if r < best_r:
            best_x, best_r = x, r
        elif k > 3 and r > 2 * best_r:
            break
        x = rmap.reduce(x1, x)
        if r < tol:
            break
    log(f"  map iteration: residual {best_r:.3e} after {k + 1} strides")
    chart = rmap.chart(best_x) if hasattr(rmap, "chart") else SectionChart(rmap, best_x, rmap.chart_exact)
    xi = np.zeros(chart.dim)
    it = 0
    P0, D = jacobian(rmap, chart, xi, eps)
    res = np.linalg.norm(P0 - xi, np.inf)
    recentered = False
    log(f"  section dimension {chart.dim}; residual |P(x) - x| = {res:.3e}")
    while res > tol and it < newton_steps:
        step = np.linalg.lstsq(D - np.eye(chart.dim), -(P0 - xi), rcond=None)[0]
        accepted = False
        for _ in range(8):
            try:
                P1, D1 = jacobian(rmap, chart, xi + step, eps)
                r1 = np.linalg.norm(P1 - (xi + step), np.inf)
            except RuntimeError:
                r1 = np.inf
            if r1 < res:
                xi, P0, D, res, accepted = xi + step, P1, D1, r1, True
                break
            step = 0.5 * step
        if accepted and recenter:  # the chart at the accepted point (xi = 0 there); D kept for the next step
            chart = rmap.chart(chart.point(xi)) if hasattr(rmap, "chart") else SectionChart(rmap, chart.point(xi),
                                                                                            rmap.chart_exact)
            xi = np.zeros(chart.dim)
            P0 = chart.coords(rmap(chart.point(xi))[0])
            res = np.linalg.norm(P0 - xi, np.inf)
            recentered = True
        it += 1
        log(f"  Newton {it}: |P(x) - x| = {res:.3e}" + ("" if accepted else " (no decrease, stopping)"))
        if not accepted:
            break
    if recenter and recentered:  # the multipliers from a Jacobian in the chart centred at the point
        P0, D = jacobian(rmap, chart, xi, eps)
        res = np.linalg.norm(P0 - xi, np.inf)
    x_fp = chart.point(xi)
    x1, T = rmap(x_fp)
    state_res = float(np.max(np.abs(rmap.reduce(x1, x_fp) - x_fp)))
    margin = event_margin(getattr(rmap, "event_times", []), rmap.sim.opt.control_period, rmap.grid_offset)
    mult = np.linalg.eigvals(D)
    mult = mult[np.argsort(-np.abs(mult))]
    # in one coordinate system (chart_tangent): the same as mult with chart.exact, else M^-1 D's
    ex = mult if getattr(chart, "exact", False) else np.linalg.eigvals(np.linalg.solve(chart.tangent(xi), D))
    ex = ex[np.argsort(-np.abs(ex))]
    return PoincareResult(x_fp, float(res), T, D, mult, chart.invariant, float(np.max(np.abs(mult))), it, chart.dim,
                          state_res, float(rmap.grid_offset), margin, ex)


class _FollowState:
    """The person's harness-following reflex (runtime/follow.py: HarnessFollow) as part of the map's
    state: its filtered hip-roll shift delta and the horizontal leash force it holds (the force of
    the control period that the section interrupts, which its next call integrates; F_z enters
    nothing).  `set_state` writes the shifted hip-roll rows, as the reflex's own call does (the
    section agent's domain entry, its post-impact correction, reads them before the first control
    call), and puts the reflex's clock at the last sample instant before the section, `age`
    seconds earlier (the map's grid, ComplexReturnMap.sample_age): the map's first call then advances
    delta as the continuous run's event sample does.  (Until 2026-12-22 the rows were not written
    and the clock was reset: P(x) then depended on the previous evaluation's last delta, up to
    2e-2 in the state; README "Theorem 1".)"""

    names = ["delta", "F_x", "F_y"]

    def __init__(self, follow) -> None:
        self.f = follow
        self.age: float | None = None  # s from the last sample before the section to the section

    def state(self) -> np.ndarray:
        f = self.f
        return np.array([f.delta, f.F[0], f.F[1]])

    def set_state(self, s: np.ndarray, current_domain: str | None = None) -> None:
        f = self.f
        f.delta = float(s[0])
        f.F[...] = (float(s[1]), float(s[2]), 0.0)
        f.t = -self.age if self.age is not None else None
        for dom, i in f.rows:
            f.hzd.shift_rows(dom, i, f.delta)


def discrete_parts(controller) -> list[tuple[str, object, list[str]]]:
    """The controller's own state that a return map has to carry, as (name, object with state() and
    set_state(s, current_domain=...), entry names), found through its wrappers (`.inner`): the
    stride synchronisation's span scales and integral, the harness-following reflex, the stride-scale
    lateral action's touchdown samples (runtime/lateral.py), the plants' inertia-scale estimates (runtime/mass_estimate.py: s_hat and its weight).  The one
    place to add a further controller state (e.g. the post-impact correction of the virtual
    constraints of an agent that is mid-domain at the section)."""
    parts, c, seen = [], controller, set()
    while c is not None and id(c) not in seen:
        seen.add(id(c))
        sync = getattr(c, "sync", None)
        if sync is not None and not any(n == "sync" for n, _, _ in parts):
            parts.append(("sync", sync, [f"scale[{d}]" for d in sync.domains] + ["s_i"]))
        follow = getattr(c, "follow", None)
        if follow is not None and not any(n == "follow" for n, _, _ in parts):
            fs = _FollowState(follow)
            parts.append(("follow", fs, list(fs.names)))
        lateral = getattr(c, "lateral", None)  # runtime/lateral.py: theta's last two touchdown samples, the slow rate
        if lateral is not None and not any(n == "lateral" for n, _, _ in parts):
            parts.append(("lateral", lateral, ["theta_prev", "theta_last", "w"]))
        if getattr(c, "estimators", None) and not any(n == "mass" for n, _, _ in parts):  # runtime/mass_estimate.py
            parts.append(("mass", c, c.state_names()))
        c = getattr(c, "inner", None)
    return parts


def _hzd_law(controller, agent: str):
    """The HZD law of `agent` inside a controller and its wrappers (`.inner`, `.laws`), or None."""
    from .hzd import HZDController

    c, seen = controller, set()
    while c is not None and id(c) not in seen:
        seen.add(id(c))
        law = (getattr(c, "laws", None) or {}).get(agent)
        if isinstance(law, HZDController):
            return law
        c = getattr(c, "inner", None)
    return None


class ComplexReturnMap:
    """The return map P^c of the leashed pair (paper Theorem 1): the complex state x^c = (x^d, x^h)
    just after the person's section touchdown -> x^c at its next occurrence (one human stride:
    N^h = 1).  The dog is mid-domain at the section; `dog_domain` is the domain it is in there
    (a fixed point needs the same one each time).  The common planar translation (both agents
    shifted together) is the symmetry factored out; yaw is not one (the leash and the dog's yaw
    output hold the heading psi_ref)."""

    def __init__(self, plants: dict, controller, section_agent: str, section_edge: Edge, dog: str,
                 dog_domain: str, options: SimOptions | None = None, max_time: float = 5.0,
                 period: float | None = None) -> None:
        opts = options or SimOptions()
        opts.progress = False
        self.plants = plants
        self.names = list(plants)
        self.sim = Simulator(plants, controller, opts)
        self.agent, self.edge, self.dog, self.dog_domain = section_agent, section_edge, dog, dog_domain
        self.max_time = max_time
        dt = opts.control_period
        self.grid_offset = float((0.5 * dt - period) % dt) if period else 0.0
        self.sizes = {n: 2 * p.n for n, p in plants.items()}
        self.domains = {n: (section_edge.target if n == section_agent else dog_domain) for n in self.names}
        self.evaluations = 0
        self.last_time = 0.0
        # the controller's discrete state rides along: x^c = (x^d, x^h, s).  `discrete` lists its parts
        # as (name, object with state() / set_state(s, current_domain=...) / state_names()); this is the one
        # place where a further discrete controller state (e.g. the post-impact correction of the virtual
        # constraints of an agent that is mid-domain at the section) is added to the map.
        self.discrete = discrete_parts(controller)
        self.sync = next((obj for name, obj, _ in self.discrete if name == "sync"), None)
        self.n_extra = sum(len(obj.state()) for _, obj, _ in self.discrete)
        self.armed: dict | None = None  # per agent, which swing feet's touchdown guards are armed at the section

    def split(self, x: np.ndarray) -> dict[str, np.ndarray]:
        out, k = {}, 0
        for n in self.names:
            out[n] = x[k:k + self.sizes[n]]
            k += self.sizes[n]
        out["_extra"] = x[k:]
        return out

    def join(self, xs: dict) -> np.ndarray:
        extra = xs.get("_extra")
        if extra is None:
            extra = self.discrete_state()
        return np.concatenate([xs[n] for n in self.names] + [np.asarray(extra, float)])

    def discrete_state(self) -> np.ndarray:
        return np.concatenate([np.asarray(obj.state(), float) for _, obj, _ in self.discrete] + [np.zeros(0)])

    def use_run_grid(self, t_section: float) -> float:
        """The sample grid of a run that was sampled at k dt from its start and reached the section at
        t_section (`--grid natural`): on it the map continues that run (tests/test_complex_return_map.py)."""
        self.grid_offset = float(t_section % self.sim.opt.control_period)
        return self.grid_offset

    def sample_age(self) -> float:
        """Seconds from the last control sample before the section to the section on the map's grid
        (samples at k dt - grid_offset, Simulator.run): what a clocked controller state (the follow
        reflex's) has waited at the start of the map."""
        dt = self.sim.opt.control_period
        return self.grid_offset if self.grid_offset > 0.0 else dt

    def set_discrete_state(self, s: np.ndarray) -> None:
        k = 0
        for _, obj, _ in self.discrete:
            m = len(obj.state())
            if hasattr(obj, "age"):
                obj.age = self.sample_age()
            obj.set_state(np.asarray(s[k:k + m], float), current_domain=self.dog_domain)
            k += m

    def __call__(self, x0: np.ndarray) -> tuple[np.ndarray, float]:
        xs = self.split(x0)
        self.set_discrete_state(xs["_extra"])
        init = {n: self.sim.initial_state(n, self.domains[n], xs[n]) for n in self.names}
        for n, armed in (self.armed or {}).items():  # the touchdown guards armed as on the orbit (discrete state)
            init[n].armed = armed.copy()
        edge = self.edge.name
        # the section agent's start is a domain entry (its post-impact correction, runtime/hzd.py, is
        # a function of x^c); the mid-domain agents' corrections would be a discrete state to carry
        for n in self.names:
            law = _hzd_law(self.sim.controller, n)
            if n != self.agent and law is not None and law._corrected:
                raise RuntimeError(f"complex return map: agent '{n}' is mid-domain at the section with a post-impact "
                                   f"correction in force (domains {sorted(law._corrected)}), a discrete state the "
                                   "map does not carry (add it to poincare.discrete_parts, or set its controller's "
                                   "correction = 0)")
        log = self.sim.run(init, self.max_time, grid_offset=self.grid_offset, enter=(self.agent,),
                           stop_on=lambda ev: ev["agent"] == self.agent and ev["edge"] == edge)
        self.evaluations += 1
        self.event_times = [float(e["time"]) for e in log.events]
        if log.status != "ok" or not log.events or log.events[-1]["edge"] != edge:
            raise RuntimeError(f"complex return map: no return to the section {edge} within {self.max_time} s "
                               f"({log.status}: {log.reason})")
        st = self.sim.last_states
        if st[self.dog].domain != self.dog_domain:
            raise RuntimeError(f"complex return map: at the section the dog is in domain {st[self.dog].domain}, not "
                               f"{self.dog_domain}: the pair's relative phase moved (no period-one complex gait)")
        self.last_time = float(log.events[-1]["time"])
        return self.join({n: st[n].x.copy() for n in self.names}), self.last_time

    def _stance_centroid(self, x: np.ndarray) -> np.ndarray:
        p = self.plants[self.agent]
        fp, _ = p.feet_kinematics(self.split(x)[self.agent])
        idx = [p.foot_index[f] for f in p.graph.domains[self.domains[self.agent]].contacts]
        return fp[:2, idx].mean(axis=1)

    def reduce(self, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """x shifted (both agents together) so that the section agent's stance foot is where ref's is."""
        d = self._stance_centroid(ref) - self._stance_centroid(x)
        x = x.copy()
        k = 0
        for n in self.names:
            x[k:k + 2] += d
            k += self.sizes[n]
        return x

    chart_exact = DEFAULT_CHART == "exact"  # ComplexChart(exact=...): the Jacobian in one coordinate system; False: `--chart stance`

    def chart(self, x_ref: np.ndarray) -> "ComplexChart":
        return ComplexChart(self, x_ref, exact=self.chart_exact)


class ComplexChart:
    """Section coordinates of the pair: per agent, q tangent to its stance-foot heights and dq in
    the null space of its stance Jacobian (the dog's current domain, the person's new stance),
    minus the common planar translation.

    coords() does not invert point() to first order: point() projects dq onto the stance
    constraints at the perturbed q, so M = d(coords o point) = [[I, 0], [K, I]] with a
    velocity-by-position block K (max |K| = 7.1 on `leashed_matched_lift`).  The finite-difference
    D = d(coords o P o point) is then M DP (DP in point's coordinates): its eigenvalues are not the
    multipliers (README "Theorem 1", issue 9: a spurious real 1.15 where iterating P^c contracts at
    0.92).  `exact` True: `jacobian` returns M^-1 D and the residual M^-1 (P - coords(point(xi)))
    (`tangent`), so the multipliers and the Newton / LM steps are in one coordinate system.
    `exact` False (`--chart stance`): the uncorrected D of the earlier releases, to compare with their numbers."""

    def __init__(self, rmap: ComplexReturnMap, x_ref: np.ndarray, exact: bool = True) -> None:
        self.rmap = rmap
        self.exact = bool(exact)
        self.x_ref = x_ref.copy()
        blocks_q, blocks_v, self.offsets = [], [], {}
        xs = rmap.split(x_ref)
        Ntot = sum(p.n for p in rmap.plants.values())
        G = np.zeros((Ntot, 2))
        kq = 0
        for n in rmap.names:
            p = rmap.plants[n]
            q = xs[n][:p.n]
            fr = [p.model.frame_index(p.model.feet[f]) for f in p.graph.domains[rmap.domains[n]].contacts]
            J = p.model.function("frame_jacobians")(q)
            Jc = np.vstack([J[3 * k:3 * k + 3] for k in fr])
            blocks_q.append(null_space(Jc[2::3]))
            blocks_v.append(null_space(Jc))
            G[kq + p.model.coordinate_index("x"), 0] = 1.0
            G[kq + p.model.coordinate_index("y"), 1] = 1.0
            kq += p.n
        from scipy.linalg import block_diag

        Nq = block_diag(*blocks_q)
        Gn = G / np.linalg.norm(G, axis=0)
        Nq = Nq - Gn @ (Gn.T @ Nq)
        U, sv, _ = np.linalg.svd(Nq, full_matrices=False)
        self.Bq = U[:, sv > 1e-9]
        self.Bv = block_diag(*blocks_v)
        self.invariant = ["common x", "common y"]
        self.ne = rmap.n_extra
        self.dim = self.Bq.shape[1] + self.Bv.shape[1] + self.ne

    def _qv(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xs = self.rmap.split(x)
        return (np.concatenate([xs[n][:self.rmap.plants[n].n] for n in self.rmap.names]),
                np.concatenate([xs[n][self.rmap.plants[n].n:] for n in self.rmap.names]))

    def _from_qv(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        out, k = [], 0
        for n in self.rmap.names:
            m = self.rmap.plants[n].n
            out.append(np.concatenate([q[k:k + m], v[k:k + m]]))
            k += m
        return np.concatenate(out)

    def point(self, xi: np.ndarray) -> np.ndarray:
        q, v = self._qv(self.x_ref)
        kq, kv = self.Bq.shape[1], self.Bv.shape[1]
        x = self._from_qv(q + self.Bq @ xi[:kq], v + self.Bv @ xi[kq:kq + kv])
        x = np.concatenate([x, self.rmap.split(self.x_ref)["_extra"] + xi[kq + kv:]])
        xs = self.rmap.split(x)
        for n in self.rmap.names:  # back onto each agent's stance constraints
            p = self.rmap.plants[n]
            fp, _ = p.feet_kinematics(xs[n])
            anchors = fp.copy()
            anchors[2] = 0.0
            xs[n] = p.project(self.rmap.domains[n], xs[n], anchors)
        return self.rmap.join(xs)

    def tangent(self, xi0: np.ndarray, h: float = 1e-6) -> np.ndarray:
        return chart_tangent(self, xi0, h)

    def coords(self, x: np.ndarray) -> np.ndarray:
        xr = self.rmap.reduce(x, self.x_ref)
        q, v = self._qv(xr)
        q0, v0 = self._qv(self.x_ref)
        return np.concatenate([self.Bq.T @ (q - q0), self.Bv.T @ (v - v0),
                               self.rmap.split(xr)["_extra"] - self.rmap.split(self.x_ref)["_extra"]])


def relative_phase(log, dog: str, agent: str, section_edge: str, dog_edge: str) -> np.ndarray:
    """At each occurrence of the person's section edge: (time, the dog's stride phase in [0, 1)),
    the phase measured from the dog's last `dog_edge` (the start of its stride)."""
    ev = log.events if hasattr(log, "events") else log
    hs = [e["time"] for e in ev if e["agent"] == agent and e["edge"] == section_edge]
    d0 = np.array([e["time"] for e in ev if e["agent"] == dog and e["edge"] == dog_edge])
    out = []
    for t in hs:
        k = int(np.searchsorted(d0, t)) - 1
        if 0 <= k < len(d0) - 1:
            out.append((t, (t - d0[k]) / (d0[k + 1] - d0[k])))
    return np.array(out).reshape(-1, 2)


def gait_section(agent: str, gait, model, liftoff: str = "phase") -> tuple[Plant, Edge, bool]:
    """The unleashed agent on the gait's cycle: its plant, the section edge (the touchdown that
    starts domain 0) and whether the heading is a symmetry (no yaw row among the base outputs)."""
    from .outputs import BASE_ROWS

    graph = gait.graph(agent, list(model.feet), liftoff)
    edge = graph.cycle_edges[-1]
    if not edge.impact:
        raise ValueError(f"the section edge {edge.name} is not a touchdown")
    return Plant(agent, model, graph), edge, "yaw" not in BASE_ROWS[gait.agent]


def setup(agent: str, gait_name: str | None = None, liftoff: str = "phase", design: str = "auto"):
    """(ReturnMap, gait) of an agent's unleashed gait under its HZD controller (the scenario's
    controller, `design` as in a scenario file)."""
    from .plant import load_model
    from .scenario import AgentSpec, ControllerSpec, _hzd

    gait = load_gait(gait_name or DEFAULT_GAITS[agent])
    model = load_model(gait.model)
    ctl = _hzd(agent, AgentSpec(model=model.name, gait=gait.name, controller=ControllerSpec("hzd", design=design)),
               model, gait)
    plant, edge, yaw_free = gait_section(agent, gait, model, liftoff)
    rm = ReturnMap(plant, ctl, edge, yaw_invariant=yaw_free, period=gait.period)
    rm.controller = ctl
    return rm, gait


def complex_setup(scenario: str = "leashed", kappa_scale: float = 1.0, warmup: float = 20.0, log=print,
                  qp: bool = True, sync: bool | None = None, start_gap: float | None = None,
                  follow_gain: float | None = None, sync_gains: tuple[float, float] | None = None):
    """(ComplexReturnMap, x_guess, quasi-periodicity report) of the leashed pair: the scenario
    (without obstacle rows; its contact-feasibility QP and stride synchronisation as configured,
    `qp` False drops the QP, `sync` True / False overrides [leash] stride_sync) with the leash
    gains scaled by kappa_scale, run for `warmup` s; the state at the last section event is the
    guess, and the dog's stride phase at each section event (its drift per human stride) decides
    whether a period-one complex gait can exist.  `start_gap`: the person starts this much farther
    back than in the scenario [m] (e.g. negative: closer to the dog, r near r_min, where the
    leashed fixed point of the matched pair sits)."""
    from .scenario import build, load_scenario

    def built():
        sc = load_scenario(scenario)
        if sc.leash is None:
            raise ValueError(f"scenario '{scenario}' has no [leash]")
        sc.leash.kappa_scale = float(kappa_scale)
        if sync is not None:
            sc.leash.sync.enabled = bool(sync)
        if follow_gain is not None:
            sc.leash.follow_gain = float(follow_gain)
        if sync_gains is not None:
            sc.leash.sync.gain, sc.leash.sync.gain_i = float(sync_gains[0]), float(sync_gains[1])
        if start_gap:
            spec = sc.agents[sc.leash.hand]
            spec.q0 = {**spec.q0, "x": spec.q0.get("x", 0.0) - float(start_gap)}
        if sc.safety is not None:
            sc.safety.obstacles = []
            if not qp:
                sc.safety = None
        b = build(sc)
        b.simulator.opt.progress = False
        return sc, b

    sc, b = built()
    human, dog = sc.leash.hand, sc.leash.head
    dog_edge = b.plants[dog].graph.cycle_edges[-1].name
    log(f"  warm-up: {warmup:g} s of '{scenario}' with the leash gains x {kappa_scale:g}")
    wlog = b.simulator.run(b.initial, warmup)
    if wlog.status != "ok":
        raise RuntimeError(f"the warm-up run stopped: {wlog.reason}")
    # the section: the person's touchdown at which the dog is farthest from its own stride events
    # (a section event close to another agent's event makes the map kink)
    touchdowns = [e for e in b.plants[human].graph.edges if e.impact]

    def dog_phase(e):
        rel = relative_phase(wlog.events, dog, human, e.name, dog_edge)
        return rel[-1, 1] if len(rel) else 0.0

    edge = min(touchdowns, key=lambda e: abs(dog_phase(e) - 0.5))
    sc, b = built()

    def stop(ev):  # end at the first section event after the warm-up time
        return ev["agent"] == human and ev["edge"] == edge.name and ev["time"] >= warmup

    wlog = b.simulator.run(b.initial, warmup + 3.0, stop_on=stop)
    if not wlog.events or wlog.events[-1]["edge"] != edge.name:
        raise RuntimeError(f"the warm-up run did not reach the section: {wlog.status} {wlog.reason}")
    st = b.simulator.last_states
    _, b2 = built()
    rm = ComplexReturnMap(b2.plants, b2.simulator.controller, human, edge, dog, st[dog].domain, max_time=5.0,
                          period=b2.controllers[human].gait.period)
    rm.armed = {n: st[n].armed.copy() for n in rm.names}
    extra = np.concatenate([np.asarray(obj.state(), float) for _, obj, _ in discrete_parts(b.simulator.controller)]
                           + [np.zeros(0)])
    x0 = rm.join({dog: st[dog].x.copy(), human: st[human].x.copy(), "_extra": extra})
    events = wlog.events
    rel = relative_phase(events, dog, human, edge.name, dog_edge)
    drift = (np.diff(rel[:, 1]) + 0.5) % 1.0 - 0.5 if len(rel) > 2 else np.zeros(0)
    strides = np.diff([e["time"] for e in events if e["agent"] == human and e["edge"] == edge.name])
    dstr = np.diff([e["time"] for e in events if e["agent"] == dog and e["edge"] == dog_edge])
    report = {"section": edge.name, "dog_domain_at_section": rm.dog_domain, "t_section": float(events[-1]["time"]),
              "human_stride_time": float(np.median(strides[-5:])) if len(strides) else None,
              "dog_stride_time": float(np.median(dstr[-5:])) if len(dstr) else None,
              "relative_phase_drift_per_human_stride": float(np.median(drift[-8:])) if len(drift) else None,
              "dog_phase_at_section_last": rel[-8:, 1].tolist(),
              "stride_sync": bool(rm.sync is not None)}
    if report["human_stride_time"] and report["dog_stride_time"]:
        report["dog_strides_per_human_stride"] = report["human_stride_time"] / report["dog_stride_time"]
    return rm, x0, report


def analyse_complex(kappa_scale: float = 1.0, scenario: str = "leashed", warmup: float = 20.0, newton: int = 4,
                    eps: float = 1e-6, log=print, qp: bool = True, sync: bool | None = None,
                    fd_steps: list[float] | None = None, recenter: bool = False, grid: str = "designed",
                    solver: str = "newton", start_gap: float | None = None,
                    follow_gain: float | None = None, sync_gains: tuple[float, float] | None = None,
                    chart: str = DEFAULT_CHART) -> dict:
    """Theorem 1 for the leashed pair at one kappa scale: the quasi-periodicity report and, when the
    relative phase does not drift, the fixed point of P^c with its multipliers.  `fd_steps`: also
    compare finite-difference Jacobians with these steps at the point found (`fd_agreement`).
    `solver`: "newton" (poincare.analyse: map iteration, then damped Newton) or "lm" (solve_lm:
    Levenberg-Marquardt from the warm-up state, `newton` steps; the near-neutral directions and the
    physical reading of the leading multipliers are reported)."""
    rm, x0, rep = complex_setup(scenario, kappa_scale, warmup, log, qp, sync, start_gap, follow_gain, sync_gains)
    rm.chart_exact = chart == "exact"  # ComplexChart's docstring
    rep["chart"] = chart
    rep["grid"] = grid
    if grid == "natural":  # the warm-up's own grid phase at the section (samples at k dt from its start)
        rm.use_run_grid(rep["t_section"])
        log(f"  sample grid: offset {rm.grid_offset * 1e3:.3f} ms, the warm-up run's own at the section")
    rep["follow_gain"] = follow_gain
    rep["sync_gains"] = list(sync_gains) if sync_gains is not None else None
    if solver == "lm":
        return _complex_lm(rm, x0, rep, scenario, kappa_scale, newton, eps, log, fd_steps, grid, start_gap)
    out = {"scenario": scenario, "kappa_scale": float(kappa_scale), **rep, "section_dimension": rm.chart(x0).dim, "invariant_directions": [
        {"name": "common x", "multiplier": [1.0, 0.0]}, {"name": "common y", "multiplier": [1.0, 0.0]}]}
    d = rep["relative_phase_drift_per_human_stride"]
    log(f"  the dog is in {rep['dog_domain_at_section']} at the section; {rep.get('dog_strides_per_human_stride', 0):.4f} "
        f"dog strides per human stride; relative phase drift {d:+.4f} stride per human stride")
    if d is not None and abs(d) > 0.02:  # a drift this large is no lock; a converging lock is finished by Newton
        out.update({"period_one": False, "fixed_point_residual": None, "multipliers": [], "spectral_radius": None,
                    "reason": f"no period-one complex gait: at every section the dog's stride phase moves by {d:+.4f} "
                              f"(the person walks {rep.get('dog_strides_per_human_stride', 0):.4f} dog strides per "
                              "stride, not a whole number): the leashed motion is quasi-periodic"})
        return out
    try:
        res = analyse(rm, x0, newton_steps=newton, eps=eps, log=log, recenter=recenter, grid=grid)
    except RuntimeError as exc:
        out.update({"period_one": False, "fixed_point_residual": None, "multipliers": [], "spectral_radius": None,
                    "reason": str(exc)})
        return out
    js = res.as_json()
    js.pop("fixed_point", None)
    js.pop("invariant_directions", None)
    out.update(js)
    out["period_one"] = bool(res.fixed_point_residual < 1e-6 and res.state_residual < 1e-6)
    out["leading_directions"] = eigen_directions(rm, rm.chart(res.fixed_point), res.jacobian)
    if fd_steps:
        out["fd_agreement"] = fd_agreement(rm, res.fixed_point, fd_steps, log)
    if not out["period_one"]:  # a Jacobian away from a fixed point says nothing about its stability
        out["reason"] = (f"no fixed point found: |P(x) - x| = {res.fixed_point_residual:.2e} (chart), "
                         f"{res.state_residual:.2e} (state) after iteration and {res.newton_iterations} Newton steps")
        out["unconverged_jacobian"] = {"spectral_radius": out.pop("spectral_radius"),
                                       "multipliers": out.pop("multipliers")}
        out.pop("multipliers_restricted", None)
        out["spectral_radius"], out["multipliers"] = None, []
    return out


def named_vector(rm: "ComplexReturnMap", chart: "ComplexChart", v: np.ndarray, terms: int = 4) -> dict[str, float]:
    """A chart vector v (real) as a unit state-space vector: its `terms` largest entries by name."""
    kq, kv = chart.Bq.shape[1], chart.Bv.shape[1]
    full = np.concatenate([chart._from_qv(chart.Bq @ v[:kq], chart.Bv @ v[kq:kq + kv]), v[kq + kv:]]).real
    full = full / max(np.linalg.norm(full), 1e-300)
    names = state_names(rm)
    return {names[k]: float(full[k]) for k in np.argsort(-np.abs(full))[:terms]}


def pair_coordinates(rm: "ComplexReturnMap", x: np.ndarray) -> dict[str, float]:
    """The relative coordinates of the pair at a section state: the leash vector (r, theta from the
    +x axis) between the two agents' base positions, their relative x, y and both headings."""
    xs = rm.split(x)
    dog, hum = rm.dog, rm.agent
    cd, ch = rm.plants[dog].model.coordinate_index, rm.plants[hum].model.coordinate_index
    dx = xs[hum][ch("x")] - xs[dog][cd("x")]
    dy = xs[hum][ch("y")] - xs[dog][cd("y")]
    out = {"relative_x": float(dx), "relative_y": float(dy),
           "human_yaw": float(xs[hum][ch("yaw")]), "dog_yaw": float(xs[dog][cd("yaw")])}
    leash = getattr(rm.sim.controller, "leash", None)
    if leash is not None:
        c = leash.measure(xs[leash.params.head], xs[leash.params.hand])
        out.update({"r": float(c[0]), "theta": float(c[1]), "dr": float(c[3]), "dtheta": float(c[4]),
                    "beyond_band": float(max(c[0] - leash.params.r_max, leash.params.r_min - c[0], 0.0)
                                         * (1 if c[0] > leash.params.r_max else -1))})
    return out


def observables(rm: "ComplexReturnMap", x: np.ndarray) -> dict[str, float]:
    """What a direction of the complex state means physically: the pair coordinates plus both
    agents' phases tau at the section (the HZD phase variables; their difference is the relative
    phase of the dog's trot within the person's stride)."""
    out = pair_coordinates(rm, x)
    sync = rm.sync
    if sync is not None:
        xs = rm.split(x)
        out["dog_tau"] = float(sync.hd.evaluate(rm.dog_domain, xs[rm.dog])["tau"][0])
        out["human_tau"] = float(sync.hh.evaluate(rm.domains[rm.agent], xs[rm.agent])["tau"][0])
    return out


def physical_reading(rm: "ComplexReturnMap", chart: "ComplexChart", D: np.ndarray, count: int = 6,
                     h: float = 1e-6) -> list[dict]:
    """The `count` largest multipliers of D with what their eigenvectors change (observables, per unit
    chart vector; complex vectors: the real part after aligning the phase of the largest entry)."""
    w, V = np.linalg.eig(D)
    order = np.argsort(-np.abs(w))[:count]
    x0 = chart.point(np.zeros(chart.dim))
    base = observables(rm, x0)
    out = []
    for i in order:
        v = V[:, i]
        v = (v * np.exp(-1j * np.angle(v[np.argmax(np.abs(v))]))).real
        v = v / np.linalg.norm(v)
        o1 = observables(rm, chart.point(h * v))
        o0 = observables(rm, chart.point(-h * v))
        out.append({"multiplier": [float(w[i].real), float(w[i].imag)], "abs": float(abs(w[i])),
                    "d_observables": {k: float((o1[k] - o0[k]) / (2 * h)) for k in base},
                    "components": named_vector(rm, chart, v)})
    return out


def solve_lm(rm: "ComplexReturnMap", x0: np.ndarray, steps: int = 8, eps: float = 1e-6, tol: float = 1e-8,
             log=print, lam0: float = 1e-4, small: int = 3) -> dict:
    """Fixed point of P^c by Levenberg-Marquardt on the chart, recentred at every accepted point.

    With E(xi) = P(xi) - xi and A = DP - I = U S V^T, the step is
        s = -V diag(S / (S^2 + lam S_max^2)) U^T E,
    i.e. Newton where DP - I is well conditioned and a damped (truncated) step along the right
    singular vectors whose singular values are small (near-neutral directions: multipliers close
    to 1, along which Newton's step is unreliable).  lam shrinks after an accepted step and grows
    after a rejected one.  Each iteration records the residual, lam, and the `small` smallest
    singular values of DP - I with their right singular vectors by state name (which state
    combinations are near-neutral)."""
    x = np.asarray(x0, float).copy()
    chart = rm.chart(x)
    xi = np.zeros(chart.dim)
    P0, D = jacobian(rm, chart, xi, eps)
    E = P0
    res = float(np.linalg.norm(E, np.inf))
    lam = lam0
    hist = []
    log(f"  LM 0: |P(x) - x| = {res:.3e}")
    for it in range(steps):
        A = D - np.eye(chart.dim)
        U, S, Vt = np.linalg.svd(A)
        rec = {"iteration": it, "residual": res, "lambda": lam, "pair": pair_coordinates(rm, x),
               "singular_values_smallest": S[-small:][::-1].tolist(),
               "near_neutral": [named_vector(rm, chart, Vt[-1 - j]) for j in range(small)],
               "spectral_radius": float(np.max(np.abs(np.linalg.eigvals(D))))}
        hist.append(rec)
        if res < tol:
            break
        accepted = False
        for _ in range(6):
            step = -Vt.T @ ((S / (S ** 2 + lam * S[0] ** 2)) * (U.T @ E))
            try:  # the residual in the chart at the trial point (as after recentring: consistent from step to step)
                x1 = chart.point(step)
                c1 = rm.chart(x1)
                P1 = chart_image(c1, np.zeros(c1.dim), c1.coords(rm(x1)[0]))  # (as `res`: jacobian's)
                r1 = float(np.linalg.norm(P1, np.inf))
            except RuntimeError:
                r1 = np.inf
            if r1 < res:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            log(f"  LM {it + 1}: no decrease (lambda {lam:.1e}), stopping")
            break
        lam = max(lam / 3.0, 1e-10)
        x = x1
        chart = c1
        P0, D = jacobian(rm, chart, np.zeros(chart.dim), eps)
        E = P0
        res = float(np.linalg.norm(E, np.inf))
        log(f"  LM {it + 1}: |P(x) - x| = {res:.3e} (lambda {lam:.1e}; smallest singular values of DP - I "
            + ", ".join(f"{v:.2e}" for v in S[-small:][::-1]) + ")")
    x1, T = rm(x)
    state_res = float(np.max(np.abs(rm.reduce(x1, x) - x)))
    mult = np.linalg.eigvals(D)
    mult = mult[np.argsort(-np.abs(mult))]
    return {"x": x, "chart": chart, "jacobian": D, "residual": res, "state_residual": state_res, "period": T,
            "multipliers": mult, "spectral_radius": float(np.max(np.abs(mult))), "history": hist}


def _complex_lm(rm, x0, rep, scenario, kappa_scale, steps, eps, log, fd_steps, grid, start_gap) -> dict:
    out = {"scenario": scenario, "kappa_scale": float(kappa_scale), "solver": "lm", "start_gap": start_gap, **rep,
           "section_dimension": rm.chart(x0).dim, "invariant_directions": [
               {"name": "common x", "multiplier": [1.0, 0.0]}, {"name": "common y", "multiplier": [1.0, 0.0]}]}
    x = auto_grid_offset(rm, x0, log=log) if grid == "auto" else x0
    try:
        res = solve_lm(rm, x, steps=steps, eps=eps, log=log)
    except RuntimeError as exc:
        out.update({"period_one": False, "fixed_point_residual": None, "multipliers": [], "spectral_radius": None,
                    "reason": str(exc)})
        return out
    mult = [[float(z.real), float(z.imag)] for z in res["multipliers"]]
    out.update({"fixed_point_residual": res["residual"], "state_residual": res["state_residual"], "period": res["period"],
                "grid_offset": float(rm.grid_offset),
                "event_margin": event_margin(getattr(rm, "event_times", []), rm.sim.opt.control_period, rm.grid_offset),
                "lm_history": res["history"], "observables": observables(rm, res["x"]),
                "physical_reading": physical_reading(rm, res["chart"], res["jacobian"]),
                "return_map_evaluations": rm.evaluations})
    out["period_one"] = bool(res["residual"] < 1e-6 and res["state_residual"] < 1e-6)
    if fd_steps:
        out["fd_agreement"] = fd_agreement(rm, res["x"], fd_steps, log)
    if out["period_one"]:
        out.update({"multipliers": mult, "spectral_radius": res["spectral_radius"]})
    else:  # a Jacobian away from a fixed point: reported, but not as the fixed point's multipliers
        out["reason"] = (f"no fixed point to 1e-6: |P(x) - x| = {res['residual']:.2e} (chart), "
                         f"{res['state_residual']:.2e} (state) after {len(res['history'])} Levenberg-Marquardt iterations")
        out["unconverged_jacobian"] = {"spectral_radius": res["spectral_radius"], "multipliers": mult}
        out["spectral_radius"], out["multipliers"] = None, []
    return out


def state_names(rm: "ComplexReturnMap") -> list[str]:
    """Names of the complex state's entries: agent.coordinate, agent.d(coordinate), sync.<scale>."""
    out = []
    for n in rm.names:
        c = rm.plants[n].model.coordinates
        out += [f"{n}.{k}" for k in c] + [f"{n}.d{k}" for k in c]
    for name, _, names in rm.discrete:
        out += [f"{name}.{k}" for k in names]
    return out


def eigen_directions(rm: "ComplexReturnMap", chart: "ComplexChart", D: np.ndarray, count: int = 4,
                     terms: int = 4) -> list[dict]:
    """The `count` largest multipliers of D with their eigenvectors in named state coordinates
    (the `terms` largest entries of the unit state-space vector, real part after aligning its phase)."""
    w, V = np.linalg.eig(D)
    order = np.argsort(-np.abs(w))[:count]
    names = state_names(rm)
    kq, kv = chart.Bq.shape[1], chart.Bv.shape[1]
    out = []
    for i in order:
        v = V[:, i]
        v = v * np.exp(-1j * np.angle(v[np.argmax(np.abs(v))]))
        dq, dv, de = chart.Bq @ v[:kq], chart.Bv @ v[kq:kq + kv], v[kq + kv:]
        x = chart._from_qv(dq, dv)
        full = np.concatenate([x, de]).real
        full = full / max(np.linalg.norm(full), 1e-300)
        top = np.argsort(-np.abs(full))[:terms]
        out.append({"multiplier": [float(w[i].real), float(w[i].imag)], "abs": float(abs(w[i])),
                    "components": {names[k]: float(full[k]) for k in top}})
    return out


def fd_agreement(rm: "ComplexReturnMap", x_fp: np.ndarray, steps: list[float], log=print,
                 rel: float = 1e-2) -> dict:
    """Is P^c smooth at x_fp on the scale of a finite-difference Jacobian?  Central-difference
    Jacobians with each step in `steps`, compared column by column: column i of two steps agrees
    when max |D_a[:, i] - D_b[:, i]| <= rel * max(1, max |D_b[:, i]|).  A smooth map gives
    agreement (up to O(eps^2) truncation and the simulator's tolerances); a kink or jump makes the
    columns through it differ by O(jump / eps)."""
    chart = rm.chart(x_fp)
    xi = np.zeros(chart.dim)
    Ds, out = {}, {"steps": [float(e) for e in steps], "criterion": f"max |dD| <= {rel:g} max(1, |D|) per column"}
    for e in steps:
        _, Ds[e] = jacobian(rm, chart, xi, e)
        mult = np.linalg.eigvals(Ds[e])
        out[f"spectral_radius_eps_{e:g}"] = float(np.max(np.abs(mult)))
        log(f"  finite differences with step {e:g}: spectral radius {out[f'spectral_radius_eps_{e:g}']:.4f}")
    pairs = []
    for a, b in zip(steps, steps[1:]):
        dd = np.abs(Ds[a] - Ds[b]).max(axis=0)
        scale = np.maximum(1.0, np.abs(Ds[b]).max(axis=0))
        bad = np.flatnonzero(dd > rel * scale)
        pairs.append({"steps": [float(a), float(b)], "columns_disagreeing": int(len(bad)), "columns": int(chart.dim),
                      "max_abs_difference": float(dd.max()), "max_relative_difference": float((dd / scale).max())})
        log(f"  steps {a:g} vs {b:g}: {len(bad)} of {chart.dim} columns disagree (max difference {dd.max():.3g})")
    out["pairs"] = pairs
    out["smooth"] = all(p["columns_disagreeing"] == 0 for p in pairs)
    return out


def sigma_min_along_orbit(ctl, gait) -> dict[str, float]:
    """Per domain, the smallest singular value of the decoupling matrix A_v at the gait's points."""
    from .outputs import sigma_min

    return {name: sigma_min(ctl, name, gd) for name, gd in zip(gait.domain_names(), gait.domains)}


# the CLI's defaults: one agent's map as before; for --complex the configuration whose fixed point
# Theorem 1 claims (README "Theorem 1"): the leashed_follow pair after 300 s (the phase lock to the
# 1 kHz grid settles: the dog's phase at the section moves < 1e-9 per stride), on that run's own
# grid, Levenberg-Marquardt from there
SINGLE_DEFAULTS = {"scenario": "leashed", "warmup": 20.0, "newton": 6, "grid": "designed", "solver": "newton"}
COMPLEX_DEFAULTS = {"scenario": "leashed_follow", "warmup": 300.0, "newton": 3, "grid": "natural", "solver": "lm"}


def main(argv: list[str] | None = None) -> int:
    import argparse
    import json
    import sys

    ap = argparse.ArgumentParser(prog="python -m runtime.poincare", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--agent", choices=sorted(DEFAULT_GAITS))
    ap.add_argument("--complex", action="store_true", help="the leashed pair (paper Theorem 1): P^c over one human stride")
    ap.add_argument("--kappa", type=float, default=1.0, help="--complex: leash gains scaled by this (default 1)")
    ap.add_argument("--sweep", type=float, nargs="*", default=None,
                    help="--complex: the kappa continuation of Theorem 1 over these scales (default 0 0.25 0.5 0.75 1)")
    ap.add_argument("--scenario", default=None,
                    help=f"--complex: the leashed scenario (default: {COMPLEX_DEFAULTS['scenario']})")
    ap.add_argument("--warmup", type=float, default=None,
                    help=f"--complex: seconds simulated before the section (default {COMPLEX_DEFAULTS['warmup']:g})")
    ap.add_argument("--plot", type=str, default=None, help="--complex --sweep: write the sweep plot here (PNG)")
    ap.add_argument("--no-qp", action="store_true", help="--complex: without the scenario's contact-feasibility QP")
    ap.add_argument("--sync", choices=["on", "off"], default=None,
                    help="--complex: stride synchronisation on / off (default: the scenario's [leash] stride_sync)")
    ap.add_argument("--fd-check", type=float, nargs="+", default=None, metavar="EPS",
                    help="--complex: at the point found, compare finite-difference Jacobians with these steps "
                         "(e.g. 1e-4 1e-5 1e-6: is P^c smooth there?)")
    ap.add_argument("--gait", help="stored gait (default: the agent's)")
    ap.add_argument("--design", default="auto", help="'auto' (stored output design if any), 'default', or a file")
    ap.add_argument("--liftoff", default="phase", choices=["force", "phase"],
                    help="liftoff guard: the phase reaches its designed end (default, as the dog scenario) "
                         "or the normal force reaches 0")
    ap.add_argument("--newton", type=int, default=None,
                    help=f"Newton (or --solver lm) steps for the fixed point (default 6; --complex "
                         f"{COMPLEX_DEFAULTS['newton']})")
    ap.add_argument("--eps", type=float, default=1e-6, help="finite-difference step on the section")
    ap.add_argument("--grid", choices=["designed", "auto", "natural"], default=None,
                    help="sample grid of the analysis: 'designed' (the section event mid-sample at the designed "
                         "period; the default for one agent), 'auto' (every event of the closed-loop stride far from a "
                         "sample; see auto_grid_offset) or, for --complex, 'natural' (the warm-up run's own grid "
                         "phase at the section: a fixed point there is the orbit that run converged to; the "
                         "default for --complex)")
    ap.add_argument("--solver", choices=["newton", "lm"], default=None,
                    help="--complex: 'newton' (map iteration, then damped Newton) or 'lm' (Levenberg-Marquardt "
                         "from the warm-up state, --newton steps; near-neutral directions named; the default)")
    ap.add_argument("--start-gap", type=float, default=None, metavar="M",
                    help="--complex: the person starts this much farther back than in the scenario (negative: "
                         "closer; the matched pair's leashed fixed point sits near r_min)")
    ap.add_argument("--follow-gain", type=float, default=None, metavar="RAD_PER_N",
                    help="--complex: override [leash] follow_gain (the person steps into a sideways pull, "
                         "runtime/follow.py; its state rides in the map)")
    ap.add_argument("--sync-gains", type=float, nargs=2, default=None, metavar=("G", "G_I"),
                    help="--complex: override [leash] sync_gain and sync_gain_i (the stride synchronisation's PI)")
    ap.add_argument("--chart", choices=CHARTS, default=DEFAULT_CHART,
                    help="'exact' (default: the finite differences corrected by M = d(coords o point), "
                         "chart_tangent, ComplexChart docstring; their eigenvalues are the multipliers) or 'stance' "
                         "(the uncorrected Jacobian M DP of the earlier releases, which mixes two coordinate systems: "
                         "kept to compare with their numbers); for one agent and for --complex")
    ap.add_argument("--recenter", action="store_true",
                    help="move the chart to the accepted point after every Newton step (see analyse)")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout (progress on stderr)")
    ap.add_argument("--replot", type=str, default=None, metavar="JSON",
                    help="--complex: no computation; draw the sweep plot (--plot) from a saved --sweep --json output")
    args = ap.parse_args(argv)
    for key, value in (COMPLEX_DEFAULTS if args.complex else SINGLE_DEFAULTS).items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    log = (lambda *a: None) if args.json else print
    if args.complex and args.replot:
        _plot_sweep(json.load(open(args.replot))["kappa_sweep"], args.plot or "kappa_sweep.png")
        return 0
    if args.complex:
        return _main_complex(args, log)
    if not args.agent:
        ap.error("give --agent dog|human, or --complex for the leashed pair")
    try:
        rm, gait = setup(args.agent, args.gait, args.liftoff, args.design)
    except Exception as exc:  # missing gait / library: say what to do
        print(f"poincare: error: {exc}", file=sys.stderr)
        return 2
    rm.chart_exact = args.chart == "exact"
    log(f"Poincare analysis of {gait.name} ({rm.plant.model.name}), section: after {rm.edge.name} "
        f"({rm.edge.kind} of {list(rm.edge.feet)}), outputs: {rm.controller.design}")
    with Progress(None, "poincare", unit="return maps") as bar:  # on stderr: stdout keeps the JSON clean
        rm.progress = bar
        if bar.mode == "bar" and not args.json:
            log = bar.write  # the text lines above the bar
        res = analyse(rm, gait.state(0), newton_steps=args.newton, eps=args.eps, log=log, recenter=args.recenter,
                      grid=args.grid)
    out = res.as_json()
    sig = sigma_min_along_orbit(rm.controller, gait)
    out.update({"agent": args.agent, "gait": gait.name, "chart": args.chart, "section": rm.edge.name,
                "design": rm.controller.design,
                "liftoff": args.liftoff, "return_map_evaluations": rm.evaluations,
                "sigma_min_A": sig, "sigma_min_A_overall": min(sig.values())})
    if args.json:
        out.pop("fixed_point")
        print(json.dumps(out, indent=1))
    else:
        print(f"  fixed point residual {res.fixed_point_residual:.2e} (in the state: {res.state_residual:.2e}), "
              f"period {res.period:.4f} s, "
              f"{rm.evaluations} return maps")
        print(f"  invariant directions (multiplier 1): {', '.join(res.invariant_directions)}")
        print(f"  spectral radius of the restricted map: {res.spectral_radius:.4f}"
              + ("" if rm.chart_exact else f" (the stance chart's M DP, not the multipliers; theirs, as with "
                                           f"--chart exact: {float(np.max(np.abs(res.multipliers_exact))):.4f})"))
        print("  largest multipliers: " + ", ".join(f"{abs(z):.4f}" for z in res.multipliers[:6]))
        print("  smallest singular value of A_v along the orbit: "
              + ", ".join(f"{k} {v:.3g}" for k, v in sig.items()))
    return 0


def _main_complex(args, log) -> int:
    import json
    import sys

    scales = args.sweep if args.sweep is not None else None
    sync = None if args.sync is None else args.sync == "on"
    try:
        if scales is None:
            out = analyse_complex(args.kappa, args.scenario, args.warmup, args.newton, args.eps, log, not args.no_qp,
                                  sync, args.fd_check, args.recenter, args.grid, args.solver, args.start_gap,
                                  args.follow_gain, args.sync_gains, args.chart)
        else:
            scales = scales or [0.0, 0.25, 0.5, 0.75, 1.0]
            sweep = []
            for sc in scales:
                log(f"kappa scale {sc:g}:")
                try:
                    sweep.append(analyse_complex(sc, args.scenario, args.warmup, args.newton, args.eps, log,
                                                 not args.no_qp, sync, args.fd_check, args.recenter, args.grid,
                                                 args.solver, args.start_gap, args.follow_gain, args.sync_gains,
                                                 args.chart))
                except RuntimeError as exc:
                    sweep.append({"kappa_scale": sc, "period_one": False, "reason": str(exc), "spectral_radius": None,
                                  "multipliers": []})
            out = dict(sweep[-1])
            out["kappa_sweep"] = sweep
            if args.plot:
                _plot_sweep(sweep, args.plot)
    except (ValueError, RuntimeError) as exc:
        print(f"poincare: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"  kappa scale {out['kappa_scale']:g}: " + (f"fixed point residual {out['fixed_point_residual']:.2e}, "
              f"spectral radius {out['spectral_radius']:.4f}" if out.get("period_one") else out.get("reason", "")))
    return 0


def lateral_multiplier(d: dict) -> float | None:
    """From a --solver lm result: the real multiplier whose eigenvector is the person's lateral offset
    from the dog's line (relative y and theta dominate its physical reading), or None."""
    best = None
    for p in d.get("physical_reading") or []:
        o = p["d_observables"]
        if (abs(p["multiplier"][1]) < 1e-12 and abs(o.get("relative_y", 0.0)) > 10 * abs(o.get("relative_x", 0.0))
                and abs(o.get("theta", 0.0)) > 0.1 and best is None):
            best = p["abs"]
    return best


def _plot_sweep(sweep: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    s = [d["kappa_scale"] for d in sweep]
    ax[0].plot(s, [d.get("relative_phase_drift_per_human_stride") or 0 for d in sweep], "o-")
    ax[0].axhline(0, color="k", lw=0.6)
    ax[0].set_xlabel("kappa scale s (leash gains x s)")
    ax[0].set_ylabel("dog stride phase drift per human stride")
    ax[0].set_title("relative phase at the section (warm-up run)")
    top = 1.25
    rows = []
    for a, d in zip(s, sweep):
        if d.get("period_one"):
            rows.append((a, d["spectral_radius"], lateral_multiplier(d), d["fixed_point_residual"], True))
        elif d.get("unconverged_jacobian"):
            rows.append((a, d["unconverged_jacobian"]["spectral_radius"], lateral_multiplier(d),
                         d.get("fixed_point_residual"), False))
    for a, rho, lat, res, ok in rows:
        near = ok or (res is not None and res < 1e-3)
        kw = dict(ms=8, mfc=None if near else "none")
        ax[1].plot(a, min(rho, top), "s", color="tab:orange", **kw)
        if rho > top:
            ax[1].annotate(f"{rho:.1f}", (a, top), textcoords="offset points", xytext=(4, -10), fontsize=7)
        if lat is not None:
            ax[1].plot(a, min(lat, top), "o", color="tab:blue", **kw)
        if res is not None:
            ax[1].annotate(f"{res:.0e}", (a, 0.9), textcoords="offset points", xytext=(-8, 2), fontsize=7, rotation=90)
    ax[1].plot([], [], "s", color="tab:orange", label="spectral radius of DP^c")
    ax[1].plot([], [], "o", color="tab:blue", label="the lateral mode's multiplier")
    ax[1].plot([], [], "s", color="gray", mfc="none", label="hollow: |P(x) - x| > 1e-3 (not near a fixed point)")
    ax[1].axhline(1, color="r", lw=0.8, ls="--")
    ax[1].set_ylim(0.88, top + 0.02)
    ax[1].set_xlabel("kappa scale s")
    ax[1].set_ylabel("multiplier modulus (rotated numbers: |P(x) - x|)")
    ax[1].set_title("Theorem 1: DP^c at the best point found, against kappa")
    ax[1].legend(fontsize=7, loc="upper left")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
