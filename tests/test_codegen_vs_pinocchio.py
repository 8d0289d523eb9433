"""Every generated quantity against Pinocchio built independently from the same URDF
(issue 2, "Must show"): 50 random states within the joint limits per model."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import oracle_for
from oracle import random_state

N_STATES = 50
TOL = 1e-9  # |generated - pinocchio| <= TOL * (1 + |pinocchio|)


def close(a, b, tol=TOL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (a.shape, b.shape)
    err = np.abs(a - b) / (1.0 + np.abs(b))
    assert err.max(initial=0.0) <= tol, f"max scaled error {err.max():.3g}"
    return err.max(initial=0.0)


@pytest.fixture(params=["vision60", "human"], scope="module")
def pair(request):
    import generated

    model = generated.load(request.param)
    return model, oracle_for(model)


def test_oracle_is_the_same_robot(pair):
    model, ora = pair
    assert ora.total_mass() == pytest.approx(model.mass, rel=1e-12)
    assert model.coordinates[:6] == ["x", "y", "z", "yaw", "pitch", "roll"]


def test_mass_matrix_bias_gravity(pair, rng):
    model, ora = pair
    for _ in range(N_STATES):
        q, dq = random_state(model, rng)
        close(model.mass_matrix(q), ora.D(q))
        close(model.bias_forces(q, dq), ora.H(q, dq))
        close(model.gravity_forces(q), ora.G(q))


def test_input_matrix(pair):
    model, _ = pair
    B = model.input_matrix()
    assert B.shape == (model.n, model.m)
    assert np.array_equal(B, np.vstack([np.zeros((6, model.m)), np.eye(model.m)]))


def test_frames_positions_rotations_jacobians_dJdq(pair, rng):
    model, ora = pair
    for _ in range(N_STATES):
        q, dq = random_state(model, rng)
        P = model.frame_positions(q)
        Jall = model.function("frame_jacobians")(q)
        Aall = model.function("frame_dJdq")(q, dq)
        Rall = model.function("frame_rotations")(q)
        for k, name in enumerate(model.frames):
            p, R, J, a = ora.point(name, q, dq)
            close(P[:, k], p)
            close(Rall[:, 3 * k:3 * k + 3], R)
            close(Jall[3 * k:3 * k + 3], J)
            close(Aall[:, k], a)
        # the per-frame accessors slice the same data
        name = model.frames[-1]
        assert np.array_equal(model.frame_jacobian(name, q), Jall[-3:])
        assert np.array_equal(model.frame_position(name, q), P[:, -1])


def test_center_of_mass(pair, rng):
    model, ora = pair
    for _ in range(N_STATES):
        q, _ = random_state(model, rng)
        c, Jc = ora.com(q)
        close(model.center_of_mass(q), c)
        close(model.com_jacobian(q), Jc)


def test_energy_and_momentum(pair, rng):
    model, ora = pair
    for _ in range(N_STATES):
        q, dq = random_state(model, rng)
        T, V = model.energy(q, dq)
        To, Vo = ora.energy(q, dq)
        close(T, To)
        close(V, Vo)
        p, L = model.momentum(q, dq)
        po, Lo = ora.momentum(q, dq)
        close(p, po)
        close(L, Lo)


def test_constrained_dynamics_against_kkt(pair, rng):
    """eq. EL_equations / coupled_dyn: (ddq, lambda) equal a KKT solve on Pinocchio's terms,
    with the leash force entering as sign * J_leash^T F; contact accelerations vanish."""
    model, ora = pair
    leash = model.leash
    for cset, feet in model.contact_sets.items():
        points = [model.feet[f] for f in feet]
        for _ in range(N_STATES // 5):
            q, dq = random_state(model, rng)
            u = rng.uniform(-20, 20, model.m)
            F = rng.uniform(-30, 30, 3)
            ddq, lam = model.dynamics(cset, q, dq, u, F)
            tau = model.input_matrix() @ u
            if leash:
                _, _, Jl, _ = ora.point(leash["frame"], q, dq)
                tau = tau + leash["sign"] * Jl.T @ F
            ddq_o, lam_o = ora.kkt_dynamics(points, q, dq, tau)
            close(ddq, ddq_o, 1e-8)
            close(lam, lam_o, 1e-8)
            J, a = ora.stacked(points, q, dq)
            if points:
                assert np.abs(J @ ddq + a).max() <= 1e-8 * (1 + np.abs(a).max())


def test_impact_maps(pair, rng):
    """eq. impact: post-impact contact velocity is zero, velocities and impulses equal
    Pinocchio's impulseDynamics, and the impact does not create kinetic energy."""
    model, ora = pair
    for cset, feet in model.contact_sets.items():
        if not feet:
            continue
        points = [model.feet[f] for f in feet]
        for _ in range(N_STATES // 5):
            q, dq = random_state(model, rng)
            dq_plus, imp = model.impact(cset, q, dq)
            J, _ = ora.stacked(points, q, dq)
            assert np.abs(J @ dq_plus).max() <= 1e-10 * (1 + np.abs(dq).max())
            dq_o, imp_o = ora.impulse_dynamics(points, q, dq)
            close(dq_plus, dq_o, 1e-8)
            close(imp, imp_o, 1e-8)
            D = ora.D(q)
            assert dq_plus @ D @ dq_plus <= dq @ D @ dq + 1e-9
