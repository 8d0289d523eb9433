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

from codegen.progress import Progress

from .gait import DEFAULT_GAITS, load_gait
from .hybrid import Edge
from .plant import Plant
from .simulator import SimOptions, Simulator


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
        self.edge = section_edge
        self.yaw_invariant = yaw_invariant
        self.max_time = max_time
        opts = options or SimOptions()
        opts.progress = False
        name = plant.name

        def ctrl(t, domains, xs):
            return {name: law(domains[name], xs[name])}, np.zeros(3)

        self.sim = Simulator({name: plant}, ctrl, opts)
        dt = opts.control_period
        self.grid_offset = float((0.5 * dt - period) % dt) if period else 0.0
        self.n = plant.n
        self.domain = section_edge.target
        self.stance = [plant.foot_index[f] for f in plant.graph.domains[self.domain].contacts]
        self.evaluations = 0
        self.progress = None  # a codegen.progress.Progress counting return maps, or None

    def __call__(self, x0: np.ndarray) -> tuple[np.ndarray, float]:
        name = self.plant.name
        st = self.sim.initial_state(name, self.domain, x0)
        edge = self.edge.name
        log = self.sim.run({name: st}, self.max_time, stop_on=lambda ev: ev["edge"] == edge,
                           grid_offset=self.grid_offset)
        self.evaluations += 1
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


class SectionChart:
    """Coordinates xi on the section around x*: x = project(x* + B xi), xi = B^T (reduce(x) - x*)."""

    def __init__(self, rmap: ReturnMap, x_ref: np.ndarray) -> None:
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

    def coords(self, x: np.ndarray) -> np.ndarray:
        d = self.rmap.reduce(x, self.x_ref) - self.x_ref
        n = self.n
        return np.concatenate([self.Bq.T @ d[:n], self.Bv.T @ d[n:]])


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
    return P0, D


def analyse(rmap: ReturnMap, x_guess: np.ndarray, newton_steps: int = 6, tol: float = 1e-9,
            eps: float = 1e-6, log=print, warmup: int = 30) -> PoincareResult:
    """Fixed point, then the multipliers at it.

    The designed gait is only approximately the closed-loop orbit (Bezier fit, zero-order
    hold), so first iterate the map itself (x <- P(x), which converges when the orbit is
    stable) while the residual decreases, then polish by damped Newton on the chart
    (backtracking when a step increases the residual or makes the walker fall).
    """
    x = rmap.reduce(x_guess, x_guess)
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
    chart = SectionChart(rmap, best_x)
    xi = np.zeros(chart.dim)
    it = 0
    P0, D = jacobian(rmap, chart, xi, eps)
    res = np.linalg.norm(P0 - xi, np.inf)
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
        it += 1
        log(f"  Newton {it}: |P(x) - x| = {res:.3e}" + ("" if accepted else " (no decrease, stopping)"))
        if not accepted:
            break
    x_fp = chart.point(xi)
    _, T = rmap(x_fp)
    mult = np.linalg.eigvals(D)
    mult = mult[np.argsort(-np.abs(mult))]
    return PoincareResult(x_fp, float(res), T, D, mult, chart.invariant, float(np.max(np.abs(mult))), it, chart.dim)


def gait_section(agent: str, gait, model, liftoff: str = "phase") -> tuple[Plant, Edge, bool]:
    """The unleashed agent on the gait's cycle: its plant, the section edge (the touchdown that
    starts domain 0) and whether the heading is a symmetry (no yaw row among the base outputs)."""
    from .outputs import BASE_ROWS

    graph = gait.graph(agent, list(model.feet), liftoff)
    edge = graph.edges[-1]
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
    rm = ReturnMap(plant, lambda d, x: ctl(d, x), edge, yaw_invariant=yaw_free, period=gait.period)
    rm.controller = ctl
    return rm, gait


def sigma_min_along_orbit(ctl, gait) -> dict[str, float]:
    """Per domain, the smallest singular value of the decoupling matrix A_v at the gait's points."""
    from .outputs import sigma_min

    return {name: sigma_min(ctl, name, gd) for name, gd in zip(gait.domain_names(), gait.domains)}


def main(argv: list[str] | None = None) -> int:
    import argparse
    import json
    import sys

    ap = argparse.ArgumentParser(prog="python -m runtime.poincare", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--agent", choices=sorted(DEFAULT_GAITS), required=True)
    ap.add_argument("--gait", help="stored gait (default: the agent's)")
    ap.add_argument("--design", default="auto", help="'auto' (stored output design if any), 'default', or a file")
    ap.add_argument("--liftoff", default="phase", choices=["force", "phase"],
                    help="liftoff guard: the phase reaches its designed end (default, as the dog scenario) "
                         "or the normal force reaches 0")
    ap.add_argument("--newton", type=int, default=6, help="Newton steps for the fixed point")
    ap.add_argument("--eps", type=float, default=1e-6, help="finite-difference step on the section")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout (progress on stderr)")
    args = ap.parse_args(argv)
    log = (lambda *a: None) if args.json else print
    try:
        rm, gait = setup(args.agent, args.gait, args.liftoff, args.design)
    except Exception as exc:  # missing gait / library: say what to do
        print(f"poincare: error: {exc}", file=sys.stderr)
        return 2
    log(f"Poincare analysis of {gait.name} ({rm.plant.model.name}), section: after {rm.edge.name} "
        f"({rm.edge.kind} of {list(rm.edge.feet)}), outputs: {rm.controller.design}")
    with Progress(None, "poincare", unit="return maps") as bar:  # on stderr: stdout keeps the JSON clean
        rm.progress = bar
        if bar.mode == "bar" and not args.json:
            log = bar.write  # the text lines above the bar
        res = analyse(rm, gait.state(0), newton_steps=args.newton, eps=args.eps, log=log)
    out = res.as_json()
    sig = sigma_min_along_orbit(rm.controller, gait)
    out.update({"agent": args.agent, "gait": gait.name, "section": rm.edge.name, "design": rm.controller.design,
                "liftoff": args.liftoff, "return_map_evaluations": rm.evaluations,
                "sigma_min_A": sig, "sigma_min_A_overall": min(sig.values())})
    if args.json:
        out.pop("fixed_point")
        print(json.dumps(out, indent=1))
    else:
        print(f"  fixed point residual {res.fixed_point_residual:.2e}, period {res.period:.4f} s, "
              f"{rm.evaluations} return maps")
        print(f"  invariant directions (multiplier 1): {', '.join(res.invariant_directions)}")
        print(f"  spectral radius of the restricted map: {res.spectral_radius:.4f}")
        print("  largest multipliers: " + ", ".join(f"{abs(z):.4f}" for z in res.multipliers[:6]))
        print("  smallest singular value of A_v along the orbit: "
              + ", ".join(f"{k} {v:.3g}" for k, v in sig.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
