"""The fast path changes no result (issue 11).

* codegen/model/cse.py: the exact common-subexpression elimination returns the same bits as the
  function it rewrites (CasADi's own `cse` option does not: its on-the-fly simplifications fire
  once nodes are merged);
* codegen/library/fused.py: every fused function returns its parts' outputs bit for bit;
* runtime/qp_exact.py: the exact QP optimum is the same point whichever way its active set is
  found (PIQP's point, the previous tick's set, the dual active-set method), satisfies the KKT
  conditions, and PIQP's point is off it;
* the simulator and the safety QP on the fast path (SimOptions(fast=True), the default) against
  the reference path (fast=False): the same states, inputs, leash forces, contact forces, logged
  channels (QP status, active rows, distances, psi_ref, ...) and events, to 1e-9 (measured: 0).
No wall-clock assertion anywhere.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from codegen.model.cse import exact_cse
from runtime import qp_exact
from runtime.safety import SafetyParams
from runtime.scenario import build, load_scenario

TOL = 1e-9  # the equivalence tolerance (the paths agree bitwise; measured difference 0)


# ---------------------------------------------------------------------------------- codegen
def test_exact_cse_returns_the_same_bits_and_fewer_instructions(rng):
    x = ca.SX.sym("x", 3)
    a = x[0] * x[1]
    b = x[1] * x[0]  # the same product, operands swapped: merged
    e1 = (a / x[1]) + ca.sin(a) * b  # once a and b are one node, CasADi would rewrite (x0 x1) / x1 -> x0
    e2 = (x[0] + x[2]) * (x[2] + x[0]) - b * 0.3 + ca.sqrt(ca.fabs(a - b + x[2]))
    f = ca.Function("f", [x], [ca.vertcat(e1, e2), a - b])
    g = exact_cse(f)
    assert g.n_instructions() < f.n_instructions()
    for _ in range(200):
        v = rng.normal(size=3) * 10.0 ** rng.uniform(-3, 3, 3)
        for o, p in zip(f(v), g(v)):
            assert np.array_equal(np.array(o), np.array(p))


def _fill(fn, rng, names_zero=()):
    for k, nm in enumerate(fn.input_names):
        fn.inputs[k][...] = 0.0 if nm in names_zero else rng.uniform(-0.5, 0.5, fn.inputs[k].shape)


@pytest.mark.parametrize("which", ["vision60", "human"])
def test_fused_functions_equal_their_parts(which, dog, human, rng):
    import generated

    model = {"vision60": dog, "human": human}[which]
    sets = [nm[len("terms_"):] for nm in model.functions if nm.startswith("terms_")]
    assert sets
    lp = model.function("leash_point", private=True)
    for cs in sets:
        t = model.function("terms_" + cs, private=True)
        c = model.function("control_" + cs, private=True)
        a = model.function("affine_" + cs, private=True)
        for trial in range(6):
            _fill(t, rng, ("u0", "U1") if trial % 3 == 0 else ())
            t.inputs[t.input_names.index("closed")][...] = float(trial % 2)
            for k, nm in enumerate(c.input_names):
                c.inputs[k][...] = t.inputs[t.input_names.index(nm)]
            t.eval()
            c.eval()
            closed = t.inputs[t.input_names.index("closed")][0]
            g0, g1 = c.outputs[c.output_names.index("Gamma0")], c.outputs[c.output_names.index("Gamma1")]
            a.inputs[0][...], a.inputs[1][...] = t.inputs[0], t.inputs[1]
            a.inputs[2][...] = closed * g0 + t.inputs[t.input_names.index("u0")]
            a.inputs[3][...] = closed * g1 + t.inputs[t.input_names.index("U1")]
            a.eval()
            lp.inputs[0][...], lp.inputs[1][...] = t.inputs[0], t.inputs[1]
            lp.eval()
            parts = list(zip(c.output_names, c.outputs)) + list(zip(a.output_names, a.outputs)) + \
                [("leash_p", lp.outputs[0]), ("leash_v", lp.outputs[1])]
            for nm, v in parts:
                assert np.array_equal(v, t.outputs[t.output_names.index(nm)]), (cs, nm)
            # outputs_<set>: control_<set>'s tau, dtau, y, dy, the same bits
            o = model.function("outputs_" + cs, private=True)
            assert o.input_names == c.input_names and o.output_names == ["tau", "dtau", "y", "dy"]
            for k in range(len(o.inputs)):
                o.inputs[k][...] = c.inputs[k]
            o.eval()
            for nm, v in zip(o.output_names, o.outputs):
                assert np.array_equal(v, c.outputs[c.output_names.index(nm)]), (cs, nm)
    # theta_<set>: the step's stats[6] (its end state's phase), here at h = 0, and along a real step
    for cs in model.contact_sets:
        if "theta_" + cs not in model.functions:
            assert not model.info["contact_sets"][cs]  # flight: theta = 0, no function
            continue
        th, st = model.function("theta_" + cs, private=True), model.function("step_" + cs, private=True)
        for h in (0.0, 1e-3):
            _fill(st, rng)
            st.inputs[st.input_names.index("h")][...] = h
            st.eval()
            th.inputs[0][...] = st.outputs[0][:model.n]
            th.eval()
            assert th.outputs[0][0] == st.outputs[st.output_names.index("stats")][6], (cs, h)
    # ecbf_block: one obstacle per column, rows obstacle-major; dist as runtime/safety.py computes it
    e, eb = model.function("ecbf_rows", private=True), model.function("ecbf_block", private=True)
    B = eb.input_shapes[eb.input_names.index("obstacles")][1]
    P = len(model.info["critical_points"])
    for _ in range(10):
        _fill(eb, rng)
        ix = {nm: i for i, nm in enumerate(eb.input_names)}
        eb.inputs[ix["obstacles"]][2] = np.abs(eb.inputs[ix["obstacles"]][2])
        eb.inputs[ix["params"]][...] = (0.25, 3.0, 4.0)
        eb.eval()
        for k in range(4):
            e.inputs[k][...] = eb.inputs[k]
        e.inputs[5][...] = eb.inputs[ix["params"]]
        for j in range(B):
            ob = eb.inputs[ix["obstacles"]][:, j]
            e.inputs[4][...] = ob
            e.eval()
            assert np.array_equal(e.outputs[0], eb.outputs[0][:, j]) and np.array_equal(e.outputs[1], eb.outputs[1][:, j])
            assert np.array_equal(e.outputs[2], eb.outputs[2][j * P:(j + 1) * P])
            assert np.array_equal(e.outputs[3], eb.outputs[3][j * P:(j + 1) * P])
            cR2 = eb.inputs[ix["cR2"]][j]
            assert np.array_equal(np.sqrt(np.maximum(e.outputs[0] + cR2, 0.0)) - ob[2], eb.outputs[4][:, j])
        # ecbf_distance_block (an agent without QP rows): the same h and dist from the same inputs
        ed = model.function("ecbf_distance_block", private=True)
        assert ed.input_names == eb.input_names and ed.output_names == ["h", "dist"]
        for k in range(len(ed.inputs)):
            ed.inputs[k][...] = eb.inputs[k]
        ed.eval()
        assert np.array_equal(ed.outputs[0], eb.outputs[0]) and np.array_equal(ed.outputs[1], eb.outputs[4])
    # dynamics_terms and the API call on it
    dt = model.function("dynamics_terms")
    for _ in range(10):
        q, dq = rng.normal(size=model.n), rng.normal(size=model.n)
        D, H = dt(q, dq)
        assert np.array_equal(D, model.mass_matrix(q)) and np.array_equal(H, model.bias_forces(q, dq))
        D2, H2 = model.mass_matrix_and_bias(q, dq)
        assert np.array_equal(D2, D) and np.array_equal(H2, H)
    with pytest.raises(ValueError, match="input 'q' must have shape"):
        model.mass_matrix_and_bias(np.zeros(3), np.zeros(model.n))
    # leash_terms = leash_coordinates then leash_baseline
    L = generated.load_library("leash")
    lt, geo, base = (L.function(n, private=True) for n in ("leash_terms", "leash_coordinates", "leash_baseline"))
    for _ in range(20):
        _fill(lt, rng)
        lt.inputs[5][...] = rng.uniform(0, 100, 4)
        lt.inputs[6][...] = (1.25, 1.75, 0.02)
        lt.inputs[7][...] = 20.0
        for k in range(5):
            geo.inputs[k][...] = lt.inputs[k]
        for k in range(3):
            base.inputs[2 + k][...] = lt.inputs[5 + k]
        lt.eval()
        geo.eval()
        base.inputs[0][...], base.inputs[1][...] = geo.outputs
        base.eval()
        for x, y in zip(list(geo.outputs) + list(base.outputs), lt.outputs):
            assert np.array_equal(x, y)


def test_contact_check_margin_proves_the_rows(dog, rng):
    """worst > 0 of contact_check implies every contact row of the reference's G z - h holds."""
    from runtime.safety_fast import contact_rows

    cs = "FL_FR_HL_HR"
    a = dog.function("affine_" + cs)
    chk = dog.function("contact_check_" + cs, private=True)
    mu, f_min, m = 0.58 / np.sqrt(2.0), 1.0, dog.m
    seen = {True: 0, False: 0}
    for _ in range(200):
        q, dq = rng.normal(size=dog.n) * 0.3, rng.normal(size=dog.n)
        lam0, Lam, *_ = a(q, dq, np.zeros(m), np.zeros((m, 3)))
        lam0 = lam0 + rng.uniform(50, 150, lam0.size) * np.tile([0.0, 0.0, 1.0], lam0.size // 3)
        E = np.asfortranarray(rng.normal(size=(3, 2)))
        zb = np.concatenate([rng.normal(size=m) * rng.uniform(0.1, 5), rng.normal(size=2) * 5])
        for k, v in enumerate((lam0, Lam, zb[:m], E, zb[m:], (mu, f_min, 1e-12))):
            chk.inputs[k][...] = v
        chk.eval()
        Lz = np.hstack([Lam[:, :m], Lam[:, m:] @ E])
        k3 = lam0.size // 3
        G, h = np.zeros((5 * k3, m + 2)), np.zeros(5 * k3)
        contact_rows(mu, f_min, lam0, Lz, G, h, np.zeros((k3, m + 2)))
        ok = chk.outputs[0][0] > 0
        seen[bool(ok)] += 1
        if ok:
            assert np.all(G @ zb - h >= 0.0)
    assert seen[True] and seen[False]


# ---------------------------------------------------------------------------------- exact QP
def _captured_qps(duration: float = 2.0):
    """(P, c, G, h, x_l, x_u, PIQP's point) of the active ticks of an obstacle encounter (reference path)."""
    sc = load_scenario("obstacles")
    sc.safety.obstacles = [[1.6, 0.38], [2.6, -0.38]]
    sc.options = {**sc.options, "fast": False}
    b = build(sc)
    qp = b.safety
    out = []
    orig = qp._piqp

    def spy(P, c, G, h_l, x_l=None, x_u=None):
        z, ok = orig(P, c, G, h_l, x_l, x_u)
        if x_l is None and ok:
            out.append((P.copy(), c.copy(), G.copy(), h_l.copy(), qp.x_l, qp.x_u, z.copy()))
        return z, ok

    qp._piqp = spy
    b.simulator.opt.progress = False
    b.simulator.run(b.initial, duration)
    return out


@pytest.fixture(scope="module")
def qps():
    return _captured_qps()


def test_exact_optimum_is_the_same_whichever_way_it_is_found(qps):
    assert len(qps) > 50
    cache = {}
    prev, off = None, []
    for P, c, G, h, xl, xu, zp in qps:
        rows = qp_exact.rows_for(cache, G, h, xl, xu)
        a = qp_exact.solve(P, c, rows, None, zp)  # from PIQP's point (the reference path)
        W = qp_exact.dual_active_set(P, c, rows)  # from the unconstrained minimum
        b = qp_exact.from_working_set(P, c, rows, W, max_iter=8)
        assert a is not None and b is not None
        assert np.array_equal(a[0], b[0]) and a[1] == b[1]
        if prev is not None and prev[0] == G.shape:  # from the previous QP's active set (the fast path)
            w = qp_exact.solve(P, c, rows, prev[1])
            assert np.array_equal(w[0], a[0])
        prev = (G.shape, a[1])
        # KKT: stationarity with y >= 0 on the active rows, every row feasible
        z = a[0]
        A = rows.A[a[1]]
        y = np.linalg.lstsq(A.T, P @ z + c, rcond=None)[0] if a[1] else np.zeros(0)
        g = P @ z + c
        noise = (np.abs(P) @ np.abs(z) + np.abs(c)).max()  # P z + c is rounded at this scale (cond P ~ 1e10)
        assert np.linalg.norm(g - A.T @ y) <= 1e-12 * noise
        assert np.all(y >= -1e-7 * max(1.0, np.abs(y).max() if y.size else 1.0))
        assert np.all(rows.slack(z) >= -1e-8 * rows.scale * (1.0 + np.abs(z).max()))
        cost = lambda x: 0.5 * x @ P @ x + c @ x  # noqa: E731
        assert cost(z) <= cost(zp) + 1e-9 * abs(cost(zp))
        off.append(np.abs(zp - z).max())
    assert max(off) > 1e-6  # PIQP stops off the optimum (README: measured up to 17 N m)


def test_infeasible_qp_has_no_exact_optimum():
    nz = 3
    P, c = np.eye(nz), np.zeros(nz)
    G = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    h = np.array([1.0, 1.0])  # z0 >= 1 and z0 <= -1
    rows = qp_exact.Rows(G, h, np.full(nz, -5.0), np.full(nz, 5.0))
    assert qp_exact.solve(P, c, rows, None) is None
    assert qp_exact.solve(P, c, rows, [0]) is None


# ---------------------------------------------------------------------------------- closed loop
def _run(name: str, duration: float, fast: bool, mutate=None):
    sc = load_scenario(name)
    if mutate is not None:
        mutate(sc)
    sc.options = {**sc.options, "fast": fast}
    b = build(sc)
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, duration)
    return b, log


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape:
        return False
    fa, fb = np.isfinite(a), np.isfinite(b)
    return bool(np.array_equal(fa, fb) and np.array_equal(a[~fa], b[~fb], equal_nan=True)
                and (not fa.any() or np.max(np.abs(a[fa] - b[fb])) <= TOL))


