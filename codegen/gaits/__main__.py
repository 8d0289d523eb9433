"""`python -m codegen.gaits` (= `make gaits`): periodic gaits by direct collocation (DESIGN section 6).

    python -m codegen.gaits                      # both gaits from the documented cold-start guess
    python -m codegen.gaits --agent human        # dog | human | both
    python -m codegen.gaits --gait human_walk_matched   # one or more gaits by name (any in GAITS or VARIANTS)
    python -m codegen.gaits --warm-start         # start from the stored gait instead
    options: --out DIR  --max-iter N  --quiet (no progress output)  --ipopt-log (IPOPT's iteration table instead)

Writes generated/gaits/<name>.json (format: docs/gait_format.md) and <name>.png.  A failed or
non-converged optimisation prints the violated constraint groups, writes the best iterate to
<name>.failed.json and leaves the stored gait untouched.  Exit status 0 when every requested
gait converged, 1 otherwise.

The two gaits (paper section "Numerical simulations"; choices documented in GAITS below):
  vision60_trot  8 domains (4-3-2-3 x 2, spec cycle), 1.2 m/s, period T^d = 0.4 s
  human_walk     2 domains (right / left stance, heel-strike impact), 1.1 m/s, period T^h = 1.2 s
                 (step 0.66 m, cadence 100 steps/min: typical for a 1.75 m adult at 1.1 m/s)
  Assumption 2 (N^d T^d = N^h T^h): N^d = 3, N^h = 1, common period 1.2 s.

Variants (not part of `make gaits`; selected with --gait NAME, same mechanism, other numbers):
  human_walk_matched  human_walk at the dog's speed 1.2 m/s, period 1.2 s (step 0.72 m, 100
                      steps/min): N^d L^d = N^h L^h = 1.44 m and equal speeds, the gait pair for a
                      period-one leashed gait (README "Theorem 1", issue 9)
  human_walk_matched_lift  human_walk_matched with the trailing foot leaving at >= 0.3 m/s at the
                      heel strike (instead of 0.1): a transversal liftoff (README "Theorem 1")
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # IPOPT / MUMPS single-threaded (2 shared cores)

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field, replace  # noqa: E402
from fractions import Fraction  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from common.progress import Progress  # noqa: E402

from ..control.virtual_constraints import PHASE_DEFINITION  # noqa: E402
from .collocation import Collocation, CollocationSettings, hybrid_cycle  # noqa: E402
from .guess import kinematic_guess  # noqa: E402
from .io import FORMAT, GAITS_DIR, REPO, read_gait, source_info, warm_start_blocks, write_gait  # noqa: E402
from .model import GaitModel, load_gait_model  # noqa: E402
from .result import expand_cycle, fit_domain  # noqa: E402

MAX_VIOLATION = 1e-6  # largest accepted constraint violation of a stored gait (physical units)


@dataclass
class GaitConfig:
    name: str
    agent: str
    robot: str
    speed: float
    period: float
    intervals: list[int]          # per optimised domain
    durations: list[float]        # guessed domain durations (rescaled to the period)
    base_height: float            # initial guess: base height [m]
    foot_offsets: dict            # initial guess: foot xy relative to the base [m]
    seed: dict                    # initial guess: IK seed, joint name -> angle [rad]
    bezier_degree: int
    settings: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    # cold start only: settings overrides of preliminary solves, each warm-starting the next and
    # the last one warm-starting the final problem (continuation in the regularisers)
    continuation: list[dict] = field(default_factory=list)


GAITS = {
    "dog": GaitConfig(
        name="vision60_trot", agent="dog", robot="vision60", speed=1.2, period=0.4,
        intervals=[3, 3, 12, 3], durations=[0.02, 0.03, 0.12, 0.03],
        base_height=0.45,
        foot_offsets={"FL": (0.325, 0.2255), "FR": (0.325, -0.2255), "HL": (-0.325, 0.2255), "HR": (-0.325, -0.2255)},
        seed={f"{leg}_{j}": a for leg in ("FL", "FR", "HL", "HR") for j, a in (("roll", 0.0), ("pitch", 0.854), ("knee", 1.645))},
        bezier_degree=10,
        settings=dict(mu=0.6, clearance=0.06, t_min=0.02, phase_rate_min=0.1, u_ref=10.0, a_ref=10.0,
                      w_acc=1e-3, w_odd=0.0, linear_controls=True,
                      base_lower={"z": 0.35, "yaw": -0.2, "pitch": -0.2, "roll": -0.2},
                      base_upper={"z": 0.48, "yaw": 0.2, "pitch": 0.2, "roll": 0.2}),
        notes=[
            "Nominal standing pose (initial guess only): body frame 0.45 m above the ground, each foot "
            "under its hip-pitch joint (x = +-0.325 m, y = +-0.2255 m in the body frame), found by IK "
            "(codegen/gaits/guess.py solve_feet_ik): (roll, pitch, knee) = (0, 0.854, 1.645) rad per leg, "
            "~10 N m static knee torque per leg; a body height in the middle of the leg's range "
            "(0.35 m: knee 1.12 rad, 0.48 m: knee 1.84 rad).",
            "Body height bounded to [0.35, 0.48] m: without the upper bound the torque optimum rises to "
            "0.52 m, straightening the legs towards the knee singularity (knee = pi).",
            "Every domain lasts at least t_min = 20 ms (the torque optimum shrinks the 4- and 3-leg "
            "domains to that bound: the 8-domain structure is kept as the paper's model requires).",
        ]),
    "human": GaitConfig(
        name="human_walk", agent="human", robot="human", speed=1.1, period=1.2,
        intervals=[60], durations=[0.6],
        base_height=0.86, foot_offsets={"R": (0.0, -0.09), "L": (0.0, 0.09)},
        seed={"R_knee": 0.2, "L_knee": 0.2}, bezier_degree=16,
        settings=dict(mu=0.6, clearance=0.05, t_min=0.1, phase_rate_min=0.1, u_ref=50.0, a_ref=10.0,
                      w_acc=0.1, w_odd=0.0, linear_controls=True,
                      base_lower={"z": 0.6, "yaw": -0.1, "pitch": 0.0, "roll": -0.1},
                      base_upper={"z": 1.0, "yaw": 0.1, "pitch": 0.15, "roll": 0.1}),
        notes=[
            "Step length 0.66 m and cadence 100 steps/min (stride 1.2 s) at 1.1 m/s: typical of a "
            "1.75 m adult (step length ~0.37 x height, cadence 95-110 steps/min at this speed).",
            "Trunk (HAT) bounds for a human-like posture: pitch (forward lean) in [0, 0.15] rad, roll "
            "and yaw within +-0.1 rad; without them the torque optimum leans 17 deg forward and "
            "turns the trunk by +-0.5 rad about the vertical.",
            "Point feet without ankles: the swing foot clears a 5 cm envelope (apex at mid-swing).",
            "Joint-acceleration regulariser w_acc = 0.1 (a_ref = 10 rad/s^2): with 1e-3 the torque optimum "
            "lets the swing foot hover ~5 mm above the ground for the last 0.1 s of the step and then "
            "collapses the stance knee (-10 rad/s, -800 rad/s^2, normal force 2.4 body weights) to meet "
            "the touchdown speed; such an orbit is far from the zero dynamics of any smooth virtual "
            "constraint (Bezier velocity error 0.14 rad/s) and its HZD closed loop is unstable.  With 0.1 "
            "the heel strike is clean (force peak 1.5 body weights) and the degree-16 fit error 1e-4 rad.",
            "Cold start by continuation: first solved with w_acc = 1e-3 from the kinematic guess, then "
            "with w_acc = 0.1 from that solution (~2.5x fewer IPOPT iterations than a direct solve, and a "
            "lower cost).",
        ],
        continuation=[{"w_acc": 1e-3}]),
}


# Variants of the agents' gaits: the same configuration with other design numbers (selected by name
# with --gait; `make gaits` does not rebuild them).
VARIANTS = {
    "human_walk_matched": replace(
        GAITS["human"], name="human_walk_matched", speed=1.2,
        settings={**GAITS["human"].settings, "impact_liftoff_speed_min": 0.1},
        notes=["Matched to the dog's trot for the leashed pair (README \"Theorem 1\", issue 9): 1.2 m/s and "
               "period 1.2 s, so step 0.72 m at cadence 100 steps/min and stride 1.44 m = 3 trot strides of "
               "0.48 m (N^d L^d = N^h L^h at a common speed); otherwise the settings of human_walk.  A long step "
               "for a 1.75 m adult: at 1.2 m/s a self-selected walk has roughly 105-110 steps/min and a step "
               "near 0.66-0.69 m (approximate figures).",
               "The trailing foot leaves the ground at the heel strike moving up at >= 0.1 m/s "
               "(impact_liftoff_speed_min; human_walk: 0, and it leaves at 0.31 m/s): without the margin the "
               "optimum at 1.2 m/s releases it with zero vertical speed (a grazing liftoff, 3e-9 m/s "
               "downward), the transversality the touchdown guard already has (touchdown_speed_min)."]
              + GAITS["human"].notes[1:]),
}
VARIANTS["human_walk_matched_lift"] = replace(
    VARIANTS["human_walk_matched"], name="human_walk_matched_lift",
    settings={**GAITS["human"].settings, "impact_liftoff_speed_min": 0.3},
    notes=["human_walk_matched with the trailing foot leaving the ground at the heel strike at >= 0.3 m/s "
           "(impact_liftoff_speed_min; human_walk's own optimum leaves at 0.31 m/s without a bound).  Why "
           "(README \"Theorem 1\", measured): human_walk_matched's trailing foot leaves at the 0.1 m/s bound, "
           "needs 14-38 ms to rise the 2 mm that arm its touchdown guard, and after a yaw-rate push of 0.01 "
           "rad/s it re-enters the ground (a scuff that breaks the touchdown order): the person falls within "
           "3-7 s unleashed after pushes of 0.01-0.05 rad/s or 0.05 m/s, and leashed within 2.4-6.7 s."]
    + VARIANTS["human_walk_matched"].notes)
CONFIGS = {c.name: c for c in [*GAITS.values(), *VARIANTS.values()]}


def common_period(cfg_d: GaitConfig, cfg_h: GaitConfig) -> dict:
    """Smallest N^d, N^h with N^d T^d = N^h T^h (paper Assumption 2)."""
    Td = Fraction(cfg_d.period).limit_denominator(1000)
    r = Fraction(cfg_h.period).limit_denominator(1000) / Td
    return {"N_dog": r.numerator, "N_human": r.denominator, "T": float(r.numerator * Td)}


def settings_of(cfg: GaitConfig, args) -> CollocationSettings:
    s = CollocationSettings(speed=cfg.speed, period=cfg.period, intervals=list(cfg.intervals), **cfg.settings)
    if args.max_iter is not None:
        s.max_iter = args.max_iter
    s.print_level = 5 if args.ipopt_log else 0
    return s


def solve_with_progress(col: Collocation, w0: np.ndarray, warm: bool, desc: str, args):
    """col.solve with a progress display of the IPOPT iterations (none with --quiet or --ipopt-log)."""
    bar = Progress(None, desc, unit="IPOPT iterations", enabled=not (args.quiet or args.ipopt_log))
    state = {"k": -1}  # IPOPT reports its starting point as iteration 0

    def step(violation: float, objective: float) -> None:
        state.update(k=state["k"] + 1, v=violation, f=objective)
        bar.update_to(state["k"], lambda: f"constraint violation {state['v']:.1e}, cost {state['f']:.5g}")

    try:
        return col.solve(w0, warm=warm, on_iteration=step)
    finally:
        bar.close()


def seed_vector(model: GaitModel, cfg: GaitConfig) -> np.ndarray:
    q = np.zeros(model.n)
    for name, a in cfg.seed.items():
        q[model.coordinates.index(name)] = a
    return q


# ---------------------------------------------------------------------------- the stored data
def gait_data(cfg: GaitConfig, model: GaitModel, col: Collocation, w: np.ndarray, res, warm: bool,
              common: dict, warm_from: str | None = None) -> tuple[dict, list[np.ndarray], list[str]]:
    """The JSON document of a solution, the foot heights per domain (plot) and a list of problems."""
    doms, edges = expand_cycle(col, w)
    problems: list[str] = []
    out_doms = []
    heights = []
    order = model.foot_names
    for i, dm in enumerate(doms):
        fit = fit_domain(model, dm, cfg.bezier_degree)
        if not (fit["monotonic_nodes"] and fit["monotonic_dense"]):
            problems.append(f"domain {i}: tau is not strictly increasing (min dtheta/dt {fit['min_dtheta']:.3g})")
        P = dm["q"].shape[1]
        hz = np.array(model.feet.map(P)(dm["q"], dm["dq"])[0])[2].reshape(P, -1).T  # (feet x P)
        heights.append(hz)
        e = edges[i]
        out_doms.append({
            "index": i, "contact": list(dm["contact"]), "name": "_".join(dm["contact"]) or "flight",
            "duration": dm["T"], "t0": dm["t0"], "intervals": dm["N"], "t": dm["t"],
            "q": dm["q"].T, "dq": dm["dq"].T, "ddq": dm["ddq"].T, "u": dm["u"].T, "lambda": dm["lam"].T,
            "next": {"domain": (i + 1) % len(doms), "kind": e["kind"], "added": list(e["added"]),
                     "removed": list(e["removed"]), "impulse": e["impulse"]},
            "phase": {"stance_feet": list(dm["contact"]), "theta_plus": fit["theta_plus"],
                      "theta_minus": fit["theta_minus"], "tau": fit["tau"], "dtheta": fit["dtheta"],
                      "strictly_increasing": fit["monotonic_nodes"] and fit["monotonic_dense"],
                      "min_dtheta": fit["min_dtheta"]},
            "bezier": {"degree": fit["degree"], "alpha_q": fit["alpha_q"], "alpha_dq": fit["alpha_dq"],
                       "alpha_dtheta": fit["alpha_dtheta"], "alpha_u": fit["alpha_u"],
                       "alpha_feet_z": fit["alpha_feet_z"], "fit_error_feet_z": fit["fit_error_feet_z"],
                       "fit_error_feet_dz_chain": fit["fit_error_feet_dz_chain"],
                       "fit_error_dtheta": fit["fit_error_dtheta"], "fit_error_u": fit["fit_error_u"],
                       "fit_error_q": fit["fit_error_q_dense"], "fit_error_q_nodes": fit["fit_error_q_nodes"],
                       "fit_error_dq": fit["fit_error_dq_dense"], "fit_error_dq_chain": fit["fit_error_dq_chain"],
                       "max_fit_error_dq_chain": float(fit["fit_error_dq_chain"].max()),
                       "max_fit_error_q": float(fit["fit_error_q_dense"].max()),
                       "max_fit_error_dq": float(fit["fit_error_dq_dense"].max())},
        })
    T = sum(d["T"] for d in doms)
    x0, x1 = doms[0]["q"][0, 0], doms[-1]["q"][0, -1]
    vavg = (x1 - x0) / T
    stride = cfg.speed * T
    gait = {"speed": cfg.speed, "period": T, "average_speed": vavg, "stride_length": stride,
            "step_length": stride / 2, "steps_per_minute": 2 * 60.0 / T, "common_period": common,
            "symmetry": "mirror (second half = first half reflected y -> -y)" if col.cycle.mirrored else "none",
            "duty_factor": {f: sum(d["T"] for d in doms if f in d["contact"]) / T for f in order}}
    if cfg.agent == "human":  # heel strike of L at the end of R stance
        pR = np.array(model.feet(doms[0]["q"][:, 0], doms[0]["dq"][:, 0])[0])[:, order.index("R")]
        pL = np.array(model.feet(doms[0]["q"][:, -1], doms[0]["dq"][:, -1])[0])[:, order.index("L")]
        gait["step_length_feet"] = float(pL[0] - pR[0])
        gait["step_width"] = float(abs(pL[1] - pR[1]))
    u2 = 0.0
    for d in doms:
        wts = np.ones(d["q"].shape[1])
        wts[1::2] = 4.0
        wts[2:-1:2] = 2.0
        u2 += d["T"] * float(wts @ (d["u"] ** 2).sum(axis=0)) / (6.0 * d["N"])
    s = col.s
    data = {
        "format": FORMAT, "name": cfg.name, "agent": cfg.agent,
        "robot": {"name": model.name, "urdf": str(model.spec.urdf.relative_to(REPO)),
                  "spec": str(Path(model.spec.source).resolve().relative_to(REPO)), "mass": model.mass,
                  "coordinates": model.coordinates, "actuated": [model.coordinates[i] for i in model.actuated],
                  "feet": dict(model.spec.feet), "foot_order": order,
                  "foot_frames": {f.name: {"link": f.link, "offset": list(f.offset), "world_offset": list(f.world_offset)}
                                  for f in model.foot_frames}},
        "gait": gait,
        "collocation": {
            "method": "Hermite-Simpson, separated form; knots at even point indices, interval mid-points at odd ones",
            "contact_level": s.contact_level, "intervals": [d["N"] for d in doms], "mu": s.mu,
            "friction_model": "pyramid |f_x|, |f_y| <= mu/sqrt(2) f_z inside the cone |f_t| <= mu f_z",
            "clearance": s.clearance, "clearance_envelope": "h_swing >= clearance * 16 s^2 (1-s)^2, s = swing time fraction",
            "phase_rate_min": s.phase_rate_min, "t_min": s.t_min, "base_lower": s.base_lower,
            "base_upper": s.base_upper, "u_ref": s.u_ref, "a_ref": s.a_ref, "w_acc": s.w_acc, "w_odd": s.w_odd,
            "touchdown_speed_min": s.touchdown_speed_min, "liftoff_rate_min": s.liftoff_rate_min,
            "impact_liftoff_speed_min": s.impact_liftoff_speed_min,
            "linear_controls": s.linear_controls, "linear_forces": s.linear_forces,
            "continuation": cfg.continuation if not warm else [],
            "cost": "(1/T) int |u|^2 dt / u_ref^2 + w_acc (1/T) int |ddq_joints|^2 dt / a_ref^2 + w_odd (knot/mid-point force oscillation)",
            "initial_guess": (f"stored gait {warm_from} (warm start)" if warm_from
                              else "stored gait (warm start)") if warm else "kinematic IK sketch (codegen/gaits/guess.py)",
            "notes": cfg.notes},
        "solver": {"name": "ipopt (casadi " + __import__("casadi").__version__ + ", MUMPS, exact Hessian)",
                   "status": res.status, "success": res.success, "iterations": res.iterations,
                   "wall_time_s": res.wall_time, "build_time_s": col.build_time, "tol": s.tol,
                   "constr_viol_tol": s.constr_viol_tol, "max_violation": max(col.violations(w).values()),
                   "violations": col.violations(w), "variables": col.nw, "constraints": col.ng},
        "cost": {"objective": float(res.objective), "torque_integral": u2, "mean_torque_squared": u2 / T},
        "source": source_info([model.spec.urdf, Path(model.spec.source)]),
        "phase": {"definition": PHASE_DEFINITION, "yaw_coordinate": "yaw", "base_xy_coordinates": ["x", "y"]},
        "domains": out_doms,
    }
    return data, heights, problems


# ---------------------------------------------------------------------------- one gait
def run_gait(cfg: GaitConfig, args, common: dict) -> bool:
    from .plot import plot_gait

    out: Path = args.out
    path = out / f"{cfg.name}.json"
    t0 = time.perf_counter()
    model = load_gait_model(cfg.robot)
    cyc = hybrid_cycle(model, model.spec.cycle)
    col = Collocation(model, cyc, settings_of(cfg, args))
    warm = bool(args.warm_start) or bool(getattr(args, "warm_start_from", None))
    if getattr(args, "warm_start_from", None):  # another stored gait of the same model and cycle (a neighbour)
        src = out / f"{args.warm_start_from}.json"
        if not src.exists():
            print(f"gaits: {src} does not exist; --warm-start-from needs a stored gait", file=sys.stderr)
            return False
        blocks = warm_start_blocks(read_gait(src), col)
        guess = f"the stored gait {args.warm_start_from}"
    elif warm:
        if not path.exists():
            print(f"gaits: {path} does not exist; --warm-start needs a stored gait", file=sys.stderr)
            return False
        blocks = warm_start_blocks(read_gait(path), col)
        guess = "the stored gait"
    else:
        blocks = kinematic_guess(col, cfg.durations, cfg.base_height, cfg.foot_offsets, seed_vector(model, cfg))
        guess = "the kinematic cold-start guess"
    w0 = col.pack(blocks)
    print(f"gaits: {cfg.name}: {len(cyc.contacts)} domains ({col.H} optimised{', mirror symmetry' if cyc.mirrored else ''}), "
          f"{col.nw} variables, {col.ng} constraints, built in {time.perf_counter() - t0:.1f} s; "
          f"IPOPT from {guess}", flush=True)
    stages = []
    if not warm and cfg.continuation:
        for k, over in enumerate(cfg.continuation):
            cs = settings_of(cfg, args)
            for key, v in over.items():
                setattr(cs, key, v)
            pre = solve_with_progress(Collocation(model, cyc, cs), w0, k > 0, f"gaits: {cfg.name} stage {k + 1}", args)
            stages.append({"settings": over, "status": pre.status, "iterations": pre.iterations,
                           "wall_time_s": pre.wall_time})
            print(f"gaits: {cfg.name}: continuation stage {k + 1} {over}: {pre.status} after {pre.iterations} "
                  f"iterations, {pre.wall_time:.1f} s", flush=True)
            if not pre.success:
                print(f"gaits: {cfg.name}: continuation stage {k + 1} did not converge; going on from its best iterate")
            w0 = pre.w if pre.success else pre.best_w
    res = solve_with_progress(col, w0, warm or bool(stages), f"gaits: {cfg.name}", args)
    if stages:
        stages.append({"settings": "final", "status": res.status, "iterations": res.iterations,
                       "wall_time_s": res.wall_time})
        res.iterations = sum(st["iterations"] for st in stages)
        res.wall_time = sum(st["wall_time_s"] for st in stages)
    w = res.w if res.success else res.best_w
    data, heights, problems = gait_data(cfg, model, col, w, res, warm, common, getattr(args, "warm_start_from", None))
    data["solver"]["stages"] = stages
    viol = data["solver"]["violations"]
    ok = res.success and data["solver"]["max_violation"] <= MAX_VIOLATION and not problems
    g = data["gait"]
    print(f"gaits: {cfg.name}: {res.status} after {res.iterations} iterations, optimisation wall time "
          f"{res.wall_time:.1f} s; cost {res.objective:.6g} (mean |u|^2 {data['cost']['mean_torque_squared']:.4g} N^2 m^2), "
          f"period {g['period']:.4g} s, average speed {g['average_speed']:.6g} m/s, step {g['step_length']:.4g} m, "
          f"max violation {data['solver']['max_violation']:.2e}")
    print("gaits:   durations [s]: " + ", ".join(f"{d['name']} {d['duration']:.4f}" for d in data["domains"]))
    print("gaits:   max Bezier fit error of q (degree {}): {:.2e}".format(
        cfg.bezier_degree, max(d["bezier"]["max_fit_error_q"] for d in data["domains"])))
    if ok:
        write_gait(path, data)
        png = out / f"{cfg.name}.png"
        plot_gait(data, heights, png)
        failed = out / f"{cfg.name}.failed.json"
        print(f"gaits: wrote {path.relative_to(REPO) if path.is_relative_to(REPO) else path} and {png.name}")
        if failed.exists():
            print(f"gaits: note: an older failed iterate {failed.name} is still there")
        return True
    failed = out / f"{cfg.name}.failed.json"
    write_gait(failed, data)
    print(f"gaits: {cfg.name}: FAILED ({res.status}); the stored gait {path.name} is left untouched; "
          f"best iterate in {failed.name}", file=sys.stderr)
    bad = sorted(((v, k) for k, v in viol.items() if v > MAX_VIOLATION), reverse=True)
    for v, k in bad:
        print(f"gaits:   violated: {k:22s} by {v:.3e}", file=sys.stderr)
    for p in problems:
        print(f"gaits:   {p}", file=sys.stderr)
    return False


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m codegen.gaits", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--agent", choices=["dog", "human", "both"], default="both",
                    help="the agents' default gaits (default: both)")
    ap.add_argument("--gait", nargs="+", choices=sorted(CONFIGS), metavar="NAME",
                    help=f"gaits by name instead of --agent: {', '.join(sorted(CONFIGS))}")
    ap.add_argument("--warm-start", action="store_true", help="start from the stored gait (default: cold start)")
    ap.add_argument("--warm-start-from", metavar="NAME", default=None,
                    help="start from another stored gait of the same model and cycle (e.g. a variant from the gait "
                         "it varies: human_walk_matched_lift from human_walk_matched)")
    ap.add_argument("--out", type=Path, default=GAITS_DIR, help="output folder (default: generated/gaits)")
    ap.add_argument("--max-iter", type=int, default=None, help="IPOPT iteration limit (default 3000)")
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    ap.add_argument("--ipopt-log", action="store_true", help="IPOPT's own iteration table instead of the progress bar")
    args = ap.parse_args(argv)
    if args.gait:
        configs = [CONFIGS[n] for n in args.gait]
    else:
        configs = [GAITS[a] for a in (["human", "dog"] if args.agent == "both" else [args.agent])]
    t0 = time.perf_counter()
    ok = []
    for cfg in configs:  # Assumption 2 against the other agent's default gait
        common = common_period(cfg if cfg.agent == "dog" else GAITS["dog"], cfg if cfg.agent == "human" else GAITS["human"])
        ok.append(run_gait(cfg, args, common))
    print(f"gaits: N^d = {common['N_dog']}, N^h = {common['N_human']} (common period {common['T']:.4g} s); "
          f"total {time.perf_counter() - t0:.1f} s")
    return 0 if all(ok) else 1


if __name__ == "__main__":
    sys.exit(main())
