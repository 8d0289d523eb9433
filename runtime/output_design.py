"""Systematic output design (DESIGN section 7, paper "Local Baseline Controllers";
reference/hzd_output_design.md sections 1.2-1.6): choose the coupling entries of H0 that
minimise the spectral radius of the Poincare Jacobian restricted to the non-invariant
directions.

    python -m runtime.output_design --agent human|dog [--iterations N] [--out FILE]

Parameterisation (a documented, finite family; the orbit stays invariant for every value,
because y = H0 (q - q*(tau))): H0 = H0_sel + sum_i xi_i E_i, where H0_sel is the greedy
selection of `outputs.py` and each E_i adds coordinate c to output row r in a domain and, with
the sign of the left/right mirror, the mirrored coordinate to the mirrored row in the mirrored
domain.  The pairs (r, c) couple the regulated outputs to the coordinates left to the zero
dynamics (stance-hip angles for the human; roll joints for the dog), i.e. foot placement and
posture adjustments that vanish on the orbit.

Optimiser: Nelder-Mead on rho(xi) (derivative free: rho is not differentiable where
eigenvalues cross; 150 evaluations by default, deterministic), DP by central differences at
each candidate's own fixed point, located by `poincare.analyse` (map iteration, then damped
Newton) from the previous candidate's fixed point; a candidate whose fixed point is not
located to 1e-6 counts as unstable.  Writes generated/controllers/<gait>.json with H0 per
domain, the gains, the history, the final spectral radius and the chart it was measured in.
`--chart exact` (the default, as `python -m runtime.poincare`) minimises the multipliers of M^-1 D;
`--chart stance` the earlier releases' M DP (README "Controllers and stability").  Stored:
human_walk, designed with the stance chart (rho 3.00 with the default outputs -> 0.43 as that chart
measures it; 0.505 in the exact chart); the dog's default outputs already give rho 0.13 (either).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from common.progress import Progress

from .gait import DEFAULT_GAITS, Gait, load_gait
from .outputs import CONTROLLER_DIR, DEFAULT_GAINS, gait_controller
from .plant import load_model
from .poincare import CHARTS, DEFAULT_CHART, ReturnMap, analyse, gait_section


def mirror_of(model, gait: Gait) -> tuple[np.ndarray, np.ndarray]:
    """(perm, sign) with q_mirror = sign * q[perm]: found from the gait itself (its second half is
    the reflection of the first), so no naming convention is assumed."""
    K = len(gait.domains)
    if K % 2:
        raise ValueError("mirror: the gait has an odd number of domains")
    a = np.vstack([d.q for d in gait.domains[:K // 2]])
    b = np.vstack([d.q for d in gait.domains[K // 2:]])
    a = a - a.mean(axis=0)
    b = b - b.mean(axis=0)
    n = model.n
    perm, sign = np.zeros(n, int), np.zeros(n)
    scale = max(np.abs(a).max(), 1e-9)
    for i in range(n):
        errs = {(j, s): np.abs(b[:, i] - s * a[:, j]).max() for j in range(n) for s in (1.0, -1.0)}
        low = min(errs.values())
        if low > 1e-6 * scale:
            raise ValueError(f"mirror: coordinate {model.coordinates[i]} of the second half matches no coordinate "
                             f"of the first half (best error {low:.2g})")
        ties = [k for k, e in errs.items() if e <= low + 1e-9 * scale]
        j, s = min(ties, key=lambda k: (k[0] != i, -k[1]))  # prefer itself, then +1, when ambiguous
        perm[i], sign[i] = j, s
    return perm, sign


@dataclass
class Family:
    """The coupling family: pairs (row name, coordinate) in the first half's domains, mirrored."""

    pairs: list[tuple[int, str, str]]  # (domain index in the first half, row name, coordinate)

    def H0s(self, model, gait: Gait, base: dict, xi: np.ndarray, perm, sign) -> dict[str, np.ndarray]:
        names = gait.domain_names()
        K = len(names)
        H = {k: base[k].H0.copy() for k in names}
        ci = model.coordinate_index
        for v, (d, row, coord) in zip(xi, self.pairs):
            r = base[names[d]].rows.index(row)
            H[names[d]][r, ci(coord)] += v
            # mirrored domain: row and coordinate mapped by the mirror (q_m = sign * q[perm])
            dm = d + K // 2
            rm = base[names[dm]].rows.index(_mirror_row(model, row, perm))
            cm = int(np.flatnonzero(perm == ci(coord))[0])
            s = sign[cm] * sign[_row_index(model, row, perm, mirrored=True)]
            H[names[dm]][rm, cm] += v * s
        return H