def _assert_equivalent(ref, fast) -> None:
    (bf, lf), (br, lr) = fast, ref
    assert lr.status == lf.status and lr.reason == lf.reason
    assert _same(lr.t, lf.t) and _same(lr.F, lf.F)
    for n, ar in lr.agents.items():
        af = lf.agents[n]
        assert np.array_equal(ar.domain, af.domain), n
        for k in ("x", "u", "lam", "drift"):
            assert _same(getattr(ar, k), getattr(af, k)), (n, k)
    assert sorted(lr.channels) == sorted(lf.channels)
    for c in lr.channels:
        assert _same(lr.channels[c], lf.channels[c]), c
    assert [(e["time"], e["agent"], e["edge"], e["complex_edge"]) for e in lr.events] == \
        [(e["time"], e["agent"], e["edge"], e["complex_edge"]) for e in lf.events]
    for er, ef in zip(lr.events, lf.events):
        assert _same(np.array(er["x_plus"]), np.array(ef["x_plus"]))
    assert lr.diagnostics == lf.diagnostics
    if br.safety is not None:
        sr, sf = br.safety.summary(), bf.safety.summary()
        for k in ("ticks", "ticks_with_active_row", "shortcut_share", "infeasible", "fallback", "slack_used", "rows_max",
                  "inexact"):
            assert sr[k] == sf[k], k
        assert br.safety.closest == bf.safety.closest
        hr, hf = br.safety.heading, bf.safety.heading
        if hr is not None:
            assert (hr.psi, hr.omega, hr.conflicts) == (hf.psi, hf.omega, hf.conflicts)
    for n, c in br.controllers.items():
        assert (c.stats.saturated_ticks, c.stats.saturated_joints) == \
            (bf.controllers[n].stats.saturated_ticks, bf.controllers[n].stats.saturated_joints)
        assert (c.stats.corrections, c.stats.correction_skipped, c.stats.correction_max) == \
            (bf.controllers[n].stats.corrections, bf.controllers[n].stats.correction_skipped,
             bf.controllers[n].stats.correction_max)


