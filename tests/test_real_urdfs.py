"""Published robot descriptions (issue 14, "Must show"): three quadrupeds, a humanoid, a hand, a
fixed-base arm and an arm with a gripper whose fingers are mimic joints, built by the same
`python -m codegen` path a user takes (tests/data/urdf/README.md lists sources and licences).
Each matches Pinocchio at random states to 1e-9 relative to the size of the quantity (D,
H = C dq + G, G, frame positions, rotations, Jacobians, dJ dq, COM, energy), or stops with a
one-line error naming the element."""
from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import REPO
from oracle import Oracle, random_state

from codegen.library.emit import generate_model
from codegen.model.errors import ModelError
from codegen.model.spec import RobotSpec
from codegen.model.urdf import build_tree

DATA = REPO / "tests" / "data" / "urdf"
TOL = 1e-9
N_STATES = 12
# model name -> (URDF, fixed base)
ROBOTS = {
    "go1": ("go1.urdf", False),
    "anymal_c": ("anymal_c.urdf", False),
    "hyq": ("hyq.urdf", False),
    "g1": ("g1.urdf", False),
    "allegro": ("allegro.urdf", True),
    "ur5": ("ur5.urdf", True),
    "ur5_continuous": ("ur5_continuous.urdf", True),  # the same arm with every joint continuous
    "ur5_robotiq85": ("ur5_robotiq85.urdf", True),
}


def rel_err(a, b) -> float:
    """max |a - b| relative to the largest |b| (so that a hand's 1e-6 kg m^2 entries count)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.abs(a - b).max(initial=0.0) / max(np.abs(b).max(initial=0.0), 1e-300))


@pytest.fixture(scope="session")
def real(tmp_path_factory):
    """All robots generated once per session into a temporary folder: name -> (model, oracle)."""
    d = tmp_path_factory.mktemp("real_urdfs")
    text = (DATA / "ur5.urdf").read_text()
    (d / "ur5_continuous.urdf").write_text(re.sub(r'type="revolute"', 'type="continuous"', text))
    out = d / "gen"
    for name, (file, fixed) in ROBOTS.items():
        path = d / file if (d / file).exists() else DATA / file
        spec = RobotSpec(name=name, urdf=path, extra_sets=[()], fixed_base=fixed)
        generate_model(spec, out, jobs=2)
    spec_ = importlib.util.spec_from_file_location("real_generated", out / "__init__.py")
    mod = importlib.util.module_from_spec(spec_)
    spec_.loader.exec_module(mod)
    models = {}
    for name, (file, fixed) in ROBOTS.items():
        m = mod.load(name)
        path = d / file if (d / file).exists() else DATA / file
        models[name] = (m, Oracle(path, m.coordinates, m.info["frame_defs"], m.floating_base, m.mimic))
    return models


@pytest.mark.parametrize("name", list(ROBOTS))
def test_matches_pinocchio(real, name, rng):
    model, ora = real[name]
    assert model.floating_base == (not ROBOTS[name][1])
    assert model.mass == pytest.approx(ora.total_mass(), rel=1e-12)
    worst = {}
    for _ in range(N_STATES):
        q, dq = random_state(model, rng)
        checks = {"D": (model.mass_matrix(q), ora.D(q)), "H": (model.bias_forces(q, dq), ora.H(q, dq)),
                  "G": (model.gravity_forces(q), ora.G(q))}
        P = model.frame_positions(q)
        J = model.function("frame_jacobians")(q)
        A = model.function("frame_dJdq")(q, dq)
        pts = [ora.point(f, q, dq) for f in model.frames]
        checks["positions"] = (P, np.column_stack([p for p, _, _, _ in pts]))
        checks["rotations"] = (model.function("frame_rotations")(q), np.hstack([R for _, R, _, _ in pts]))
        checks["jacobians"] = (J, np.vstack([Jo for _, _, Jo, _ in pts]))
        checks["dJdq"] = (A, np.column_stack([a for _, _, _, a in pts]))
        c, Jc = ora.com(q)
        checks["com"] = (model.center_of_mass(q), c)
        checks["com_jacobian"] = (model.com_jacobian(q), Jc)
        T, V = model.energy(q, dq)
        checks["energy"] = (np.array([T, V]), np.array(ora.energy(q, dq)))
        for key, (a, b) in checks.items():
            worst[key] = max(worst.get(key, 0.0), rel_err(a, b))
    bad = {k: v for k, v in worst.items() if v > TOL}
    assert not bad, f"{name}: relative errors above {TOL}: {bad}"


def test_continuous_joints_have_no_limits_and_wrap(real):
    model, _ = real["ur5_continuous"]
    assert np.all(np.isinf(model.lower)) and np.all(np.isinf(model.upper))
    q = np.linspace(-1.0, 1.0, model.n)
    assert np.allclose(model.mass_matrix(q + 2 * np.pi), model.mass_matrix(q), atol=1e-12)


def test_mimic_joints_are_not_coordinates(real):
    """The gripper's five mimic joints follow finger_joint: 7 coordinates, the fingers move by
    multiplier * q_finger, and Pinocchio's own mimic model gives the same D and H."""
    model, _ = real["ur5_robotiq85"]
    assert model.n == 7 and model.coordinates[-1] == "finger_joint"
    assert set(model.mimic) == {"left_inner_finger_joint", "left_inner_knuckle_joint", "right_inner_knuckle_joint",
                                "right_outer_knuckle_joint", "right_inner_finger_joint"}
    assert {v["multiplier"] for v in model.mimic.values()} == {1.0, -1.0}
    pm = pin.buildModelFromUrdf(str(DATA / "ur5_robotiq85.urdf"), mimic=True)
    pd = pm.createData()
    idx = [pm.joints[pm.getJointId(c)].idx_v for c in model.coordinates]
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, dq = random_state(model, rng)
        qp, vp = np.zeros(pm.nq), np.zeros(pm.nv)
        qp[idx], vp[idx] = q, dq
        M = pin.crba(pm, pd, qp)
        M = np.triu(M) + np.triu(M, 1).T
        assert rel_err(model.mass_matrix(q), M[np.ix_(idx, idx)]) < TOL
        assert rel_err(model.bias_forces(q, dq), pin.nonLinearEffects(pm, pd, qp, vp)[idx]) < TOL
    # closing the gripper moves the left pad toward the right one
    q0 = np.zeros(model.n)
    q1 = q0.copy()
    q1[-1] = 0.7
    gap = [np.linalg.norm(model.frame_position("left_inner_finger_pad", q) - model.frame_position(
        "right_inner_finger_pad", q)) for q in (q0, q1)]
    assert gap[1] < gap[0] - 0.03


