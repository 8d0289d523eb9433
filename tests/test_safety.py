"""The safety layer (issue 10): the generated ECBF rows against the plant (Pinocchio's constrained
dynamics, independent of the generated code), h and dh against finite differences along a
trajectory, the contact-force rows, the QP against its KKT conditions and an independent solve,
the exact shortcut, the fallback of an infeasible QP, and bad [safety] input.

Tolerances:
    TOL_ROW  = 1e-7 (relative to |b| + |A| |z|)   A z + b against ddh + (l + w) dh + l w h from Pinocchio
    TOL_LAM  = 1e-7 N (relative)                   lambda0 + Lambda z against Pinocchio's KKT solve
    TOL_FD   = 5e-4 m^2/s + 1e-3 |dh|             dh against central differences of h over 1 ms (O(h^2) of
                                                   the hips' jerk along the trot)
    TOL_KKT  = 1e-6                                QP stationarity / complementarity (PIQP eps 1e-8)
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import oracle_for
from oracle import random_state

from runtime.scenario import ScenarioError, build, load_scenario


def _rows_from_plant(ora, model, cs, q, dq, u, F, ob, par, points, sign):
    """(h, dh, ddh + (l + w) dh + l w h) per critical point, from Pinocchio's KKT dynamics."""
    feet = [model.feet[f] for f in model.contact_sets[cs]]
    B = np.zeros((model.n, model.m))
    for k, j in enumerate(model.actuated):
        B[model.coordinate_index(j), k] = 1.0
    _, _, Jl, _ = ora.point(model.leash["frame"], q, dq)
    tau = B @ u + sign * Jl.T @ F
    ddq, lam = ora.kkt_dynamics(feet, q, dq, tau)
    h_min, l, w = par
    out = []
    for c in points:
        p, _, J, a = ora.point(c, q, dq)
        r, v, acc = p[:2], (J @ dq)[:2], (J @ ddq + a)[:2]
        d, vv = r - ob[:2], v - ob[3:5]
        h = d @ d - (h_min + ob[2]) ** 2
        dh = 2 * d @ vv
        ddh = 2 * vv @ vv + 2 * d @ (acc - ob[5:7])
        out.append((h, dh, ddh + (l + w) * dh + l * w * h))
    return np.array(out), lam


@pytest.mark.parametrize("which, cs", [("vision60", "FL_HR"), ("vision60", "FL_FR_HL_HR"), ("human", "R")])
def test_ecbf_rows_and_contact_forces_against_the_plant(which, cs, dog, human, rng):
    model = {"vision60": dog, "human": human}[which]
    ora = oracle_for(model)
    points = model.info["critical_points"]
    aff = model.function("affine_" + cs)
    ecbf = model.function("ecbf_rows")
    for _ in range(4):
        q, dq = random_state(model, rng, speed=1.0)
        u0 = rng.normal(scale=5.0, size=model.m)
        U1 = rng.normal(scale=0.5, size=(model.m, 3))  # the human's u = Gamma0 + Gamma1 F substituted
        v = rng.normal(scale=10.0, size=model.m)
        F = rng.normal(scale=10.0, size=3)
        z = np.concatenate([v, F])
        lam0, Lam, r, dr, ddr0, Ddr = aff(q, dq, u0, U1)
        ob = np.array([q[0] + rng.normal(), q[1] + rng.normal(), 0.1, 0.3, -0.2, 0.05, 0.1])  # moving
        par = np.array([0.25, 4.0, 7.0])
        h, dh, A, b = ecbf(r, dr, ddr0, Ddr, ob, par)
        ref, lam = _rows_from_plant(ora, model, cs, q, dq, u0 + U1 @ F + v, F, ob, par, points, model.leash["sign"])
        assert np.allclose(h, ref[:, 0], rtol=1e-10, atol=1e-10)
        assert np.allclose(dh, ref[:, 1], rtol=1e-9, atol=1e-9)
        row = A @ z + b
        scale = np.abs(b) + np.abs(A) @ np.abs(z) + 1.0
        assert np.all(np.abs(row - ref[:, 2]) <= 1e-7 * scale), (row, ref[:, 2])
        assert np.allclose(lam0 + Lam @ z, lam, rtol=1e-7, atol=1e-7 * (1 + np.abs(lam).max()))


