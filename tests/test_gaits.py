"""Independent re-check of every stored gait in generated/gaits/ (issue 4, "Must show").

Nothing of the optimiser (codegen/gaits/) is used: the gait file is
read with json + numpy, the robot comes from Pinocchio built from the URDF (tests/oracle.py,
joints matched by name), the foot points and the contact sequence from the robot spec (TOML
read here with tomllib), the joint / velocity / torque limits from Pinocchio's URDF parser.

Tolerances (physical units), stated once:
"""
from __future__ import annotations

import json
import tomllib
from math import comb
from pathlib import Path

import numpy as np
import pytest
from oracle import Oracle

REPO = Path(__file__).resolve().parents[1]
GAITS = sorted(p for p in (REPO / "generated" / "gaits").glob("*.json") if not p.name.endswith(".failed.json"))

MU = 0.6                 # friction coefficient required by the issue (true cone, not the pyramid)
TOL_DYN = 1e-6           # |D ddq + H - B u - J^T lambda| [N, N m] at every collocation point
TOL_ACC = 1e-6           # |J ddq + dJ dq| of the stance feet [m/s^2] (forward-dynamics consistency)
TOL_FOOT = 1e-4          # stance-foot displacement over its whole stance [m] (Hermite-Simpson drift;
TOL_FOOT_Z = 1e-4        #   measured 2.9e-5 human, 7.4e-7 dog) and stance-foot height [m]
TOL_FOOT_V = 5e-3        # stance-foot velocity [m/s] (measured 2.0e-3 human, 1.5e-4 dog; 0 after touchdown)
TOL_HS = 1e-8            # Hermite-Simpson defects of the stored (q, dq, ddq) [rad, m, rad/s, m/s]
TOL_STATE = 1e-8         # continuity / periodicity of q and dq across transitions [rad, m, /s]
TOL_IMPACT = 1e-7        # dq+ against Pinocchio's impulseDynamics [rad/s, m/s]
TOL_IMPULSE = 1e-5       # impulse against Pinocchio's [N s]
TOL_FORCE = 1e-6         # friction cone, unilateral, liftoff force [N]; impulse cone [N s]
TOL_LIMIT = 1e-6         # joint [rad], velocity [rad/s] and torque [N m] limits
TOL_SPEED = 1e-3         # average speed against the design speed [m/s]
TOL_GROUND = 1e-6        # touching foot's height at touchdown [m]
TOL_TAU = 1e-9           # stored phase tau against the one recomputed here
TOL_FIT = 5e-3           # Bezier fit q*(tau) at the collocation points [rad, m]
__doc__ += "\n".join(f"    {k} = {v:g}" for k, v in list(globals().items()) if k.startswith("TOL_") or k == "MU")


def bezier(alpha: np.ndarray, tau: np.ndarray) -> np.ndarray:
    M = alpha.shape[1] - 1
    Bm = np.stack([comb(M, k) * tau**k * (1 - tau) ** (M - k) for k in range(M + 1)], axis=1)
    return alpha @ Bm.T