def _near_obstacles(sc):
    """The obstacles scenario with its field moved close to the start (an encounter within 3 s)."""
    sc.safety.obstacles = [[1.6, 0.38], [2.6, -0.38], [3.4, 0.45, 0.05], [5.0, 0.0, 0.1, -0.2, 0.05]]


def _near_obstacles_person_rows(sc):
    _near_obstacles(sc)
    sc.safety.human_rows = True


def _near_obstacles_piqp(sc):
    _near_obstacles(sc)
    sc.safety.exact = False


def _crossing_soon(sc):
    """A pedestrian on a waypoint path (runtime/obstacles.py) meeting the dog within 3 s: the
    moving obstacle's rows and the heading layer in its relative-velocity frame (issue 13)."""
    from runtime.obstacles import MovingObstacle

    sc.safety.obstacles = [[1.6, 0.38]]
    sc.safety.moving = [MovingObstacle([[0.0, 3.2, -2.9], [5.0, 3.2, 3.1]], 0.25, 0.5)]


def _route_turn(sc):
    """A route with a 45 deg corner of radius 20 m from x = 0.7 m (runtime/route.py)."""
    _near_obstacles(sc)
    sc.safety.heading.route = [[0.0, 0.0], [9.0, 0.0], [29.0, 20.0]]
    sc.safety.heading.turn_radius = 20.0