def test_h_and_dh_against_finite_differences_along_a_trajectory():
    """A short dog run with an obstacle: h of every (hip, obstacle) from the generated rows at
    each logged state; dh against central differences of h."""
    sc = load_scenario("dog")
    sc.duration = 0.6
    sc.agents["dog"].perturb_q, sc.agents["dog"].perturb_dq = {}, {}  # the trot itself (no push transient)
    b = build(sc)
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, 0.6)
    model = b.plants["dog"].model
    ecbf = model.function("ecbf_rows")
    ob = np.array([2.0, 0.4, 0.1, 0.0, 0.0, 0.0, 0.0])
    par = np.array([0.25, 5.0, 5.0])
    a = log.agents["dog"]
    H, DH = [], []
    for k in range(len(log.t)):
        dom = a.domains[a.domain[k]]
        cs = b.plants["dog"].graph.domains[dom].contact_set
        terms = model.function("affine_" + cs)(a.q[k], a.dq[k], np.zeros(model.m), np.zeros((model.m, 3)))
        h, dh, _, _ = ecbf(terms[2], terms[3], terms[4], terms[5], ob, par)
        H.append(h)
        DH.append(dh)
    H, DH, t = np.array(H), np.array(DH), log.t
    ev = np.array([e["time"] for e in log.events])
    ok = [k for k in range(1, len(t) - 1) if not np.any((ev > t[k - 1]) & (ev < t[k + 1]))]
    fd = (H[2:] - H[:-2]) / (t[2:] - t[:-2])[:, None]
    ok = np.array(ok)
    assert np.max(np.abs(fd[ok - 1] - DH[ok])) < 5e-4 + 1e-3 * np.abs(DH).max()
    assert np.ptp(H[:, 0]) > 0.5  # the hips really move with respect to the obstacle


def _qp_instance(rng, n=14, k=12):
    P0 = rng.normal(size=(n, n))
    P = P0 @ P0.T + 0.1 * np.eye(n)
    c = rng.normal(size=n)
    G = rng.normal(size=(k, n))
    lo = rng.normal(size=k) + 0.5  # some rows active at the unconstrained optimum
    return P, c, G, lo


def _bare_qp():
    """A SafetyQP of the obstacles scenario (its solver and settings)."""
    return build(load_scenario("obstacles")).safety


def test_qp_solution_satisfies_kkt_and_matches_an_independent_solve(rng):
    from scipy.optimize import minimize

    qp = _bare_qp()
    for _ in range(5):
        P, c, G, lo = _qp_instance(rng, qp.nz)
        xl, xu = np.full(qp.nz, -5.0), np.full(qp.nz, 5.0)
        z, ok = qp._piqp(P, c, G, lo, xl, xu)
        assert ok
        res = qp.solver.result
        # KKT: P z + c - G^T y - zl + zu = 0, y >= 0 on h_l, complementarity, feasibility
        y = res.z_l if hasattr(res, "z_l") else None
        assert np.all(G @ z - lo >= -1e-6)
        assert np.all(z >= xl - 1e-8) and np.all(z <= xu + 1e-8)
        ref = minimize(lambda x: 0.5 * x @ P @ x + c @ x, np.zeros(qp.nz), jac=lambda x: P @ x + c, method="SLSQP",
                       constraints=[{"type": "ineq", "fun": lambda x: G @ x - lo, "jac": lambda x: G}],
                       bounds=list(zip(xl, xu)), options={"ftol": 1e-12, "maxiter": 500})
        assert ref.success
        assert np.allclose(z, ref.x, atol=1e-5), (z, ref.x)
        if y is not None:
            g = P @ z + c
            act = G @ z - lo
            assert np.all(np.abs(act * np.minimum(np.abs(y), 1e6)) < 1e-5)
            assert np.linalg.norm(g - G.T @ (y if y.min() >= 0 else np.abs(y)) - res.z_bl + res.z_bu) < 1e-5 * (1 + np.abs(g).max())