class Gait:
    """A stored gait with Pinocchio and the spec, everything as numpy arrays."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data = json.loads(path.read_text())
        r = self.data["robot"]
        spec = tomllib.loads((REPO / r["spec"]).read_text())
        self.feet = dict(spec["contacts"]["feet"])
        self.foot_order = list(self.feet)
        self.cycle = [tuple(sorted(c, key=self.foot_order.index)) for c in spec["gait"]["cycle"]]
        points = {self.feet[f]: dict(spec["frames"][self.feet[f]]) for f in self.foot_order}
        self.coordinates = r["coordinates"]
        self.ora = Oracle(REPO / r["urdf"], self.coordinates, points)
        self.n = len(self.coordinates)
        self.actuated = r["actuated"]
        self.B = np.zeros((self.n, len(self.actuated)))
        for k, name in enumerate(self.actuated):
            self.B[self.coordinates.index(name), k] = 1.0
        mdl = self.ora.model
        self.lower = self.ora.from_pin_vec(mdl.lowerPositionLimit)
        self.upper = self.ora.from_pin_vec(mdl.upperPositionLimit)
        self.velocity = self.ora.from_pin_vec(mdl.velocityLimit)
        self.effort = self.ora.from_pin_vec(mdl.effortLimit)
        self.domains = []
        for dm in self.data["domains"]:
            P = len(dm["t"])
            self.domains.append(dict(
                contact=tuple(dm["contact"]), T=dm["duration"], t=np.array(dm["t"]), t0=dm["t0"],
                q=np.array(dm["q"]).reshape(P, self.n), dq=np.array(dm["dq"]).reshape(P, self.n),
                ddq=np.array(dm["ddq"]).reshape(P, self.n), u=np.array(dm["u"]).reshape(P, -1),
                lam=np.array(dm["lambda"]).reshape(P, 3 * len(dm["contact"])), next=dm["next"],
                phase=dm["phase"], bezier=dm["bezier"]))
        self.period = sum(d["T"] for d in self.domains)
        self.shift = np.zeros(self.n)
        self.shift[0] = self.data["gait"]["speed"] * self.period

    def foot(self, f: str, q: np.ndarray, dq: np.ndarray):
        p, _, J, a = self.ora.point(self.feet[f], q, dq)
        return p, J, a

    def next_state(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """First state of the domain after domain i (moved back by one stride after the last one)."""
        K = len(self.domains)
        nd = self.domains[(i + 1) % K]
        q, dq = nd["q"][0].copy(), nd["dq"][0].copy()
        if i == K - 1:
            q = q + self.shift
        return q, dq


@pytest.fixture(scope="module", params=GAITS, ids=[p.stem for p in GAITS])
def gait(request) -> Gait:
    return Gait(request.param)


def test_both_gaits_are_stored():
    names = {p.stem for p in GAITS}
    assert {"vision60_trot", "human_walk"} <= names, f"stored gaits: {sorted(names)}"
    for name in names:
        assert (REPO / "generated" / "gaits" / f"{name}.png").exists(), f"{name}.png (plot) missing"


def test_structure_and_times(gait):
    d = gait.data
    assert d["format"] == "guidedog.gait/1"
    assert [x["contact"] for x in gait.domains] == gait.cycle, "contact sequence differs from the spec's cycle"
    assert d["solver"]["success"] is True
    assert gait.period == pytest.approx(d["gait"]["period"], abs=1e-12)
    for x in gait.domains:
        P = len(x["t"])
        assert P % 2 == 1 and P >= 3
        assert np.allclose(x["t"], x["t0"] + x["T"] * np.arange(P) / (P - 1), atol=1e-12)
        assert x["T"] > 0


def test_trajectory_is_hermite_simpson_consistent(gait):
    """dq is the derivative of q and ddq that of dq: the stored points satisfy the Hermite-Simpson
    equations (separated form) on every interval, so they are one continuous trajectory."""
    worst = 0.0
    for x in gait.domains:
        X = np.hstack([x["q"], x["dq"]])
        F = np.hstack([x["dq"], x["ddq"]])
        N = (len(x["t"]) - 1) // 2
        h = x["T"] / N
        for i in range(N):
            k, m, k1 = 2 * i, 2 * i + 1, 2 * i + 2
            mid = X[m] - 0.5 * (X[k] + X[k1]) - h / 8 * (F[k] - F[k1])
            simpson = X[k1] - X[k] - h / 6 * (F[k] + 4 * F[m] + F[k1])
            worst = max(worst, np.abs(mid).max(), np.abs(simpson).max())
    assert worst <= TOL_HS, f"Hermite-Simpson defect {worst:.3g}"


def test_dynamics_residual_at_every_point(gait):
    """eq. EL_equations with Pinocchio's D, H and foot Jacobians; contact accelerations vanish."""
    worst_dyn = worst_acc = 0.0
    for x in gait.domains:
        for j in range(len(x["t"])):
            q, dq, ddq = x["q"][j], x["dq"][j], x["ddq"][j]
            r = gait.ora.D(q) @ ddq + gait.ora.H(q, dq) - gait.B @ x["u"][j]
            for k, f in enumerate(x["contact"]):
                _, J, a = gait.foot(f, q, dq)
                r -= J.T @ x["lam"][j, 3 * k:3 * k + 3]
                worst_acc = max(worst_acc, np.abs(J @ ddq + a).max())
            worst_dyn = max(worst_dyn, np.abs(r).max())
    assert worst_dyn <= TOL_DYN, f"dynamics residual {worst_dyn:.3g}"
    assert worst_acc <= TOL_ACC, f"stance-foot acceleration {worst_acc:.3g}"


