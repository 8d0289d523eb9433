"""`make bench`: medians of the generated functions against baselines measured in the same run.

    python tests/bench.py [--quick] [--only codegen,dynamics,...] [--json out.json]

Sections: `dynamics` (generated vs Pinocchio from Python), `simulation` and `closed_loop` (one
agent), `cooperative` (the leashed pair), `qp_kernels` (the safety QP's compiled arithmetic against
its numpy twins), `safety` (the obstacles scenario: QP statistics and the per-tick split), `codegen` (clean build and no-change rerun, in a temporary folder), `codegen_real`
(the cost per published robot of tests/data/urdf and the growth of the build time with the number
of joints).  Nothing here asserts a time: the numbers are printed (and optionally saved) for people
to read.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO))

RESULTS: dict[str, dict] = {}


def median_us(fn, number: int = 2000, repeat: int = 15) -> float:
    fn()  # warm up
    times = timeit.repeat(fn, number=number, repeat=repeat)
    return statistics.median(times) / number * 1e6


def row(section: str, name: str, value: float, unit: str = "us", baseline: float | None = None,
        note: str = "") -> None:
    ratio = f"{value / baseline:6.2f}x" if baseline else "       "
    print(f"  {name:<52s} {value:10.3f} {unit:<4s} {ratio}  {note}")
    RESULTS.setdefault(section, {})[name] = {"value": value, "unit": unit,
                                             "ratio": (value / baseline) if baseline else None}


def bench_dynamics(quick: bool) -> None:
    import pinocchio as pin

    import generated
    from oracle import Oracle, random_state

    n_call = 500 if quick else 2000
    print("\n[dynamics] per-call median from Python (ratio = generated / Pinocchio)")
    for name in ("vision60", "human"):
        model = generated.load(name)
        ora = Oracle(REPO / model.info["urdf"], model.coordinates, model.info["frame_defs"])
        rng = np.random.default_rng(1)
        q, dq = random_state(model, rng)
        u = rng.uniform(-5, 5, model.m)
        F = np.zeros(3)
        qp, vp, up = ora.to_pin_q(q), ora.to_pin(dq), ora.to_pin(model.input_matrix() @ u)
        pm, pd = ora.model, ora.data
        t_crba = median_us(lambda: pin.crba(pm, pd, qp), n_call)
        t_nle = median_us(lambda: pin.nonLinearEffects(pm, pd, qp, vp), n_call)
        t_aba = median_us(lambda: pin.aba(pm, pd, qp, vp, up), n_call)
        print(f" {name} (n = {model.n})")
        row(name, "pinocchio crba", t_crba)
        row(name, "pinocchio nonLinearEffects", t_nle)
        row(name, "pinocchio crba + nonLinearEffects", t_crba + t_nle)
        row(name, "pinocchio aba (unconstrained forward dynamics)", t_aba)
        D, H = model.function("mass_matrix"), model.function("bias_forces")
        t_D = median_us(lambda: D(q), n_call)
        t_H = median_us(lambda: H(q, dq), n_call)
        row(name, "generated mass_matrix", t_D, baseline=t_crba)
        row(name, "generated bias_forces", t_H, baseline=t_nle)
        row(name, "generated mass_matrix + bias_forces", t_D + t_H, baseline=t_crba + t_nle)
        t_DH = median_us(lambda: model.mass_matrix_and_bias(q, dq), n_call)
        row(name, "generated mass_matrix_and_bias (D and H, one call)", t_DH, baseline=t_crba + t_nle,
            note="target <= 0.5x (issue 11)")
        fl = model.function("dynamics_flight")
        row(name, "generated dynamics_flight (vs aba)", median_us(lambda: fl(q, dq, u, F), n_call), baseline=t_aba)
        # constrained dynamics against Pinocchio's KKT forwardDynamics on the same contacts
        for cset, feet in model.contact_sets.items():
            if not feet:
                continue
            fn = model.function("dynamics_" + cset)
            t = median_us(lambda: fn(q, dq, u, F), n_call)
            J, a = ora.stacked([model.feet[f] for f in feet], q, dq)
            Jp = np.zeros_like(J)
            Jp[:, ora.perm] = J
            t_pin = median_us(lambda: pin.forwardDynamics(pm, pd, qp, vp, up, Jp, a, 0.0), n_call)
            row(name, f"generated dynamics_{cset} ({len(feet)} contacts)", t, baseline=t_pin,
                note="vs pin.forwardDynamics (KKT, J given)")
            raw = model.function("dynamics_" + cset, private=True)
            row(name, f"  same, raw eval() on private buffers", median_us(raw.eval, n_call))
            if len(feet) == len(model.feet):
                imp = model.function("impact_" + cset)
                t_imp = median_us(lambda: imp(q, dq), n_call)
                t_pimp = median_us(lambda: pin.impulseDynamics(pm, pd, qp, vp, Jp, 0.0, 0.0), n_call)
                row(name, f"generated impact_{cset}", t_imp, baseline=t_pimp, note="vs pin.impulseDynamics")
            if quick:
                break
        fj = model.function("frame_jacobians")
        row(name, f"generated frame_jacobians (all {len(model.frames)} frames)", median_us(lambda: fj(q), n_call))


def bench_codegen(quick: bool) -> None:
    print("\n[codegen] `python -m codegen` into a temporary folder (wall time)")
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "codegen", "--out", tmp]
        t0 = time.perf_counter()
        res = subprocess.run(cmd + ["--force"], capture_output=True, text=True, cwd=REPO)
        t_clean = time.perf_counter() - t0
        if res.returncode != 0:
            print(res.stderr)
            raise SystemExit("codegen failed")
        t0 = time.perf_counter()
        subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, check=True)
        t_rerun = time.perf_counter() - t0
        man = json.loads((Path(tmp) / "manifest.json").read_text())
    row("codegen", "make codegen from a clean tree (all models)", t_clean, "s", note="target <= 60 s on 2 cores")
    row("codegen", "make codegen, no change", t_rerun, "s", note="target <= 2 s")
    for name, info in man["models"].items():
        t = info["timings_s"]
        print(f"    {name}: symbolic {t['symbolic']:.1f} s, C emission {t['c_emission']:.1f} s, gcc {t['gcc']:.1f} s, "
              f"{sum(f['instructions'] for f in info['functions'].values())} SX instructions")


REAL_URDFS = (("ur5", "ur5.urdf", True), ("ur5_robotiq85", "ur5_robotiq85.urdf", True), ("allegro", "allegro.urdf", True),
              ("go1", "go1.urdf", False), ("anymal_c", "anymal_c.urdf", False), ("hyq", "hyq.urdf", False),
              ("g1", "g1.urdf", False))


def limbs_urdf(joints: int, limbs: int = 4) -> str:
    """A synthetic floating-base robot: `limbs` serial limbs of joints / limbs revolute joints
    (alternating axes), every link with a mass: the growth study's family."""
    inertial = ('<inertial><origin xyz="0 0 -0.1"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.002" '
                'ixy="0" ixz="0" iyz="0"/></inertial>')
    parts = [f'<robot name="limbs{joints}"><link name="base">{inertial}</link>']
    per = joints // limbs
    for leg in range(limbs):
        parent = "base"
        for k in range(per):
            name = f"l{leg}_{k}"
            axis = ("1 0 0", "0 1 0", "0 0 1")[k % 3]
            xyz = f"{0.2 * (leg - 1.5)} 0 0" if k == 0 else "0 0 -0.2"
            parts.append(f'<link name="{name}">{inertial}</link><joint name="{name}_j" type="revolute">'
                         f'<parent link="{parent}"/><child link="{name}"/><origin xyz="{xyz}"/><axis xyz="{axis}"/>'
                         f'<limit lower="-1" upper="1" effort="10" velocity="10"/></joint>')
            parent = name
    return "".join(parts) + "</robot>"