def _row_index(model, row: str, perm, mirrored: bool) -> int:
    i = model.coordinate_index(row)
    return int(np.flatnonzero(perm == i)[0]) if mirrored else i


def _mirror_row(model, row: str, perm) -> str:
    return model.coordinates[_row_index(model, row, perm, mirrored=True)]


DEFAULT_FAMILY = {
    # human, right stance (domain 0): swing-leg, torso and stance-knee outputs coupled to the stance hip
    "human": [(0, r, c) for r in ("L_hip_roll", "L_hip_pitch", "L_knee", "pitch", "roll", "R_knee")
              for c in ("R_hip_roll", "R_hip_pitch")],
    # dog: swing-leg outputs of the two-foot domain coupled to the stance legs' roll joints
    "dog": [(2, r, c) for r in ("FR_roll", "FR_pitch", "HL_roll", "HL_pitch") for c in ("FL_roll", "HR_roll")],
}


class Design:
    def __init__(self, agent: str, gait_name: str | None = None, liftoff: str = "phase", log=print,
                 chart: str = DEFAULT_CHART) -> None:
        self.agent = agent
        self.chart = chart  # the Poincare chart whose rho is minimised (runtime/poincare.py: --chart)
        self.gait = load_gait(gait_name or DEFAULT_GAITS[agent])
        self.model = load_model(self.gait.model)
        _, self.base = gait_controller(self.model, self.gait)
        self.family = Family(DEFAULT_FAMILY[agent])
        self.perm, self.sign = mirror_of(self.model, self.gait)
        self.plant, self.edge, self.yaw_invariant = gait_section(agent, self.gait, self.model, liftoff)
        self.log = log
        self.x_fp = self.gait.state(0)
        self.evaluations = 0
        self.history: list[dict] = []
        self.x_last: np.ndarray | None = None  # fixed point of the last candidate (continuation)
        self.fixed_points: dict = {}  # rounded xi -> that candidate's located fixed point (document() starts there)
        self.warmup = 20  # map iterations before Newton
        self.residual_ok = 1e-6  # a located fixed point: |P(x) - x| below this
        self.grid = "designed"  # the analysis' sample grid (poincare.analyse); --robust re-measures on "auto"
        self.progress: Progress | None = None  # counts objective evaluations

    def controller(self, xi: np.ndarray):
        H0 = self.family.H0s(self.model, self.gait, self.base, xi, self.perm, self.sign)
        ctl, _ = gait_controller(self.model, self.gait, H0, DEFAULT_GAINS)
        return ctl, H0

    def jacobian(self, xi: np.ndarray, newton: int = 4, eps: float = 1e-6):
        """(rho, DP, fixed-point residual, x) at the closed-loop fixed point for parameters xi.

        The fixed point is located by `poincare.analyse` (map iteration while it converges,
        then damped Newton), started from the last candidate's fixed point (continuation:
        Nelder-Mead moves in small steps) or from the designed gait state.
        """
        ctl, _ = self.controller(xi)
        rm = ReturnMap(self.plant, lambda d, x: ctl(d, x), self.edge, self.yaw_invariant, period=self.gait.period)
        rm.chart_exact = self.chart == "exact"
        guesses = [self.x_last] if self.x_last is not None else []
        guesses.append(self.x_fp)
        best = None
        for g in guesses:
            try:
                r = analyse(rm, g, newton_steps=newton, eps=eps, log=lambda *a: None, warmup=self.warmup,
                            grid=self.grid)
            except RuntimeError:
                continue
            if best is None or r.fixed_point_residual < best.fixed_point_residual:
                best = r
            if r.fixed_point_residual < self.residual_ok:
                break
        self.evaluations += rm.evaluations
        if best is None:
            raise RuntimeError("no return to the section from the gait state")
        if best.fixed_point_residual < self.residual_ok:
            self.x_last = best.fixed_point
            self.fixed_points[tuple(np.round(xi, 12))] = best.fixed_point
        return best.spectral_radius, best.jacobian, best.fixed_point_residual, best.fixed_point

    def objective(self, xi: np.ndarray) -> float:
        rho = self._objective(xi)
        if self.progress is not None:
            best = min((h["rho"] for h in self.history), default=float("nan"))
            self.progress.update(1, lambda: f"best rho {best:.4f}")
        return rho

    def _objective(self, xi: np.ndarray) -> float:
        try:
            rho, _, res, x = self.jacobian(xi)
        except RuntimeError as exc:  # fell or never returned to the section
            self.log(f"    xi = {np.round(xi, 3)}: {exc}")
            return 1e3
        if res > self.residual_ok:  # no fixed point located: rho is not a multiplier; count it as unstable
            rho = max(rho, 1.0) + res
        self.history.append({"xi": xi.tolist(), "rho": rho, "residual": res})
        self.log(f"    rho = {rho:.4f}  (fixed-point residual {res:.1e})  xi = {np.round(xi, 3)}")
        return rho

    def run(self, iterations: int = 60, xi0: np.ndarray | None = None) -> dict:
        t0 = time.perf_counter()
        xi0 = np.zeros(len(self.family.pairs)) if xi0 is None else xi0
        r0 = self.objective(xi0)
        self.log(f"  initial outputs: rho = {r0:.4f}")
        opt = minimize(self.objective, xi0, method="Nelder-Mead",
                       options={"maxfev": iterations, "initial_simplex": _simplex(xi0, 0.3), "xatol": 1e-3,
                                "fatol": 1e-4})
        return self.document(self.best_candidate(opt.x), r0, t0)

    def best_candidate(self, fallback: np.ndarray) -> np.ndarray:
        """The evaluated candidate of smallest rho with a located fixed point (`fallback`, Nelder-Mead's
        x, when there is none).  Nelder-Mead's x is not always it: when the evaluation budget runs
        out right after a reflection that improved on the best vertex, scipy drops that point (the
        expansion's call raises before the reflection enters the simplex) and returns the old best
        vertex; the stored human_walk_matched_lift design came out at rho 0.594 although its history
        held 0.5226."""
        ok = [h for h in self.history if h["residual"] < self.residual_ok]
        if not ok:
            return np.asarray(fallback, float)
        return np.asarray(min(ok, key=lambda h: h["rho"])["xi"], float)

    def document(self, xi: np.ndarray, r0: float, t0: float) -> dict:
        """The controller file of the candidate xi (its rho recomputed at its own fixed point: the
        search's fixed point of xi, when located, is the first guess, not the last candidate's)."""
        own = self.fixed_points.get(tuple(np.round(xi, 12)))
        if own is not None:
            self.x_last = own
        rho, D, res, x = self.jacobian(xi, newton=8)
        _, H0 = self.controller(xi)
        return {
            "format": "guidedog.controller/1",
            "agent": self.agent,
            "gait": self.gait.name,
            "model": self.model.name,
            "method": "Nelder-Mead on the spectral radius of the finite-difference Poincare Jacobian (runtime/output_design.py)",
            "chart": self.chart,
            "family": [list(p) for p in self.family.pairs],
            "xi": xi.tolist(),
            "gains": {"kp": DEFAULT_GAINS[0], "kd": DEFAULT_GAINS[1], "kv": DEFAULT_GAINS[2]},
            "liftoff": self.plant.graph.edges[0].guard if not self.plant.graph.edges[0].impact else "impact",
            "rho_initial": r0,
            "rho": rho,
            "fixed_point_residual": res,
            "evaluations": self.evaluations,
            "wall_time_s": time.perf_counter() - t0,
            "rows": {k: self.base[k].rows for k in H0},
            "H0": {k: v.tolist() for k, v in H0.items()},
            "history": self.history,
        }