def _near_obstacles_follow(sc):
    """The person stepping into the harness's pull (runtime/follow.py: a wrapper around the QP)."""
    _near_obstacles(sc)
    sc.leash.follow_gain = 0.002


def _near_obstacles_plan(sc):
    """The heading layer along a path planned through fixed near obstacles ([safety.heading] plan)."""
    sc.safety.obstacles = [[1.6, 0.38], [2.6, -0.38], [3.4, 0.45, 0.05]]
    sc.safety.heading.plan = True


def _dog_with_qp(sc):
    sc.safety = SafetyParams(obstacles=[[1.5, 0.36], [2.6, -0.3, 0.05]])


@pytest.mark.parametrize("name, duration, mutate", [
    ("dog", 1.5, None),
    ("unleashed", 1.0, None),
    ("leashed", 2.5, None),
    ("obstacles", 3.0, _near_obstacles),
    ("obstacles", 2.0, _near_obstacles_person_rows),
    ("obstacles", 1.5, _near_obstacles_piqp),
    ("dog", 2.0, _dog_with_qp),
    ("obstacles", 3.0, _crossing_soon),
    ("obstacles", 2.0, _route_turn),
    ("obstacles", 2.0, _near_obstacles_follow),
    ("obstacles", 2.0, _near_obstacles_plan),
])
def test_fast_path_equals_reference_path(name, duration, mutate):
    ref = _run(name, duration, False, mutate)
    fast = _run(name, duration, True, mutate)
    _assert_equivalent(ref, fast)
    log = fast[1]
    assert len(log.events) > 0
    if fast[0].safety is not None:
        assert fast[0].safety.fast and not ref[0].safety.fast  # each path was the one asked for
    _assert_compiled_parts_ran(name, fast[0], mutate)
    if fast[0].safety is not None and mutate is not None:
        assert fast[0].safety.summary()["ticks_with_active_row"] > 0  # the QP acted in the window