def _build_cost(spec, out: Path) -> dict:
    from codegen.library.emit import generate_model

    import contextlib
    import io

    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        generate_model(spec, out, force=True)
    wall = time.perf_counter() - t0
    info = json.loads((out / "manifest.json").read_text())["models"][spec.name]
    return {"n": info["n"], "frames": len(info["frames"]), "mimic": len(info.get("mimic") or {}),
            "instructions": info["cost"]["sx_instructions"], "c_mb": info["cost"]["c_bytes"] / 1e6,
            **info["timings_s"], "wall": wall}


def bench_codegen_real(quick: bool) -> None:
    """Codegen cost of the published URDFs (every link a frame, unconstrained dynamics) and its
    growth with the number of joints on a synthetic four-limb family."""
    from codegen.model.spec import RobotSpec

    data = REPO / "tests" / "data" / "urdf"
    print("\n[codegen_real] clean build per robot, in-process, 2 gcc jobs (wall time; every link a named frame)")
    print(f"  {'model':<16s} {'n':>3s} {'mimic':>5s} {'frames':>6s} {'SX instr.':>9s} {'C MB':>6s} "
          f"{'symbolic':>8s} {'C emit':>7s} {'gcc':>6s} {'total':>6s}")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for name, file, fixed in REAL_URDFS[:3] if quick else REAL_URDFS:
            c = _build_cost(RobotSpec(name=name, urdf=data / file, extra_sets=[()], fixed_base=fixed), out)
            print(f"  {name:<16s} {c['n']:3d} {c['mimic']:5d} {c['frames']:6d} {c['instructions']:9d} {c['c_mb']:6.2f} "
                  f"{c['symbolic']:7.1f}s {c['c_emission']:6.1f}s {c['gcc']:5.1f}s {c['wall']:5.1f}s")
            RESULTS.setdefault("codegen_real", {})[name] = c
        print("  growth: four serial limbs, n = 6 + joints")
        ns, ts, sx = [], [], []
        for joints in (8, 16, 32) if quick else (8, 16, 32, 48):
            (out / f"limbs{joints}.urdf").write_text(limbs_urdf(joints))
            c = _build_cost(RobotSpec(name=f"limbs{joints}", urdf=out / f"limbs{joints}.urdf", extra_sets=[()]), out)
            ns.append(c["n"])
            ts.append(c["wall"])
            sx.append(c["instructions"])
            RESULTS.setdefault("codegen_real", {})[f"limbs{joints}"] = c
            print(f"  limbs{joints:<11d} {c['n']:3d} {0:5d} {c['frames']:6d} {c['instructions']:9d} {c['c_mb']:6.2f} "
                  f"{c['symbolic']:7.1f}s {c['c_emission']:6.1f}s {c['gcc']:5.1f}s {c['wall']:5.1f}s")
        k = float(np.polyfit(np.log(ns), np.log(ts), 1)[0])
        ks = float(np.polyfit(np.log(ns), np.log(sx), 1)[0])
        row("codegen_real", "growth exponent of the build time, t ~ n^k", k, "", note=f"four limbs, n = {ns[0]}..{ns[-1]}")
        row("codegen_real", "growth exponent of the SX instructions", ks, "", note="gcc time grows faster than the code")