def _stances(gait: Gait, f: str) -> list[list[tuple[int, int]]]:
    """Each stance of foot f as a list of (domain, point), unrolled over two periods."""
    K = len(gait.domains)
    runs, cur = [], []
    for rep in range(2):
        for i in range(K):
            x = gait.domains[i]
            if f in x["contact"]:
                cur.extend((rep * K + i, j) for j in range(len(x["t"])))
            elif cur:
                runs.append(cur)
                cur = []
    return [r for r in runs if r]


def _swings(gait: Gait, f: str) -> list[list[tuple[int, int, float]]]:
    """Each complete swing of foot f as (domain, point, unrolled time), from lift-off to touchdown."""
    K = len(gait.domains)
    runs, cur, started = [], [], False
    for rep in range(3):
        for i in range(K):
            x = gait.domains[i]
            if f in x["contact"]:
                if cur and started:
                    runs.append(cur)
                cur, started = [], True
            elif started:
                cur.extend((rep * K + i, j, rep * gait.period + x["t"][j]) for j in range(len(x["t"])))
    assert runs, f"foot {f} never swings"
    return runs[:1] if len(runs) == 1 else runs[:-1]


def test_stance_feet_fixed(gait):
    """Every stance foot stays where it touched down (through domain switches and the period wrap)."""
    K = len(gait.domains)
    worst = worst_z = worst_v = 0.0
    for f in gait.foot_order:
        for run in _stances(gait, f):
            ps = []
            for (ii, j) in run:
                x = gait.domains[ii % K]
                q = x["q"][j] + (ii // K) * gait.shift
                p, J, _ = gait.foot(f, q, x["dq"][j])
                ps.append(p)
                worst_v = max(worst_v, np.abs(J @ x["dq"][j]).max())
            ps = np.array(ps)
            worst = max(worst, np.abs(ps - ps[0]).max())
            worst_z = max(worst_z, np.abs(ps[:, 2]).max())
    assert worst <= TOL_FOOT, f"stance foot moved by {worst:.3g} m"
    assert worst_z <= TOL_FOOT_Z, f"stance foot height {worst_z:.3g} m"
    assert worst_v <= TOL_FOOT_V, f"stance foot velocity {worst_v:.3g} m/s"


def test_ground_clearance_and_guards(gait):
    K = len(gait.domains)
    clear = gait.data["collocation"]["clearance"]
    for i, x in enumerate(gait.domains):
        for j in range(len(x["t"])):
            for f in gait.foot_order:  # (stance feet: their drift is bounded by test_stance_feet_fixed)
                p, _, _ = gait.foot(f, x["q"][j], x["dq"][j])
                assert p[2] >= -TOL_FOOT_Z, f"domain {i} point {j}: foot {f} below the ground ({p[2]:.3g} m)"
        nxt = x["next"]
        added = [f for f in gait.domains[(i + 1) % K]["contact"] if f not in x["contact"]]
        removed = [f for f in x["contact"] if f not in gait.domains[(i + 1) % K]["contact"]]
        assert nxt["added"] == added and nxt["removed"] == removed
        for f in added:  # touchdown guard: height 0, moving down
            p, J, _ = gait.foot(f, x["q"][-1], x["dq"][-1])
            assert abs(p[2]) <= TOL_GROUND, f"transition {i}: touchdown of {f} at height {p[2]:.3g} m"
            assert (J @ x["dq"][-1])[2] < 0, f"transition {i}: {f} touches down without moving down (not transversal)"
        if not added:  # liftoff guard: the leaving foot's normal force falls to 0 (transversally)
            for f in removed:
                k = x["contact"].index(f)
                assert abs(x["lam"][-1, 3 * k + 2]) <= TOL_FORCE
                assert x["lam"][-2, 3 * k + 2] > x["lam"][-1, 3 * k + 2], f"transition {i}: {f}'s force does not fall"
    # swing-foot clearance: every swing stays above the stored envelope clear * 16 s^2 (1 - s)^2
    for f in gait.foot_order:
        for run in _swings(gait, f):
            t_lo, t_td = run[0][2], run[-1][2]
            for (ii, j, t) in run:
                x = gait.domains[ii % K]
                s = (t - t_lo) / (t_td - t_lo)
                h = gait.foot(f, x["q"][j], x["dq"][j])[0][2]
                assert h >= clear * 16 * s**2 * (1 - s) ** 2 - TOL_FOOT_Z, f"foot {f}: below the clearance envelope"


def test_transitions_impacts_and_periodicity(gait):
    """Liftoff: state continuous.  Touchdown: q continuous, dq+ and the impulse equal Pinocchio's
    impulseDynamics into the next contact set (eq. impact).  The last transition maps the final
    state onto the first one moved forward by speed * period (periodicity)."""
    K = len(gait.domains)
    for i, x in enumerate(gait.domains):
        qm, dqm = x["q"][-1], x["dq"][-1]
        qp, dqp = gait.next_state(i)
        assert np.abs(qp - qm).max() <= TOL_STATE, f"transition {i}: q jumps by {np.abs(qp - qm).max():.3g}"
        if x["next"]["kind"] == "liftoff":
            assert np.abs(dqp - dqm).max() <= TOL_STATE
            continue
        nxt = gait.domains[(i + 1) % K]["contact"]
        pts = [gait.feet[f] for f in nxt]
        dq_o, imp_o = gait.ora.impulse_dynamics(pts, qm, dqm)
        assert np.abs(dqp - dq_o).max() <= TOL_IMPACT, f"transition {i}: dq+ off by {np.abs(dqp - dq_o).max():.3g}"
        imp = np.array(x["next"]["impulse"])
        assert np.abs(imp - imp_o).max() <= TOL_IMPULSE
        for k in range(len(nxt)):
            fx, fy, fz = imp[3 * k:3 * k + 3]
            assert fz >= -TOL_FORCE and np.hypot(fx, fy) <= MU * fz + TOL_FORCE
        for f in x["next"]["removed"]:  # a foot leaving at an impact moves up
            _, J, _ = gait.foot(f, qp, dqp)
            assert (J @ dqp)[2] >= -1e-9


def test_average_speed_and_period(gait):
    g = gait.data["gait"]
    x0 = gait.domains[0]
    x1 = gait.domains[-1]
    v_base = (x1["q"][-1, 0] - x0["q"][0, 0]) / gait.period
    c0, _ = gait.ora.com(x0["q"][0])
    c1, _ = gait.ora.com(x1["q"][-1])
    v_com = (c1[0] - c0[0]) / gait.period
    assert abs(v_base - g["speed"]) <= TOL_SPEED
    assert abs(v_com - g["speed"]) <= TOL_SPEED
    assert abs(c1[1] - c0[1]) <= 1e-6, "the gait drifts sideways"


def test_friction_unilateral_and_limits(gait):
    act = [gait.coordinates.index(a) for a in gait.actuated]
    for i, x in enumerate(gait.domains):
        lam = x["lam"]
        for k in range(len(x["contact"])):
            fx, fy, fz = lam[:, 3 * k], lam[:, 3 * k + 1], lam[:, 3 * k + 2]
            assert fz.min() >= -TOL_FORCE, f"domain {i}: pulling normal force {fz.min():.3g} N"
            assert (np.hypot(fx, fy) - MU * fz).max() <= TOL_FORCE, f"domain {i}: outside the friction cone"
        q, dq = x["q"][:, act], x["dq"][:, act]
        assert (q - gait.upper[act]).max() <= TOL_LIMIT and (gait.lower[act] - q).max() <= TOL_LIMIT
        assert (np.abs(dq) - gait.velocity[act]).max() <= TOL_LIMIT
        assert (np.abs(x["u"]) - gait.effort[act]).max() <= TOL_LIMIT


def test_phase_variable_and_bezier_fit(gait):
    """tau(q) of the stored definition, recomputed with Pinocchio's feet, is strictly increasing from
    0 to 1 in every domain, and the Bezier fit q*(tau) reproduces q (exactly at both ends)."""
    yi = gait.coordinates.index("yaw")
    for i, x in enumerate(gait.domains):
        ph = x["phase"]
        assert tuple(ph["stance_feet"]) == x["contact"]
        th = []
        for q, dq in zip(x["q"], x["dq"]):
            c = np.mean([gait.foot(f, q, dq)[0][:2] for f in x["contact"]], axis=0)
            th.append(np.cos(q[yi]) * (q[0] - c[0]) + np.sin(q[yi]) * (q[1] - c[1]))
        th = np.array(th)
        assert th[0] == pytest.approx(ph["theta_plus"], abs=1e-10)
        assert th[-1] == pytest.approx(ph["theta_minus"], abs=1e-10)
        tau = (th - ph["theta_plus"]) / (ph["theta_minus"] - ph["theta_plus"])
        assert np.all(np.diff(tau) > 0), f"domain {i}: tau is not strictly increasing"
        assert np.abs(tau - np.array(ph["tau"])).max() <= TOL_TAU
        bz = x["bezier"]
        alpha = np.array(bz["alpha_q"])
        assert alpha.shape == (gait.n, bz["degree"] + 1)
        err = np.abs(bezier(alpha, tau).T - x["q"])
        assert err.max() <= TOL_FIT, f"domain {i}: Bezier fit error {err.max():.3g}"
        assert err.max() <= max(bz["max_fit_error_q"], np.max(bz["fit_error_q_nodes"])) + 1e-9
        assert np.abs(alpha[:, 0] - x["q"][0]).max() <= 1e-9 and np.abs(alpha[:, -1] - x["q"][-1]).max() <= 1e-9


def test_common_period_assumption_2():
    """N^d T^d = N^h T^h with small integers (paper Assumption 2), recorded in both files."""
    data = {p.stem: json.loads(p.read_text()) for p in GAITS}
    if not {"vision60_trot", "human_walk"} <= set(data):
        pytest.skip("needs both gaits")
    Td, Th = data["vision60_trot"]["gait"]["period"], data["human_walk"]["gait"]["period"]
    for d in data.values():
        c = d["gait"]["common_period"]
        assert 1 <= c["N_dog"] <= 6 and 1 <= c["N_human"] <= 6
        assert c["N_dog"] * Td == pytest.approx(c["N_human"] * Th, abs=1e-9)
        assert c["T"] == pytest.approx(c["N_dog"] * Td, abs=1e-9)


def test_human_step_and_cadence_plausible():
    path = REPO / "generated" / "gaits" / "human_walk.json"
    if not path.exists():
        pytest.skip("no human gait")
    g = Gait(path)
    x = g.domains[0]
    stance, swing = x["contact"][0], [f for f in g.foot_order if f not in x["contact"]][0]
    p_st = g.foot(stance, x["q"][0], x["dq"][0])[0]
    p_td = g.foot(swing, x["q"][-1], x["dq"][-1])[0]
    step = p_td[0] - p_st[0]
    cadence = 60.0 * 2 / g.period
    assert 0.55 <= step <= 0.80, f"step length {step:.3f} m"          # adults at ~1.1 m/s: 0.6-0.75 m
    assert 90.0 <= cadence <= 120.0, f"cadence {cadence:.1f} steps/min"  # 95-115 steps/min
    assert step == pytest.approx(g.data["gait"]["step_length"], abs=1e-9)


# ---------------------------------------------------------------------------- the checks can fail
def _corrupted(tmp_path: Path, name: str, edit) -> Gait:
    src = REPO / "generated" / "gaits" / f"{name}.json"
    data = json.loads(src.read_text())
    edit(data)
    p = tmp_path / f"{name}.json"
    p.write_text(json.dumps(data))
    return Gait(p)


def _add(path: list, value: float):
    """An edit adding `value` to the entry data[path[0]][path[1]]... of a gait document."""
    def edit(d):
        x = d
        for k in path[:-1]:
            x = x[k]
        x[path[-1]] += value
    return edit


def _zero_impulse(d):
    i = next(k for k, x in enumerate(d["domains"]) if x["next"]["kind"] == "touchdown")
    d["domains"][i]["next"]["impulse"] = [0.0] * len(d["domains"][i]["next"]["impulse"])


def _tangential_force(d):
    lam = d["domains"][0]["lambda"][1]
    lam[0] = lam[2]  # |f_x| = f_z > mu f_z


def _lift_stance(d):
    for row in d["domains"][0]["q"]:
        row[2] += 1e-3


@pytest.mark.parametrize("check, edit", [
    (test_dynamics_residual_at_every_point, _add(["domains", 1, "lambda", 3, 2], 1e-3)),
    (test_trajectory_is_hermite_simpson_consistent, _add(["domains", 1, "dq", 4, 7], 1e-6)),
    (test_transitions_impacts_and_periodicity, _add(["domains", -1, "q", -1, 1], 1e-6)),
    (test_transitions_impacts_and_periodicity, _zero_impulse),
    (test_average_speed_and_period, _add(["gait", "speed"], 2e-3)),
    (test_friction_unilateral_and_limits, _tangential_force),
    (test_phase_variable_and_bezier_fit, _add(["domains", 0, "bezier", "alpha_q", 8, 3], 0.05)),
    (test_stance_feet_fixed, _lift_stance),
], ids=["lambda", "hermite-simpson", "periodicity", "impulse", "speed", "friction", "bezier", "stance-foot"])
@pytest.mark.parametrize("name", ["vision60_trot", "human_walk"])
def test_checks_detect_corruption(tmp_path, name, check, edit):
    """Each independent check rejects a slightly corrupted copy of a stored gait."""
    if not (REPO / "generated" / "gaits" / f"{name}.json").exists():
        pytest.skip(f"no {name}")
    g = _corrupted(tmp_path, name, edit)
    with pytest.raises(AssertionError):
        check(g)


def test_failed_optimisation_keeps_the_stored_gait(tmp_path):
    """Bad input: a non-converged run (3 IPOPT iterations) reports the violated constraint groups,
    writes its best iterate to <name>.failed.json and leaves the good file untouched."""
    import subprocess
    import sys

    good = REPO / "generated" / "gaits" / "human_walk.json"
    if not good.exists():
        pytest.skip("no human gait")
    (tmp_path / "human_walk.json").write_bytes(good.read_bytes())
    r = subprocess.run([sys.executable, "-m", "codegen.gaits", "--agent", "human", "--max-iter", "3", "--quiet",
                        "--out", str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stdout + r.stderr
    assert (tmp_path / "human_walk.json").read_bytes() == good.read_bytes()
    failed = json.loads((tmp_path / "human_walk.failed.json").read_text())
    assert failed["solver"]["success"] is False
    assert "violated:" in r.stderr and "dynamics" in failed["solver"]["violations"]
    assert max(failed["solver"]["violations"].values()) > 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("agent, name, budget", [("human", "human_walk", 180.0), ("dog", "vision60_trot", 600.0)])
def test_cold_start_reproduces_the_stored_gait(tmp_path, agent, name, budget):
    """`make gaits` from the documented cold-start guess converges to the stored gait (same cost,
    same nodes).  Its wall time (issue targets on 2 cores: human <= 3 min, trot <= 10 min) is
    printed by `make gaits` and stored in solver.wall_time_s; no timing is asserted here (the
    subprocess timeout is only a hang guard at 3x the target)."""
    import subprocess
    import sys

    good = REPO / "generated" / "gaits" / f"{name}.json"
    r = subprocess.run([sys.executable, "-m", "codegen.gaits", "--agent", agent, "--quiet", "--out", str(tmp_path)],
                       cwd=REPO, capture_output=True, text=True, timeout=3 * budget)
    assert r.returncode == 0, r.stdout + r.stderr
    new = json.loads((tmp_path / f"{name}.json").read_text())
    old = json.loads(good.read_text())
    print(f"{name}: cold start {new['solver']['iterations']} iterations, {new['solver']['wall_time_s']:.1f} s "
          f"(target {budget:.0f} s)")
    assert new["cost"]["objective"] == pytest.approx(old["cost"]["objective"], rel=1e-6)
    for a, b in zip(new["domains"], old["domains"]):
        assert np.abs(np.array(a["q"]) - np.array(b["q"])).max() <= 1e-4