def _assert_compiled_parts_ran(name: str, b, mutate) -> None:
    """The fast path's compiled parts were the ones that ran (not their Python fallbacks): the
    simulator's one call per tick and its log rows, PerAgent's HZD ticks, the safety tick's terms
    call and the fixed-obstacle heading layer in C."""
    from runtime import qp_kernels
    from runtime.heading_fast import rows_order
    from runtime.sim_fast import FastLoop

    assert FastLoop(b.simulator).fused
    assert b.simulator.fast_loop._lg is not None  # the log's rows written by the compiled gd_log_row
    ctrl = b.simulator.controller
    while not hasattr(ctrl, "_table") and hasattr(ctrl, "inner"):  # wrappers (runtime/mass_estimate.py)
        ctrl = ctrl.inner
    if b.safety is None:
        assert ctrl.fast and set(ctrl._table) == {n for n, c in b.controllers.items()}
        return
    ft = b.safety._fast_tick
    if b.safety.human is not None and b.safety.leash is not None:
        assert (ft._fused is not None) == qp_kernels.products_match(b.safety.m, b.safety.human.m,
                                                                   b.safety.human.hzd.limit)
    if b.safety.heading is not None and not b.safety._track_heading:
        assert (ft._hk is not None) == (rows_order(len(b.safety.obstacles), b.safety.heading.ob) is not None)
        if ft._hk is not None:  # the dog's yaw rows written by gd_shift_row (one row per domain in these gaits)
            assert set(ft._yaw) == set(b.safety.dog.hzd._yaw_rows)