def static_inputs(model, q, feet):
    """Torques holding a standing pose in equilibrium: B u + J^T lam = G(q), min-norm."""
    J = np.vstack([model.frame_jacobian(model.feet[f], q) for f in feet])
    A = np.hstack([model.input_matrix(), J.T])
    sol = np.linalg.lstsq(A, model.gravity_forces(q), rcond=None)[0]
    return sol[:model.m]


def bench_simulation(quick: bool) -> None:
    from runtime.controllers import PerAgent
    from runtime.hybrid import graph_from_sequence
    from runtime.plant import Plant, load_model
    from runtime.scenario import natural_stand
    from runtime.simulator import SimOptions, Simulator

    print("\n[simulation] dog (4 feet) + human (2 feet) standing, fixed inputs, no controller work")
    dog, human = load_model("vision60"), load_model("human")
    qd, qh = natural_stand(dog, 0.45), natural_stand(human, None)
    ud = static_inputs(dog, qd, list(dog.feet))
    uh = static_inputs(human, qh, list(human.feet))
    plants = {"dog": Plant("dog", dog, graph_from_sequence("dog", [list(dog.feet)], list(dog.feet), cycle=False)),
              "human": Plant("human", human, graph_from_sequence("human", [list(human.feet)], list(human.feet),
                                                                 cycle=False))}
    ctrl = PerAgent({"dog": lambda d, x, F: ud, "human": lambda d, x, F: uh})
    for n, p in plants.items():
        st = p._step[p.graph.domains[p.graph.vertices[0]].contact_set]
        row("simulation", f"compiled RK4 step ({n}, {p.graph.vertices[0]}), raw eval()", median_us(st.eval, 500))
    duration = 0.5 if quick else 1.0
    per_tick = []
    for _ in range(3 if quick else 7):
        sim = Simulator(plants, ctrl, SimOptions(progress=False))
        init = {"dog": sim.initial_state("dog", plants["dog"].graph.vertices[0], np.concatenate([qd, np.zeros(18)])),
                "human": sim.initial_state("human", plants["human"].graph.vertices[0],
                                           np.concatenate([qh, np.zeros(12)]))}
        log = sim.run(init, duration)
        assert log.status == "ok", log.reason
        per_tick.append(log.wall_time / (len(log.t) - 1) * 1e6)
    t_tick = statistics.median(per_tick)
    row("simulation", "one 1 ms control tick, dog + human, from Python", t_tick, note="target <= 30 us")
    row("simulation", "real-time factor (simulated s per wall s)", 1e3 / t_tick, "x", note="baseline: real time = 1x")