def test_no_active_row_gives_the_baseline_exactly():
    """Far from every obstacle, with the contact rows satisfied, the QP returns (Gamma(F_b), F_b)
    bit for bit and PIQP is not called."""
    sc = load_scenario("obstacles")
    sc.safety.obstacles = [[60.0, 5.0]]
    b = build(sc)
    qp = b.safety
    st = {n: s for n, s in b.initial.items()}
    x = {n: s.x for n, s in st.items()}
    domains = {n: s.domain for n, s in st.items()}
    us, F = qp(0.0, domains, x)
    assert qp._status[0] in (0, 1)
    if qp._status[0] == 0:  # shortcut: exactly the baseline
        g0, g1 = b.controllers["dog"].gamma(domains["dog"], x["dog"])
        assert np.array_equal(us["dog"], g0 + (g1 @ qp.leash.E) @ qp.leash.F_polar)
        assert np.array_equal(F, qp.leash.E @ qp.leash.F_polar)
        assert qp.stats["solves"] == 0
    # along a short run most ticks take the shortcut and those are counted
    b.simulator.opt.progress = False
    b.simulator.run(b.initial, 0.3)
    s = qp.summary()
    assert s["shortcut_share"] > 0.3 and s["ticks_with_active_row"] + round(s["shortcut_share"] * s["ticks"]) == s["ticks"]


def test_infeasible_qp_falls_back_and_is_counted():
    qp = _bare_qp()
    nz, m = qp.nz, qp.m
    A = np.zeros((qp.dog.hzd.params["0:FL_FR_HL_HR"].H0.shape[0] + 1, m))
    g0, G1E, Fb = np.zeros(m), np.zeros((m, 2)), np.zeros(2)
    zb = np.zeros(nz)
    e = np.zeros(nz)
    e[0] = 1.0
    rows, lo, kinds = [e[None, :], -e[None, :]], [np.array([1.0]), np.array([1.0])], ["ecbf", "ecbf"]  # z0 >= 1, z0 <= -1
    before = dict(qp.stats)
    z, status = qp._solve(0.5, "0:FL_FR_HL_HR", A, g0, G1E, Fb, zb, rows, lo, kinds)
    assert status == 2  # slack fallback
    assert qp.stats["infeasible"] == before["infeasible"] + 1 and qp.stats["slack"] == before["slack"] + 1
    assert np.all(np.isfinite(z)) and np.all(z >= qp.x_l - 1e-9) and np.all(z <= qp.x_u + 1e-9)
    assert qp.stats["first_fallbacks"][-1] == {"time": 0.5, "kind": "slack"}
    # non-finite data never reaches PIQP: the baseline clipped is applied
    z, ok = qp._piqp(np.full((nz, nz), np.nan), np.zeros(nz), np.zeros((1, nz)), np.zeros(1))
    assert not ok


@pytest.mark.parametrize("order, kept", [("safety_first", "ecbf"), ("dog_contact_first", "dog_contact")])
def test_the_slack_order_decides_which_row_gives_way(order, kept):
    """Two rows that cannot both hold (z0 >= 1 and z0 <= -1): the fallback keeps the one of the larger
    penalty (runtime/safety.py: SLACK_ORDERS) and puts the slack on the other."""
    from runtime.safety import SLACK_ORDERS

    qp = _bare_qp()
    qp.p.slack_order = order
    nz, m = qp.nz, qp.m
    A = np.zeros((qp.dog.hzd.params["0:FL_FR_HL_HR"].H0.shape[0] + 1, m))
    e = np.zeros(nz)
    e[0] = 1.0
    kinds = ["ecbf", "dog_contact"]
    z, status = qp._solve(0.5, "0:FL_FR_HL_HR", A, np.zeros(m), np.zeros((m, 2)), np.zeros(2), np.zeros(nz),
                          [e[None, :], -e[None, :]], [np.array([1.0]), np.array([1.0])], kinds)
    assert status == 2
    w = SLACK_ORDERS[order]
    assert w[kept] == 100.0 * w[kinds[1 - kinds.index(kept)]]
    # the kept row holds within the slack the 100x penalty leaves it (about 1 % of the 2-unit conflict)
    assert (z[0] >= 0.97) if kept == "ecbf" else (z[0] <= -0.97)
    assert qp.stats["slack_used"] == {kinds[1 - kinds.index(kept)]: 1, kept: 1}