# The robustness check of `--robust` (README "Theorem 1"): the `human` scenario's push (0.05 m/s
# sideways and 0.05 rad/s in yaw at the start) and its mirror image; a candidate passes when the
# walk from the gait's initial state with each push runs ROBUST_DURATION s with status ok.
ROBUST_PUSHES = [{"y": 0.05, "yaw": 0.05}, {"y": -0.05, "yaw": -0.05}]
ROBUST_DURATION = 10.0


def push_test(design: "Design", xi: np.ndarray, pushes=None, duration: float = ROBUST_DURATION) -> list[dict]:
    """Walk the candidate's closed loop (the agent's unleashed scenario with this gait and these
    outputs) from the gait's initial state after each push; per push: status and stop time."""
    import tempfile

    from .scenario import build, load_scenario

    _, H0 = design.controller(xi)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{design.gait.name}.json"
        path.write_text(json.dumps({"gait": design.gait.name, "H0": {k: v.tolist() for k, v in H0.items()}}))
        for push in (pushes or ROBUST_PUSHES):
            sc = load_scenario(design.agent)
            spec = sc.agents[design.agent]
            spec.gait, spec.perturb_q, spec.perturb_dq = design.gait.name, {}, dict(push)
            spec.controller.design = str(path)
            b = build(sc)
            b.simulator.opt.progress = False
            log = b.simulator.run(b.initial, duration)
            t_end = float(log.t[~np.isnan(log.t)][-1]) if np.any(~np.isnan(log.t)) else 0.0
            out.append({"push_dq": dict(push), "status": log.status, "t_end": t_end, "reason": log.reason})
    return out