def _timed_run(name: str, duration: float, fast: bool, mutate=None, profile: bool = False):
    """One run of a scenario on the fast or the reference path: (built, log, us per tick)."""
    from runtime.scenario import build, load_scenario

    sc = load_scenario(name)
    if mutate:
        mutate(sc)
    sc.options = {**sc.options, "fast": fast}
    b = build(sc)
    b.simulator.opt.progress = False
    if profile:
        b.simulator.profile = {}
        if b.safety is not None:
            b.safety.profile = b.simulator.profile if fast else {}  # one dict: the split adds up
    c0 = time.process_time()
    log = b.simulator.run(b.initial, duration)
    b.cpu_us = (time.process_time() - c0) / max(len(log.t) - 1, 1) * 1e6  # CPU time per tick (less sensitive to
    return b, log, log.wall_time / max(len(log.t) - 1, 1) * 1e6          # other users of the machine)


def _compare(section: str, label: str, name: str, duration: float, repeats: int, mutate=None) -> dict:
    """Reference and fast path of one scenario in the same run (interleaved, medians); the same
    results are checked by tests/test_fast_path.py."""
    ref, fast, cref, cfast = [], [], [], []
    for _ in range(repeats):
        b, log, t = _timed_run(name, duration, False, mutate)
        ref.append(t)
        cref.append(b.cpu_us)
        b, log, t = _timed_run(name, duration, True, mutate)
        fast.append(t)
        cfast.append(b.cpu_us)
    tr, tf = statistics.median(ref), statistics.median(fast)
    note = f"{log.status}, {duration:g} s simulated, {len(log.events)} events, median of {repeats}"
    row(section, f"{label}: one tick, reference path", tr, note=note)
    row(section, f"{label}: one tick, fast path", tf, baseline=tr, note="ratio = fast / reference")
    row(section, f"{label}: CPU time per tick, reference / fast", statistics.median(cref),
        note=f"fast path {statistics.median(cfast):.1f} us")
    row(section, f"{label}: CPU time per tick, fast path", statistics.median(cfast), baseline=statistics.median(cref),
        note="less sensitive to the machine's other users than the wall time")
    row(section, f"{label}: real-time factor, reference path", 1e3 / tr, "x")
    row(section, f"{label}: real-time factor, fast path", 1e3 / tf, "x")
    return {"reference_us": tr, "fast_us": tf, "built": b, "log": log}


def bench_closed_loop(quick: bool) -> None:
    print("\n[closed loop] HZD controller + dynamics, per 1 ms tick from Python (scenarios dog, human)")
    for name in ("dog", "human"):
        r = _compare("closed_loop", name, name, 0.5 if quick else 2.0, 2 if quick else 5)
        c = next(iter(r["built"].controllers.values()))
        dom = next(iter(c.params))
        row("closed_loop", f"{name}: compiled control_{c.params[dom].contact_set}, raw eval()", median_us(c._fn[dom].eval, 500))
        p = r["built"].plants[name]
        st = p._step[c.params[dom].contact_set]
        row("closed_loop", f"{name}: compiled step_{c.params[dom].contact_set} (RK4), raw eval()", median_us(st.eval, 500))
    row("closed_loop", "dog: target", 60.0, "x", note="issue 11: the dog-only closed loop >= 60x real time")


def bench_cooperative(quick: bool) -> None:
    print("\n[cooperative] the leashed pair per 1 ms tick from Python (both HZD controllers, leash, dynamics)")
    dur = 1.5 if quick else 6.0

    def no_safety(sc):
        sc.safety = None

    _compare("cooperative", "leashed, leash baseline only (no QP)", "leashed", dur, 1 if quick else 3, no_safety)
    _compare("cooperative", "scenario leashed (contact-feasibility QP)", "leashed", dur, 1 if quick else 3)