def test_humanoid_size(real):
    model, _ = real["g1"]
    assert model.n == 35 and model.m == 29  # 29 joints on a floating base
    assert "left_rubber_hand" in model.frames


def test_fixed_base_arm_has_no_base_coordinates(real):
    model, ora = real["ur5"]
    assert model.coordinates == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                                 "wrist_2_joint", "wrist_3_joint"]
    assert np.array_equal(model.input_matrix(), np.eye(6))
    assert model.info["fixed_mass"] == pytest.approx(4.0)  # base_link stays in the world
    # the arm held still: zero acceleration needs exactly the gravity torques
    q = np.array([0.3, -1.0, 1.2, 0.1, 0.4, -0.2])
    ddq, lam = model.dynamics("flight", q, np.zeros(6), ora.G(q))
    assert np.abs(ddq).max() < 1e-9 and lam.size == 0


def test_inertia_warnings_name_the_link_and_strict_makes_them_errors():
    """go1's virtual 'base' link (moments -2e-22, 9e-23, 3e-6) and ANYmal C's camera links are
    impossible on their own but lumped into the trunk: a warning; --strict-inertia: an error."""
    tree = build_tree(DATA / "go1.urdf")
    assert len(tree.warnings) == 1 and "link 'base'" in tree.warnings[0] and "triangle" in tree.warnings[0]
    assert "the floating base" in tree.warnings[0]
    warned = {re.match(r"link '([^']+)'", w).group(1) for w in build_tree(DATA / "anymal_c.urdf").warnings}
    assert warned == {"depth_camera_front_camera", "depth_camera_rear_camera", "depth_camera_left_camera",
                      "depth_camera_right_camera", "hatch"}
    with pytest.raises(ModelError, match=r"go1.urdf: link .base.: principal moments .*--strict-inertia"):
        build_tree(DATA / "go1.urdf", strict_inertia=True)


def test_impossible_lumped_body_is_an_error(tmp_path):
    text = (DATA / "go1.urdf").read_text()
    # FR calf: ixx 0.0011 -> -0.02 kg m^2
    bad = text.replace('ixx="0.001088793059"', 'ixx="-0.02"', 1)
    assert bad != text
    p = tmp_path / "go1_bad.urdf"
    p.write_text(bad)
    with pytest.raises(ModelError) as e:
        build_tree(p)
    msg = str(e.value)
    assert "moved by joint 'FR_calf_joint'" in msg and "negative principal moment" in msg
    assert "'FR_calf'" in msg and "fix the <inertial>" in msg and "\n" not in msg


def test_codegen_cli_prints_warnings_and_cost(tmp_path):
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "codegen", str(DATA / "ur5.urdf"), "--fixed-base", "--out",
                          str(tmp_path / "gen")], capture_output=True, text=True, cwd=REPO)
    assert res.returncode == 0, res.stderr
    assert re.search(r"codegen cost:.*\n\s+ur5\s+6\s+0\s+11\s+\d+", res.stdout)
    res = subprocess.run([sys.executable, "-m", "codegen", str(DATA / "hyq.urdf"), "--strict-inertia", "--out",
                          str(tmp_path / "gen")], capture_output=True, text=True, cwd=REPO)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("codegen: error:") and "link 'base_link'" in lines[0]


def test_data_files_keep_their_source_line():
    for f in sorted(DATA.glob("*.urdf")):
        head = f.read_text()[:600]
        assert "Source: github.com/" in head, f.name
    assert sum(p.stat().st_size for p in DATA.iterdir()) < 1_000_000
    assert Path(DATA / "README.md").exists()


def test_runtime_refuses_a_fixed_base_model_clearly(real, monkeypatch):
    """Scenarios, poses and the simulator assume a floating base: a fixed-base model is refused
    with one line saying so, instead of indexing base coordinates it does not have."""
    from runtime import scenario as scen
    from runtime.poses import standing_pose

    model, _ = real["ur5"]
    monkeypatch.setattr(scen, "load_model", lambda name: model)
    sc = scen.parse_scenario({"agents": {"arm": {"model": "ur5", "sequence": [[]]}}}, "arm_test", "arm.toml")
    with pytest.raises(scen.ScenarioError, match=r"^arm.toml \[agents.arm\]: model 'ur5' has a fixed base; "
                                                 r"scenarios simulate floating-base"):
        scen.build(sc)
    with pytest.raises(ValueError, match="a standing pose needs a floating base"):
        standing_pose(model, 0.5)
