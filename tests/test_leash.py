"""The leash (issue 9): the generated baseline controller F_b (Assumption 3), the generated leash
coordinates against finite differences along a simulated trajectory, Newton's third law in the
coupled simulation, the force entering both HZD controllers consistently, and bad input.

Tolerances:
    TOL_FB_ZERO = 0         F_b inside the band with theta = dtheta = 0, and for kappa = 0: exactly zero
    C2 check                second differences of F_r across a corner (step 1e-4 m) continuous to 1e-6 N/m^2
                            relative to their size 1 mm away (a C^1-only corner jumps by O(1))
    TOL_FD_R    = 2e-4 m/s + 2e-3 max|dr|   dr against central differences of r over 1 ms (O(h^2) jerk terms)
    TOL_P       = 1e-9      total linear momentum of dog + human (gravity off, both in flight), relative
"""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from conftest import REPO

KAPPA = np.array([300.0, 30.0, 15.0, 15.0])
BAND = np.array([1.25, 1.75, 0.02])
F_MAX = np.array([20.0])


@pytest.fixture(scope="module")
def leash_lib():
    import generated

    return generated.load_library("leash")


def baseline(lib, r, dr=0.0, theta=0.0, dtheta=0.0, kappa=KAPPA, psi=0.0):
    E = np.array([[np.cos(psi + theta), -np.sin(psi + theta)], [np.sin(psi + theta), np.cos(psi + theta)], [0, 0]])
    Fb, Fp, Fraw = lib.function("leash_baseline")(np.array([r, theta, 0.3, dr, dtheta]), E, kappa, BAND, F_MAX)
    return Fb, Fp, Fraw


def test_baseline_vanishes_on_the_band_and_for_zero_gains(leash_lib):
    rng = np.random.default_rng(1)
    for r in np.linspace(1.25, 1.75, 11):
        Fb, _, _ = baseline(leash_lib, r, dr=rng.normal())
        assert np.all(Fb == 0.0), f"F_b = {Fb} inside the band at r = {r}"
    for _ in range(20):
        Fb, _, _ = baseline(leash_lib, rng.uniform(0.5, 3.0), rng.normal(), rng.normal(), rng.normal(),
                            kappa=np.zeros(4))
        assert np.all(Fb == 0.0)


def test_baseline_points_the_right_way(leash_lib):
    """Above r_max the hand is pulled toward the head (F . e_r > 0), below r_min pushed away;
    F_theta opposes theta; F_z = 0; |F| < F_max."""
    for r in (1.8, 2.0, 3.0):
        Fb, Fp, _ = baseline(leash_lib, r)
        assert Fp[0] > 0 and Fb[0] > 0 and Fb[2] == 0.0
    for r in (1.2, 1.0, 0.5):
        Fb, Fp, _ = baseline(leash_lib, r)
        assert Fp[0] < 0 and Fb[0] < 0
    for th in (0.1, -0.2):
        _, Fp, _ = baseline(leash_lib, 1.5, theta=th)
        assert np.sign(Fp[1]) == np.sign(th)  # a force along +e_theta on the hand turns d back to theta = 0
    Fb, _, Fraw = baseline(leash_lib, 5.0, dr=3.0, theta=1.0)
    assert np.linalg.norm(Fraw) > 100 and np.linalg.norm(Fb) <= F_MAX[0] * (1 + 1e-12)
    # damping: opposes dr outside the band only
    assert baseline(leash_lib, 1.9, dr=0.5)[1][0] > baseline(leash_lib, 1.9, dr=0.0)[1][0]
    assert baseline(leash_lib, 1.5, dr=0.5)[1][0] == 0.0


@pytest.mark.parametrize("corner", [1.25, 1.75])
def test_baseline_is_C2_at_the_corners(leash_lib, corner):
    """F_r (with damping, dr != 0): the second derivative estimated eps inside and eps outside
    the corner (central differences, step eps / 10) differ by O(eps), i.e. F_r'' is continuous;
    a C^1-only corner (e.g. a quadratic ramp) keeps an O(1) jump."""

    def Fr(r):
        return baseline(leash_lib, r, dr=0.3)[2][0]  # unsaturated F_r (the saturation is analytic)

    def d2(r, h):
        return (Fr(r + h) - 2 * Fr(r) + Fr(r - h)) / h**2

    out = 1.0 if corner > 1.5 else -1.0  # the side outside the band
    scale = abs(d2(corner + out * 1e-2, 1e-4))
    assert scale > 100.0  # real curvature 1 cm outside the band
    jumps = [abs(d2(corner + out * e, e / 10) - d2(corner - out * e, e / 10)) for e in (1e-3, 1e-4, 1e-5)]
    assert jumps[1] < 0.2 * jumps[0] and jumps[2] < 0.2 * jumps[1], f"F_r'' jumps at r = {corner}: {jumps}"
    assert jumps[2] < 1e-2 * scale
    # first derivative continuous too (zero at the corner)
    assert abs((Fr(corner + 1e-6) - Fr(corner - 1e-6)) / 2e-6) < 1e-6 * scale