def bench_safety(quick: bool) -> None:
    print("\n[safety] scenario obstacles (dog + human + leash + heading layer + 11-obstacle QP at 1 kHz)")
    dur = 8.0 if quick else 25.0
    per = {}
    for fast in (False, True):
        b, log, t = _timed_run("obstacles", dur, fast, profile=True)
        per[fast] = (b, log, t)
    (br, lr, tr), (bf, lf, tf) = per[False], per[True]
    n = len(lf.t) - 1
    # the end-to-end time of the fast path from a run without the per-part timers (they cost ~4 us per
    # tick there); the split below is the timed run's
    tf_timed = tf
    bu, lu, tf = _timed_run("obstacles", dur, True)
    row("safety", "one tick, fast path, with the per-part timers of the split", tf_timed,
        note=f"CPU {bf.cpu_us:.1f} us")
    bf.cpu_us_timed, bf.cpu_us = bf.cpu_us, bu.cpu_us
    row("safety", "one tick, end to end, reference path", tr, note=f"{lr.status}, {dur:g} s of the scenario simulated")
    row("safety", "one tick, end to end, fast path", tf, baseline=tr,
        note=f"{lu.status}; ratio = fast / reference; a run without the per-part timers")
    row("safety", "real-time factor, reference path", 1e3 / tr, "x")
    row("safety", "real-time factor, fast path", 1e3 / tf, "x", note="issue 11: >= 25x (stretch 50x)")
    row("safety", "CPU time per tick, reference / fast", br.cpu_us, note=f"fast path {bf.cpu_us:.1f} us")
    row("safety", "CPU time per tick, fast path", bf.cpu_us, baseline=br.cpu_us)
    same = bool(np.array_equal(lr.agents["dog"].x, lf.agents["dog"].x) and np.array_equal(lr.F, lf.F)
                and [e["time"] for e in lr.events] == [e["time"] for e in lf.events])
    print(f"  the two runs' states, leash forces and events are {'identical' if same else 'DIFFERENT'}")
    # reference per-tick split (its profile: controllers, rows, qp; the rest is the simulator)
    prof = dict(br.safety.profile)
    calls = max(prof.pop("calls", 1), 1)
    print("  per-tick split, reference path (us per tick):")
    for k, v in prof.items():
        row("safety", f"  reference: {k}", 1e6 * v / n)
    row("safety", "  reference: simulator (RK4 steps, events, logging)", tr - 1e6 * sum(prof.values()) / n)
    # fast per-tick split: controller / QP parts (SafetyQP.profile) and simulator parts (Simulator.profile)
    print("  per-tick split, fast path (us per tick; every part from the same run):")
    parts = {k: v for k, v in bf.simulator.profile.items() if not k.startswith("_") and k != "calls"}
    for k, v in sorted(parts.items(), key=lambda kv: kv[0]):
        row("safety", f"  fast: {k}", 1e6 * v / n)
    row("safety", "  fast: simulator: sampling, logging, loop (the rest)", tf_timed - 1e6 * sum(parts.values()) / n)
    same_u = bool(np.array_equal(lu.agents["dog"].x, lf.agents["dog"].x) and np.array_equal(lu.F, lf.F))
    print(f"  the timed and the untimed fast runs are {'identical' if same_u else 'DIFFERENT'}")
    s = bf.safety.summary()
    sr = br.safety.summary()
    row("safety", "share of ticks solved exactly by the shortcut", 100 * s["shortcut_share"], "%")
    row("safety", "  of which decided by the exact shortcut test (rows not built)",
        100 * bf.safety._fast_tick.cheap / max(s["ticks"], 1), "%")
    row("safety", "active ticks solved from the previous active set (no PIQP)",
        100 * s["warm_started"] / max(s["ticks_with_active_row"], 1), "%")
    row("safety", "  of which from the set of the dog domain's last entry (after a domain change)",
        100 * s["entry_started"] / max(s["ticks_with_active_row"], 1), "%")
    row("safety", "PIQP solves, fast path", s["solves"], "", note=f"reference path: {sr['solves']}")
    hk = bf.safety._fast_tick._hk
    if hk is not None:
        row("safety", "heading layer ticks decided in C (runtime/heading_fast.py)",
            100 * (1 - hk.fallbacks / max(s["ticks"], 1)), "%", note=f"{hk.fallbacks} left to the Python layer")
    elif bf.safety.heading is not None:
        print("  heading layer: the Python layer (runtime/heading_fast.py: this machine's numpy gives other bits "
              "than the C for its trigonometry or products)")
    row("safety", "PIQP solve median (reference path)", sr["solve_time_median_us"],
        note=f"p99 {sr['solve_time_p99_us']:.0f} us, iterations median {sr['iterations_median']:g}")


