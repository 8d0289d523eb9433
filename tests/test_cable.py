"""The cable leash (issue 13 part 4): the generated cable baseline against its formula and its
physics (only pulls, along the hand-to-head line, zero when slack), the QP with one tension
variable, a short leashed run, and a small campaign comparison rigid against cable on the same
seeds (the CI size; the README numbers come from a larger real campaign)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from runtime import campaign as C
from runtime.scenario import build, load_scenario

KAPPA = np.array([800.0, 30.0, 5.0, 15.0])
BAND = np.array([1.25, 1.75, 0.02])
F_MAX = np.array([20.0])


def _cable_formula(r, dr):
    """Independent numpy evaluation of codegen/control/leash.py: cable_baseline."""
    e = max(r - BAND[1], 0.0)
    d = BAND[2]
    raw = KAPPA[0] * e ** 3 / (e ** 2 + d ** 2) + KAPPA[1] * e ** 3 / (e ** 3 + d ** 3) * dr
    x = max(raw, 0.0)
    return 20.0 * np.tanh(x ** 3 / (x ** 2 + 0.25) / 20.0)


def test_cable_baseline_only_pulls_along_the_leash_and_is_zero_when_slack(rng):
    import generated

    f = generated.load_library("leash").function("leash_cable_baseline")
    for _ in range(300):
        r, dr = rng.uniform(1.0, 2.2), rng.normal(scale=0.5)
        theta, dtheta = rng.normal(scale=0.5), rng.normal()
        a = rng.uniform(-np.pi, np.pi)
        E = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)], [0.0, 0.0]])
        F, Fp, Fraw = (np.asarray(o).ravel() for o in f(np.array([r, theta, 0.2, dr, dtheta]), E, KAPPA, BAND, F_MAX))
        T = Fp[0]
        assert Fp[1] == 0.0 and 0.0 <= T < 20.0  # one actuator, a pull, bounded
        assert np.allclose(F, T * E[:, 0], atol=1e-12)  # along e_r: F_theta = 0, F_z = 0
        assert T == pytest.approx(_cable_formula(r, dr), rel=1e-12, abs=1e-12)
        if r <= BAND[1]:
            assert T == 0.0  # slack: exactly zero, whatever dr, theta
    # a damper that would push gives no tension; kappa = 0 gives none (Assumption 3)
    E = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    assert np.asarray(f(np.array([1.76, 0.0, 0.0, -2.0, 0.0]), E, KAPPA, BAND, F_MAX)[1])[0] == 0.0
    assert np.all(np.asarray(f(np.array([2.0, 0.3, 0.0, 0.5, 0.1]), E, 0 * KAPPA, BAND, F_MAX)[0]) == 0.0)


def _cable_scenario(name="leashed", duration=None):
    sc = load_scenario(name)
    sc.leash.kind = "cable"
    if duration is not None:
        sc.duration = duration
    return sc


def test_qp_has_one_tension_variable_bounded_by_the_cable_state():
    b = build(_cable_scenario())
    qp = b.safety
    assert qp.nF == 1 and qp.nz == qp.m + 1 and qp.x_l[-1] == 0.0
    L = b.leash
    x = {n: s.x for n, s in b.initial.items()}
    domains = {n: s.domain for n, s in b.initial.items()}
    us, F = qp(0.0, domains, x)
    assert L.c[0] < L.params.r_max and qp.x_u[-1] <= 1e-3  # slack at the start: no tension (1 mN numerical box)
    assert np.linalg.norm(F) <= 1e-3
    x["dog"] = x["dog"].copy()
    x["dog"][0] += 0.5  # now taut
    us, F = qp(0.001, domains, x)
    assert L.c[0] > L.params.r_max + 0.1 and qp.x_u[-1] == pytest.approx(L.params.F_max, rel=1e-3)
    er = L.E[:, 0]
    assert F @ er > 1.0 and np.linalg.norm(F - (F @ er) * er) < 1e-9  # a pull along the leash, nothing sideways


def test_short_cable_run_is_physical(tmp_path):
    """10 s of the leashed pair with the cable: both walk on, the person is pulled along at the
    dog's speed, and the applied force only pulls, along the line, only when taut."""
    src = tmp_path / "cable.toml"
    src.write_text('extends = "leashed"\nduration = 10.0\n[leash]\nkind = "cable"\n')
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "runtime.simulate", "--scenario", str(src), "--out", str(out), "--quiet",
                        "--no-animate"], cwd=REPO, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["scenario"]["leash"]["kind"] == "cable"
    assert s["qp"]["fallback"] == {"slack": 0, "baseline": 0}
    assert not [k for k in s["diagnostics"].get("negative_normal_force", {}) if k.startswith("dog:")]
    from runtime.log import SimulationLog

    log = SimulationLog.load(out)
    rr, th = np.ravel(log.channels["leash/r"]), np.ravel(log.channels["leash/theta"])
    import generated

    dog, hum = generated.load("vision60"), generated.load("human")
    d = np.array([dog.frame_position("head", qd) - hum.frame_position("hand", qh)
                  for qd, qh in zip(log.agents["dog"].q[::10], log.agents["human"].q[::10])])
    er = d[:, :2] / np.linalg.norm(d[:, :2], axis=1)[:, None]
    F = log.F[::10]
    along = np.einsum("ij,ij->i", F[:, :2], er)
    side = F[:, 0] * -er[:, 1] + F[:, 1] * er[:, 0]
    assert np.all(along >= -1e-9) and np.max(np.abs(side)) < 1e-6 and np.all(F[:, 2] == 0.0)
    slack = rr[::10] < 1.75
    assert slack.any() and (~slack).any() and np.max(np.abs(along[slack])) <= 1e-3 + 1e-9  # slack: at most the QP's 1 mN box (safety.py)
    assert np.max(along) > 5.0  # taut: it pulls
    w = s["walk_last_5s"]
    assert abs(w["dog"]["speed"] - w["human"]["speed"]) < 0.03 and np.all(np.isfinite(th))