def test_leash_coordinates_against_finite_differences(tmp_path):
    """r, theta, z from the logged states via the models' head / hand frames; dr, dtheta against
    central differences along a simulated leashed trajectory."""
    from runtime.scenario import build, load_scenario

    sc = load_scenario("leashed")
    sc.duration = 1.0
    sc.safety = None  # the leash baseline alone
    b = build(sc)
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, 1.0)
    assert log.status == "ok"
    dog, hum = b.plants["dog"].model, b.plants["human"].model
    ch = log.channels
    for k in range(0, len(log.t), 97):
        ph = dog.frame_position("head", log.agents["dog"].q[k])
        pa = hum.frame_position("hand", log.agents["human"].q[k])
        d = ph - pa
        assert abs(np.hypot(d[0], d[1]) - ch["leash/r"][k]) < 1e-12
        assert abs(np.arctan2(d[1], d[0]) - ch["leash/theta"][k]) < 1e-12
        assert abs(d[2] - ch["leash/z"][k]) < 1e-12
    t = log.t
    # central differences over ticks without an event in between (events change velocities)
    ev = np.array([e["time"] for e in log.events])
    ok = [k for k in range(1, len(t) - 1) if not np.any((ev > t[k - 1]) & (ev < t[k + 1]))]
    r, th = ch["leash/r"], ch["leash/theta"]
    fd_r = (r[2:] - r[:-2]) / (t[2:] - t[:-2])
    fd_th = (th[2:] - th[:-2]) / (t[2:] - t[:-2])
    ok = np.array(ok)
    assert np.max(np.abs(fd_r[ok - 1] - ch["leash/dr"][ok])) < 2e-4 + 2e-3 * np.abs(ch["leash/dr"]).max()
    assert np.max(np.abs(fd_th[ok - 1] - ch["leash/dtheta"][ok])) < 2e-4 + 2e-3 * np.abs(ch["leash/dtheta"]).max()