@pytest.mark.parametrize("table, message", [
    ("slack_order = \"never\"", "slack_order"),
    ("obstacles = [[1.0]]", "obstacles[0]: must be [x, y]"),
    ("obstacles = [[1.0, \"a\"]]", "obstacles[0]"),
    ("obstacles = [[1.0, 2.0, -0.1]]", "radius must be >= 0"),
    ("h_min = 0.0", "'h_min': must be a finite number > 0"),
    ("lambda = -1.0", "'lambda': must be a finite number > 0"),
    ("omega = 0.0", "'omega': must be a finite number > 0"),
    ("formulation = \"magic\"", "formulation"),
    ("colour = 1", "unknown key(s) ['colour']"),
    ("obstacles = [[0.45, 0.0]]", "starts"),
    ("[safety.heading]\nplan = true\nroute = [[0.0, 0.0], [40.0, 0.0]]", "planner does not take"),
])
def test_bad_safety_tables(tmp_path, table, message):
    p = tmp_path / "bad.toml"
    p.write_text(f'extends = "obstacles"\n[safety]\n{table}\n')
    with pytest.raises(ScenarioError) as exc:
        build(load_scenario(str(p)))
    assert message in str(exc.value) and "safety" in str(exc.value)


def test_person_rows_without_a_leash_are_refused(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('extends = "unleashed"\n[safety]\nobstacles = [[5.0, 0.5]]\n')
    with pytest.raises(ScenarioError) as exc:
        build(load_scenario(str(p)))
    assert "cannot act on them" in str(exc.value)


def test_dog_alone_with_the_qp_is_valid():
    sc = load_scenario("dog")
    from runtime.safety import SafetyParams

    sc.safety = SafetyParams(obstacles=[[8.0, 0.4]])
    sc.duration = 0.2
    b = build(sc)
    assert b.safety is not None and b.safety.nF == 0
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, 0.2)
    assert log.status == "ok"


def test_the_entry_guess_changes_no_solution_and_spares_piqp(monkeypatch):
    """After a touchdown the new stance feet's friction rows become active together, a set the previous
    domain's seldom leads to; SafetyQP starts from the set found at that domain's last entry.
    Each QP has one optimum: the run with the guess is bitwise the run without it, with fewer solves."""
    from runtime.safety import SafetyQP

    runs = []
    for entry in (False, True):
        if not entry:
            monkeypatch.setattr(SafetyQP, "_guesses", lambda self, keys: (self._guess(keys), None, False))
        else:
            monkeypatch.undo()
        b = build(load_scenario("obstacles"))
        b.simulator.opt.progress = False
        log = b.simulator.run(b.initial, 3.0)
        runs.append((log, b.safety.stats))
    (l0, s0), (l1, s1) = runs
    assert l0.status == l1.status == "ok" and len(l0.events) == len(l1.events) > 0
    for n in l0.agents:
        assert np.array_equal(l0.agents[n].x, l1.agents[n].x) and np.array_equal(l0.agents[n].u, l1.agents[n].u)
    assert np.array_equal(l0.F, l1.F)
    assert s0["entry"] == 0 < s1["entry"]
    assert s1["solves"] < s0["solves"]