CMP_ARGS = ["--runs", "4", "--seed", "2", "--duration", "3", "--obstacle-gap", "1.0", "--workers", "2", "--keep", "all",
            "--no-pushes", "--quiet"]


def test_small_campaign_rigid_against_cable(tmp_path):
    """The same 4 seeds with each leash (`--leash`): the same obstacle fields and variations, the
    kind recorded per row and in the summary, and in every kept cable run the leash force only
    pulls along the line while rigid runs also push or pull sideways."""
    res = {}
    for kind in ("rigid", "cable"):
        out = tmp_path / kind
        p = subprocess.run([sys.executable, "-m", "runtime.campaign", *CMP_ARGS, "--leash", kind, "--out", str(out)],
                           cwd=REPO, capture_output=True, text=True, timeout=900)
        assert p.returncode == 0, p.stderr
        res[kind] = (C.read_rows(out / "runs.csv"), json.loads((out / "summary.json").read_text()), out)
    (rows_r, sum_r, out_r), (rows_c, sum_c, out_c) = res["rigid"], res["cable"]
    assert sum_r["leash"] == "rigid" and sum_c["leash"] == "cable" and sum_c["crashes"] == 0
    assert [r["leash_kind"] for r in rows_c] == ["cable"] * 4 and [r["leash_kind"] for r in rows_r] == ["rigid"] * 4
    assert [r["obstacles"] for r in rows_r] == [r["obstacles"] for r in rows_c]  # same seeds, same fields
    assert [r["mass_scale_human"] for r in rows_r] == [r["mass_scale_human"] for r in rows_c]
    from runtime.log import SimulationLog

    side = {}
    for kind, (rows, _, out) in res.items():
        worst = 0.0
        for r in rows:
            log = SimulationLog.load(out / "runs" / f"run_{r['run']:05d}")
            th = np.ravel(log.channels["leash/theta"])
            F = log.F[:, :2]
            # e_r from the logged leash angle: theta is measured from psi_ref (heading layer) when logged
            psi = np.ravel(log.channels["safety/psi_ref"]) if "safety/psi_ref" in log.channels else 0.0
            a = th + psi
            er = np.column_stack([np.cos(a), np.sin(a)])
            along = np.einsum("ij,ij->i", F, er)
            if kind == "cable":
                assert np.all(along >= -1e-6)
            worst = max(worst, float(np.max(np.abs(F[:, 0] * -er[:, 1] + F[:, 1] * er[:, 0]))))
        side[kind] = worst
    assert side["cable"] < 1e-6 < 0.1 < side["rigid"]


@pytest.mark.parametrize("kind", ["rigid", "cable"])
def test_the_plan_predicts_the_person_with_its_leash_kinds_lag_filter(kind):
    """`obstacles` plans for the person's lag through the filter fitted for its leash's kind
    (passable.LAG_FITS) unless [safety.heading] plan_lag_w / _z say otherwise: the planned path's
    predicted offsets are person_offsets with that filter."""
    from runtime.passable import LAG_FITS, PersonLag, person_offsets

    for w_given in (None, 0.5):
        sc = load_scenario("obstacles")
        sc.leash.kind = kind
        sc.safety.heading.plan_lag_w = w_given
        h = build(sc).safety.heading
        pl = h.planned
        w, z = LAG_FITS[kind]
        want = person_offsets(pl["x"], pl["y"], PersonLag(w=w if w_given is None else w_given, z=z), h.speed)
        assert np.abs(pl["person_offset"] - want).max() < 1e-9