def _zero_g(tmp_path_factory, spec_name: str):
    from codegen.library.emit import generate_model
    from codegen.model.spec import load_spec

    d = tmp_path_factory.mktemp(f"g0{spec_name}")
    text = (REPO / f"codegen/robots/{spec_name}.toml").read_text()
    urdf = {"vision60": "vision60", "human": "human"}[spec_name]
    text = text.replace(f'urdf = "../../urdf/{urdf}.urdf"', f'urdf = "{REPO / "urdf" / (urdf + ".urdf")}"\ngravity = 0.0')
    text = text[:text.index("[gait]")].replace(f'name = "{spec_name}"', f'name = "{spec_name}_g0"')
    (d / "g0.toml").write_text(text)
    out = d / "gen"
    generate_model(load_spec(d / "g0.toml"), out)
    spec = importlib.util.spec_from_file_location(f"g0_generated_{spec_name}", out / "__init__.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.load(f"{spec_name}_g0")


def test_newtons_third_law_in_the_coupled_simulation(tmp_path_factory):
    """Gravity off, both agents in flight, the leash baseline acting (r outside the band, theta
    != 0): the dog's head feels -F, the hand +F, so the total linear momentum is conserved."""
    from runtime.controllers import PerAgent
    from runtime.hybrid import graph_from_sequence
    from runtime.leash import Leash, LeashParams
    from runtime.plant import Plant
    from runtime.simulator import SimOptions, Simulator

    dog, hum = _zero_g(tmp_path_factory, "vision60"), _zero_g(tmp_path_factory, "human")
    plants = {a: Plant(a, m, graph_from_sequence(a, [[]], list(m.feet), cycle=False))
              for a, m in (("dog", dog), ("human", hum))}
    leash = Leash(dog, hum, LeashParams(k_r=200.0, c_r=20.0, k_theta=20.0, c_theta=5.0))
    zero = {a: (lambda d, x, F, m=p.m: np.zeros(m)) for a, p in plants.items()}
    sim = Simulator(plants, PerAgent(zero, leash=leash), SimOptions(progress=False))
    rng = np.random.default_rng(3)
    xd = np.zeros(2 * dog.n)
    xd[2] = 1.0
    xd[dog.n:] = 0.1 * rng.normal(size=dog.n)
    xh = np.zeros(2 * hum.n)
    xh[0], xh[1], xh[2] = -1.9, 0.4, 1.2
    xh[hum.n:] = 0.1 * rng.normal(size=hum.n)
    init = {"dog": sim.initial_state("dog", "0:flight", xd), "human": sim.initial_state("human", "0:flight", xh)}
    log = sim.run(init, 0.5)
    assert log.status == "ok"
    Fn = np.linalg.norm(log.F, axis=1)
    assert Fn.min() > 1.0 and np.ptp(log.F[:, 1]) > 0.1  # a real, changing leash force
    P = np.array([dog.momentum(a, b)[0] + hum.momentum(c, d)[0] for a, b, c, d in
                  zip(log.agents["dog"].q, log.agents["dog"].dq, log.agents["human"].q, log.agents["human"].dq)])
    dog_p = np.array([dog.momentum(a, b)[0] for a, b in zip(log.agents["dog"].q, log.agents["dog"].dq)])
    assert np.ptp(dog_p[:, 0]) > 0.1  # each agent's momentum does change
    assert np.max(np.abs(P - P[0])) <= 1e-9 * max(1.0, np.abs(P[0]).max()) + 1e-9


def test_leash_force_enters_both_controllers_consistently():
    """u = s_hat Gamma0 + Gamma1 F for both agents at the logged states, with the logged F (and the
    logged inertia-scale estimate s_hat of an agent that estimates it, runtime/mass_estimate.py);
    and the dog's output accelerations do not depend on F (A Gamma1 + b1 = 0: the feedback cancels it)."""
    from runtime.scenario import build, load_scenario

    sc = load_scenario("leashed")
    sc.safety = None  # the leash baseline alone: the applied torques are the HZD laws' (no QP)
    b = build(sc)
    b.simulator.opt.progress = False
    log = b.simulator.run(b.initial, 0.3)
    for n, ctl in b.controllers.items():
        a = log.agents[n]
        dom = a.domains
        s_hat = log.channels.get(f"mass_scale/{n}")
        for k in range(0, len(log.t) - 1, 37):
            if s_hat is not None:
                ctl.set_mass_scale(float(s_hat[k].item()))
            out = ctl.evaluate(dom[a.domain[k]], a.x[k])
            u = np.clip(out["Gamma0"] + out["Gamma1"] @ log.F[k], -ctl.limit, ctl.limit)
            assert np.allclose(u, a.u[k], atol=1e-9, rtol=0)
            assert np.abs(out["A"] @ out["Gamma1"] + out["b1"]).max() < 1e-8
            assert np.abs(out["b1"]).max() > 1e-3  # F does act on the outputs without the feedback


@pytest.mark.parametrize("table, message", [
    ("r_min = 1.8", "r_min < r_max"),
    ("k_r = -1.0", "key 'k_r': must be a finite number >= 0, got -1"),  # runtime/schema.py messages
    ("F_max = 0.0", "key 'F_max': must be a finite number > 0, got 0"),
    ("stiffness = 3.0", "unknown key(s) ['stiffness']"),
    ("head = \"cat\"", "must name one of the agents"),
    ("k_theta = \"high\"", "key 'k_theta': must be a finite number >= 0, got 'high'"),
])
def test_bad_leash_tables(tmp_path, table, message):
    from runtime.scenario import ScenarioError, build, load_scenario

    p = tmp_path / "bad.toml"
    p.write_text(f'extends = "leashed"\n[leash]\n{table}\n')
    with pytest.raises(ScenarioError, match=None) as exc:
        build(load_scenario(str(p)))
    assert message in str(exc.value) and "[leash]" in str(exc.value)


def test_leash_needs_a_leash_frame(tmp_path):
    """The dog leashed to the dog's own model twice: the hand agent's model feels -F, not +F."""
    from runtime.scenario import ScenarioError, build, load_scenario

    p = tmp_path / "bad.toml"
    p.write_text('extends = "leashed"\n[agents.human]\nmodel = "vision60"\ngait = "vision60_trot"\n'
                 'q0 = { x = -1.6 }\nperturb_q = {}\nfall_height = 0.2\n')
    with pytest.raises(ScenarioError) as exc:
        build(load_scenario(str(p)))
    assert "[leash]" in str(exc.value) and "+F" in str(exc.value)