def test_yaw_row_in_c_equals_shift_rows(rng):
    """gd_shift_row (the fast safety tick's heading reference) writes the bits of
    HZDController.shift_rows, with and without a post-impact correction of the domain's outputs."""
    from runtime import qp_kernels
    from runtime.safety_fast import _yaw_rows

    b = build(load_scenario("obstacles"))
    h = b.safety.dog.hzd
    yaw = _yaw_rows(h)
    assert yaw
    fn = qp_kernels.library().gd_shift_row
    for dom, (_, addr, ent) in yaw.items():
        buf, a0, shift, corr = ent
        for corrected in (False, True):
            corr[...] = rng.normal(scale=0.1, size=corr.shape) if corrected else 0.0
            (h._corrected.add if corrected else h._corrected.discard)(dom)
            for value in (0.3, -1.2345678901234567, 1e-17):
                h.shift_rows(dom, h._yaw_rows[dom], value)
                want_buf, want_shift = buf.copy(), shift.copy()
                r = h._yaw_rows[dom].start
                buf[r] = np.nan  # the row and its shift written again, by the C
                shift[r] = np.nan
                fn(addr, value, corrected)
                assert np.array_equal(buf, want_buf) and np.array_equal(shift, want_shift), (dom, corrected, value)
        corr[...] = 0.0
        h._corrected.discard(dom)