def select_robust(design: "Design", stored: dict, rho_max: float = 0.9, candidates: int = 20, log=print) -> dict:
    """`--robust`: the candidates of a stored design's history (ordered by rho, those with rho < rho_max
    and a located fixed point), the first `candidates` of them push-tested (push_test); the one
    with the smallest rho that passes every push is written.  The spectral radius alone says
    nothing about the basin: the matched person's design of smallest rho falls 0.63 s after the
    scenario's push (README "Theorem 1")."""
    t0 = time.perf_counter()
    hist = [h for h in stored["history"] if h["rho"] < rho_max and h["residual"] < design.residual_ok]
    seen, order = set(), []
    for h in sorted(hist, key=lambda h: h["rho"]):
        key = tuple(np.round(h["xi"], 12))
        if key not in seen:
            seen.add(key)
            order.append(h)
    tested = []
    for h in order[:candidates]:
        xi = np.asarray(h["xi"], float)
        res = push_test(design, xi)
        ok = all(r["status"] == "ok" for r in res)
        tested.append({"xi": h["xi"], "rho": h["rho"], "pass": ok,
                       "t_end": [r["t_end"] for r in res]})
        log(f"    rho {h['rho']:.4f}: " + ", ".join(f"{r['status']} ({r['t_end']:.2f} s)" for r in res)
            + ("  PASS" if ok else ""))
        if ok:
            # re-measured from the gait state (not from a neighbour's fixed point, as in the search) with the
            # events kept away from sample instants (poincare --grid auto: on the designed grid the matched
            # person's stride events fall microseconds from a sample and the map is not smooth there)
            design.warmup, design.grid = 60, "auto"
            doc = design.document(xi, stored.get("rho_initial", float("nan")), t0)
            doc["method"] = (stored.get("method", "").split("; then --robust")[0] + "; then --robust: the candidate of smallest rho whose walk "
                             "survives the push test (runtime/output_design.py: select_robust)")
            doc["robustness"] = {"pushes_dq": ROBUST_PUSHES, "duration_s": ROBUST_DURATION, "rho_max": rho_max,
                                 "tested": tested, "from": stored.get("gait")}
            doc["history"] = stored["history"]
            doc["evaluations"] = stored.get("evaluations", 0) + design.evaluations
            return doc
    raise RuntimeError(f"--robust: none of the {len(tested)} candidates with rho < {rho_max} survives the push test")