def bench_qp_kernels(quick: bool) -> None:
    """The safety QP's arithmetic per active tick: the compiled kernels (the fast path) against their
    numpy twins (the reference path; the same bits) on the QPs of an obstacle encounter."""
    from runtime import qp_cost, qp_exact, qp_kernels
    from test_qp_kernels import encounter_costs

    print("\n[qp_kernels] the safety QP's cost, rows and exact optimum per active tick (ratio = compiled / numpy twin)")
    costs, qps = encounter_costs(1.0 if quick else 1.5)
    A, W, eps, G1E, g0, Fb, w2 = costs[len(costs) // 2]
    kern = qp_kernels.Cost(A.shape[1], G1E.shape[1], eps, False, w2)
    n = 200 if quick else 1000
    tn = median_us(lambda: qp_cost.cost(A, W, eps, False, G1E, g0, Fb, w2), n, 7)
    row("qp_kernels", "cost P, c: numpy twin (reference path)", tn)
    row("qp_kernels", "cost P, c: compiled (fast path)", median_us(lambda: kern(A, W, G1E, g0, Fb), n, 7), baseline=tn)
    P, c, G, h, xl, xu, zp = qps[len(qps) // 2]
    rows = qp_exact.Rows(G, h, xl, xu)
    cache = {G.shape[0]: rows}
    tn = median_us(lambda: rows.load(G, h), n, 7)
    row("qp_kernels", f"rows ({G.shape[0]} of G + bounds): numpy twin", tn)
    row("qp_kernels", "rows: compiled", median_us(lambda: qp_kernels.load_rows(cache, G, h, xl, xu), n, 7), baseline=tn)
    W = qp_exact.solve(P, c, rows, None, zp)[1]
    solve_c = qp_kernels.ExactSolve()
    tn = median_us(lambda: qp_exact.from_working_set(P, c, rows, W, max_iter=8), max(n // 10, 20), 7)
    row("qp_kernels", f"exact optimum from its active set ({len(W)} rows): numpy twin", tn)
    row("qp_kernels", "exact optimum from its active set: compiled",
        median_us(lambda: solve_c(P, c, rows, W, max_iter=8), n, 7), baseline=tn)


def summary() -> None:
    """The real-time factors of issue 11's three loops, reference path against fast path (this run)."""
    rows = [("dog", "closed_loop", "dog: ", "60x"),
            ("leashed (contact QP)", "cooperative", "scenario leashed (contact-feasibility QP): ", ""),
            ("obstacles", "safety", "", "25x (issue 10: 10x)")]
    out = []
    for lbl, sec, pre, tgt in rows:
        r = RESULTS.get(sec, {})
        if pre + "real-time factor, fast path" in r:
            out.append((lbl, r[pre + "real-time factor, reference path"]["value"], r[pre + "real-time factor, fast path"]["value"],
                        1e3 / r[pre + "CPU time per tick, reference / fast"]["value"],
                        1e3 / r[pre + "CPU time per tick, fast path"]["value"], tgt))
    if not out:
        return
    import os

    print(f"\n[summary] real-time factors (simulated s per wall s; by CPU time in brackets), load average "
          f"{os.getloadavg()[0]:.2f} at the end")
    for lbl, ref, fast, cref, cfast, tgt in out:
        print(f"  {lbl:<22s} reference {ref:5.1f}x ({cref:5.1f}x)   fast {fast:5.1f}x ({cfast:5.1f}x)   "
              f"fast / reference {fast / ref:5.2f} ({cfast / cref:5.2f})" + (f"   target {tgt}" if tgt else ""))


SECTIONS = {"dynamics": bench_dynamics, "simulation": bench_simulation, "closed_loop": bench_closed_loop,
            "cooperative": bench_cooperative, "qp_kernels": bench_qp_kernels, "safety": bench_safety, "codegen": bench_codegen,
            "codegen_real": bench_codegen_real}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, fewer cases")
    ap.add_argument("--only", default="", help="comma-separated sections: " + ", ".join(SECTIONS))
    ap.add_argument("--json", type=Path, help="also write the numbers to this JSON file")
    args = ap.parse_args()
    chosen = [s for s in args.only.split(",") if s] or list(SECTIONS)
    for s in chosen:
        if s not in SECTIONS:
            ap.error(f"unknown section '{s}'; sections: {', '.join(SECTIONS)}")
    import platform

    print(f"guidedog bench — {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"numpy {np.__version__}")
    for s in chosen:
        SECTIONS[s](args.quick)
    summary()
    if args.json:
        args.json.write_text(json.dumps(RESULTS, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