def test_fast_path_equals_reference_path_with_campaign_variations():
    """runtime/variations.py wraps the plants (mass scale, push) and the leash measurement (noise):
    the fast path takes the wrapped calls, with the same results."""
    from runtime import variations as V

    params = {"mass": {"dog": 1.04, "human": 0.97},
              "noise": {"seed": 3, "bias_r": 0.01, "bias_theta": -0.005, "sigma_r": 0.005, "sigma_theta": 0.002},
              "push": {"agent": "human", "time": 0.8, "angle_deg": 80.0, "force": 40.0, "duration": 0.1}}
    runs = []
    for fast in (False, True):
        sc = load_scenario("obstacles")
        _near_obstacles(sc)
        sc.options = {**sc.options, "fast": fast}
        b = build(sc)
        b.simulator.opt.progress = False
        qp = b.safety
        V.install(b, params, None)
        runs.append((b, b.simulator.run(b.initial, 2.0), qp))
    (b0, l0, q0), (b1, l1, q1) = runs
    _assert_equivalent((b0, l0), (b1, l1))
    assert q1._fast_tick is not None and q0._fast_tick is None  # both paths ran
    assert b1.simulator.fast_loop.fused  # the scaled, pushed plants in the compiled tick (gd_step_guards)
    assert q1._fast_tick._noisy is not None  # the noisy leash measurement in the compiled leash call (leash_terms_noisy)
    assert q0.summary() | {"solves": 0, "iterations_median": 0, "iterations_max": 0, "solve_time_median_us": 0,
                           "solve_time_p99_us": 0, "warm_started": 0} == \
        q1.summary() | {"solves": 0, "iterations_median": 0, "iterations_max": 0, "solve_time_median_us": 0,
                        "solve_time_p99_us": 0, "warm_started": 0}
    assert np.count_nonzero(np.linalg.norm(l1.channels["push/force"], axis=1)) == 100


def test_fast_path_keeps_a_wrapped_baseline_under_the_campaign_noise():
    """The campaign's leash noise wrapping a baseline that is not the leash's own (`[leash]
    lateral_damping`: runtime/lateral.py biases dtheta inside F_b): the fast path keeps the wrapped
    call (not the compiled noisy leash call, which has no such bias), with the reference's results,
    and the bias acts (the run differs from the one without it)."""
    from runtime import variations as V

    params = {"noise": {"seed": 3, "bias_r": 0.01, "bias_theta": -0.005, "sigma_r": 0.005, "sigma_theta": 0.002}}
    runs = []
    for fast, damping in ((False, 50.0), (True, 50.0), (True, 0.0)):
        sc = load_scenario("obstacles")
        _near_obstacles(sc)
        sc.leash.lateral_damping = damping
        sc.options = {**sc.options, "fast": fast}
        b = build(sc)
        b.simulator.opt.progress = False
        V.install(b, params, None)
        runs.append((b, b.simulator.run(b.initial, 3.0)))
    _assert_equivalent(runs[0], runs[1])
    assert runs[1][0].safety._fast_tick._noisy is None and runs[2][0].safety._fast_tick._noisy is not None
    assert np.abs(runs[1][1].channels["lateral/w"]).max() > 0.0
    assert np.abs(runs[1][1].agents["human"].q - runs[2][1].agents["human"].q).max() > 1e-6


def test_fast_loop_takes_arrays_it_cannot_read_on_the_per_agent_path(monkeypatch):
    """Arrays the compiled tick does not read (a strided or non-float64 state, armed flags that are not
    contiguous booleans) send the tick to the per-agent fast tick, with the same results: `_bind`
    refuses them, and a run whose every `_bind` refuses equals the reference."""
    import copy

    from runtime.sim_fast import FastLoop

    b = build(load_scenario("dog"))
    loop = FastLoop(b.simulator)
    st = copy.deepcopy(b.initial["dog"])
    log = type("L", (), {"lam": np.zeros((4, 12)), "drift": np.zeros(4)})()
    assert loop._bind(0, st, log)
    view = np.zeros(2 * st.armed.size, dtype=bool)[::2]
    st.armed = view
    assert not loop._bind(0, st, log)
    st.armed, st.x = st.armed.copy(), st.x.astype(np.float32)
    assert not loop._bind(0, st, log)
    ref = _run("dog", 0.3, False)
    monkeypatch.setattr(FastLoop, "_bind", lambda self, i, st, a: False)
    fast = _run("dog", 0.3, True)
    _assert_equivalent(ref, fast)
    assert len(fast[1].events) > 0
    # the loop had taken over the log's rows (gd_log_row): on these ticks Simulator.run's writer wrote them
    assert fast[0].simulator.fast_loop._lg is not None