def _simplex(x0: np.ndarray, step: float) -> np.ndarray:
    S = [x0]
    for i in range(len(x0)):
        e = x0.copy()
        e[i] += step
        S.append(e)
    return np.array(S)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m runtime.output_design", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--agent", choices=sorted(DEFAULT_GAITS), required=True)
    ap.add_argument("--gait", help="stored gait (default: the agent's)")
    ap.add_argument("--iterations", type=int, default=150, help="objective evaluations of Nelder-Mead")
    ap.add_argument("--liftoff", default="phase", choices=["force", "phase"], help="liftoff guard (as python -m runtime.poincare)")
    ap.add_argument("--out", type=Path, help="default: generated/controllers/<gait>.json")
    ap.add_argument("--start", type=Path, default=None,
                    help="start Nelder-Mead from the couplings xi of this stored design (same family; e.g. the "
                         "design of a neighbouring gait) instead of xi = 0")
    ap.add_argument("--robust", type=Path, default=None, metavar="FILE",
                    help="no optimisation: from the history of this stored design, the candidate of smallest rho "
                         "that survives the push test (select_robust); written to --out")
    ap.add_argument("--chart", choices=CHARTS, default=DEFAULT_CHART,
                    help="the Poincare chart whose spectral radius is minimised (as python -m runtime.poincare); "
                         "the stored designs without a 'chart' entry were made with 'stance'")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    stored = json.loads(args.robust.read_text()) if args.robust is not None else None
    # --robust re-ranks a stored design's history: in the chart that design was made with
    d = Design(args.agent, args.gait, args.liftoff, chart=stored.get("chart", "stance") if stored else args.chart)
    if stored is not None:
        if stored.get("gait") != d.gait.name or [list(p) for p in d.family.pairs] != stored.get("family"):
            ap.error(f"--robust {args.robust}: a design of another gait or coupling family")
        print(f"output design for {args.agent} on gait {d.gait.name}: --robust selection from {args.robust}")
        try:
            out = select_robust(d, stored)
        except RuntimeError as exc:
            print(f"output_design: {exc}", file=sys.stderr)
            return 1
        path = args.out or CONTROLLER_DIR / f"{d.gait.name}.json"
        path.write_text(json.dumps(out, indent=1) + "\n")
        print(f"  rho {out['rho']:.4f} (the candidate of smallest rho, {stored['rho']:.4f}, did not survive); wrote {path}"
              if out["xi"] != stored["xi"] else f"  rho {out['rho']:.4f}; wrote {path}")
        return 0
    xi0 = None
    if args.start is not None:
        start = json.loads(args.start.read_text())
        if [list(p) for p in d.family.pairs] != start.get("family"):
            ap.error(f"--start {args.start}: its coupling family differs from this design's")
        xi0 = np.asarray(start["xi"], float)
    print(f"output design for {args.agent} on gait {d.gait.name}: {len(d.family.pairs)} coupling parameters"
          + (f", from the couplings of {args.start}" if xi0 is not None else ""))
    # the initial candidate + at most `iterations` Nelder-Mead evaluations; per-candidate lines above the bar
    with Progress(args.iterations + 1, "output design", unit="candidates", enabled=not args.quiet) as bar:
        d.progress = bar
        d.log = bar.write
        out = d.run(args.iterations, xi0)
    if xi0 is not None:
        out["start"] = str(args.start)
    path = args.out or CONTROLLER_DIR / f"{d.gait.name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"  rho: {out['rho_initial']:.4f} -> {out['rho']:.4f} in {out['evaluations']} return maps, "
          f"{out['wall_time_s']:.0f} s; wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
