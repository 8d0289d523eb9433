"""The tree builder is general (issue 2): `python -m codegen any.urdf --name NAME` on a tree with
revolute, continuous, prismatic and fixed joints, rpy origins, unaligned axes, branches and
offset inertials gives the same D, H, frames and Jacobians as Pinocchio."""
from __future__ import annotations

import importlib.util
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO
from oracle import Oracle, random_state
from test_codegen_vs_pinocchio import close

URDF = """<?xml version="1.0"?>
<robot name="zoo">
  <link name="base"><inertial><origin xyz="0.1 -0.05 0.02" rpy="0.1 0.2 0.3"/><mass value="3.0"/>
    <inertia ixx="0.05" ixy="0.001" ixz="-0.002" iyy="0.07" iyz="0.003" izz="0.09"/></inertial></link>
  <link name="arm"><inertial><origin xyz="0 0 -0.2"/><mass value="1.2"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.004"/></inertial></link>
  <link name="slider"><inertial><origin xyz="0.05 0 0" rpy="0 0.4 0"/><mass value="0.7"/>
    <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.005"/></inertial></link>
  <link name="wheel"><inertial><mass value="0.5"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.003"/></inertial></link>
  <link name="tool"><inertial><origin xyz="0.03 0.01 0"/><mass value="0.2"/>
    <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0006"/></inertial></link>
  <link name="marker"/>
  <link name="leg"><inertial><origin xyz="0 0 -0.15"/><mass value="0.9"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.002"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0.2 0.1 0.05" rpy="0.3 -0.2 0.5"/><axis xyz="0.3 0.8 -0.5"/>
    <limit lower="-2" upper="2" effort="50" velocity="10"/></joint>
  <joint name="extend" type="prismatic"><parent link="arm"/><child link="slider"/>
    <origin xyz="0 0 -0.4" rpy="0 0.1 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.1" upper="0.2" effort="100" velocity="1"/></joint>
  <joint name="spin" type="continuous"><parent link="slider"/><child link="wheel"/>
    <origin xyz="0.1 0 0" rpy="1.2 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="weld" type="fixed"><parent link="wheel"/><child link="tool"/>
    <origin xyz="0.05 0.02 0.01" rpy="0.1 0.2 -0.3"/></joint>
  <joint name="weld2" type="fixed"><parent link="tool"/><child link="marker"/>
    <origin xyz="0.1 0 0"/></joint>
  <joint name="hip" type="revolute"><parent link="base"/><child link="leg"/>
    <origin xyz="-0.2 0 -0.1"/><axis xyz="0 -1 0"/>
    <limit lower="-1" upper="1" effort="50" velocity="10"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def zoo(tmp_path_factory):
    d = tmp_path_factory.mktemp("zoo")
    (d / "zoo.urdf").write_text(URDF)
    out = d / "gen"
    res = subprocess.run([sys.executable, "-m", "codegen", str(d / "zoo.urdf"), "--name", "zoo", "--out", str(out)],
                         capture_output=True, text=True, cwd=REPO)
    assert res.returncode == 0, res.stderr
    rerun = subprocess.run([sys.executable, "-m", "codegen", str(d / "zoo.urdf"), "--name", "zoo", "--out", str(out)],
                           capture_output=True, text=True, cwd=REPO)
    assert "zoo: up to date" in rerun.stdout  # incremental
    spec = importlib.util.spec_from_file_location("zoo_generated", out / "__init__.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    model = mod.load("zoo")
    frames = {f: {"link": f} for f in model.frames}
    return model, Oracle(d / "zoo.urdf", model.coordinates, frames)


def test_zoo_structure(zoo):
    model, _ = zoo
    assert model.coordinates == ["x", "y", "z", "yaw", "pitch", "roll", "shoulder", "extend", "spin", "hip"]
    assert set(model.frames) == {"base", "arm", "slider", "wheel", "tool", "marker", "leg"}
    assert model.mass == pytest.approx(6.5)
    assert np.isinf(model.upper[model.coordinate_index("spin")])  # continuous: no limits


def test_zoo_against_pinocchio(zoo, rng):
    model, ora = zoo
    for _ in range(50):
        q, dq = random_state(model, rng)
        close(model.mass_matrix(q), ora.D(q))
        close(model.bias_forces(q, dq), ora.H(q, dq))
        J = model.function("frame_jacobians")(q)
        A = model.function("frame_dJdq")(q, dq)
        P = model.frame_positions(q)
        for k, name in enumerate(model.frames):
            p, R, Jo, a = ora.point(name, q, dq)
            close(P[:, k], p)
            close(model.frame_rotation(name, q), R)
            close(J[3 * k:3 * k + 3], Jo)
            close(A[:, k], a)
        c, Jc = ora.com(q)
        close(model.center_of_mass(q), c)
        close(model.com_jacobian(q), Jc)


# A two-axis hip whose intermediate link has no <inertial> (massless, as in Pinocchio), a knee and
# two mimic joints: `foot` follows `knee` with multiplier -0.5 and offset 0.2 (revolute), `toe`
# follows `foot` (a chain, prismatic, multiplier 2 offset -0.01) -- so toe = -knee + 0.39 m.
HIP = """<?xml version="1.0"?>
<robot name="hip">
  <link name="pelvis"><inertial><mass value="4.0"/>
    <inertia ixx="0.04" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.06"/></inertial></link>
  <link name="hip_link"/>
  <link name="thigh"><inertial><origin xyz="0 0 -0.2"/><mass value="1.5"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.003"/></inertial></link>
  <link name="shank"><inertial><origin xyz="0 0 -0.2"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/></inertial></link>
  <link name="foot"><inertial><origin xyz="0.05 0 0"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial></link>
  <link name="toe"><inertial><mass value="0.1"/>
    <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial></link>
  <joint name="hip_roll" type="revolute"><parent link="pelvis"/><child link="hip_link"/>
    <origin xyz="0 0.1 -0.1"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="50" velocity="10"/></joint>
  <joint name="hip_pitch" type="revolute"><parent link="hip_link"/><child link="thigh"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="50" velocity="10"/></joint>
  <joint name="knee" type="revolute"><parent link="thigh"/><child link="shank"/>
    <origin xyz="0 0 -0.4"/><axis xyz="0 1 0"/><limit lower="-2" upper="0" effort="50" velocity="10"/></joint>
  <joint name="ankle" type="revolute"><parent link="shank"/><child link="foot"/>
    <origin xyz="0 0 -0.4"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="50" velocity="10"/>
    <mimic joint="knee" multiplier="-0.5" offset="0.2"/></joint>
  <joint name="toe_slide" type="prismatic"><parent link="foot"/><child link="toe"/>
    <origin xyz="0.1 0 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="50" velocity="10"/>
    <mimic joint="ankle" multiplier="2" offset="-0.01"/></joint>
</robot>
"""

PENDULUM = """<?xml version="1.0"?>
<robot name="pendulum">
  <link name="world"/>
  <link name="rod"><inertial><origin xyz="0 0 -0.5"/><mass value="2.0"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.001"/></inertial></link>
  <joint name="swing" type="continuous"><parent link="world"/><child link="rod"/>
    <origin xyz="0 0 1"/><axis xyz="0 1 0"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """hip (floating base, massless link, mimic chain) and pendulum (fixed base, n = 1, a spec
    with one named frame: the one-column outputs of issue 14)."""
    from codegen.library.emit import generate_model
    from codegen.model.spec import load_spec

    d = tmp_path_factory.mktemp("small")
    (d / "hip.urdf").write_text(HIP)
    (d / "pendulum.urdf").write_text(PENDULUM)
    (d / "pendulum.toml").write_text('urdf = "pendulum.urdf"\nfixed_base = true\n'
                                     '[frames.tip]\nlink = "rod"\noffset = [0, 0, -1]\n')
    out = d / "gen"
    res = subprocess.run([sys.executable, "-m", "codegen", str(d / "hip.urdf"), "--out", str(out)],
                         capture_output=True, text=True, cwd=REPO)
    assert res.returncode == 0, res.stderr
    spec = load_spec(d / "pendulum.toml")
    spec.extra_sets = [()]
    generate_model(spec, out, jobs=2)
    mspec = importlib.util.spec_from_file_location("small_generated", out / "__init__.py")
    mod = importlib.util.module_from_spec(mspec)
    mspec.loader.exec_module(mod)
    return {name: mod.load(name) for name in ("hip", "pendulum")}, d


def test_massless_link_and_mimic_chain_against_pinocchio(small, rng):
    models, d = small
    model = models["hip"]
    assert model.coordinates[6:] == ["hip_roll", "hip_pitch", "knee"]
    assert model.mimic["toe_slide"] == {"joint": "knee", "multiplier": -1.0, "offset": pytest.approx(0.39)}
    ora = Oracle(d / "hip.urdf", model.coordinates, model.info["frame_defs"], True, model.mimic)
    for _ in range(20):
        q, dq = random_state(model, rng)
        close(model.mass_matrix(q), ora.D(q))
        close(model.bias_forces(q, dq), ora.H(q, dq))
        P = model.frame_positions(q)
        J = model.function("frame_jacobians")(q)
        A = model.function("frame_dJdq")(q, dq)
        for k, name in enumerate(model.frames):
            p, R, Jo, a = ora.point(name, q, dq)
            close(P[:, k], p)
            close(J[3 * k:3 * k + 3], Jo)
            close(A[:, k], a)
    # the toe slides by -knee + 0.39 m along the foot: at knee = 0 it sits 0.39 m ahead of its joint
    q = np.zeros(model.n)
    foot, toe = model.frame_position("foot", q), model.frame_position("toe", q)
    R_foot = model.frame_rotation("foot", q)
    assert np.allclose(R_foot.T @ (toe - foot), [0.1 + 0.39, 0, 0], atol=1e-12)


def test_one_frame_and_one_coordinate_keep_their_shapes(small):
    """A fixed-base pendulum with one coordinate and one named frame: D is 1 x 1, the frame
    accessors work (they indexed a column of an output squeezed to shape (3,) before)."""
    models, _ = small
    model = models["pendulum"]
    assert not model.floating_base and model.coordinates == ["swing"] and model.frames == ["tip"]
    q = np.array([0.3])
    D = model.mass_matrix(q)
    assert D.shape == (1, 1)
    # rod: 2 kg, COM 0.5 m below the axis, Iyy 0.1 about the COM: D = 0.1 + 2 * 0.25
    assert D[0, 0] == pytest.approx(0.6, rel=1e-12)
    p = model.frame_position("tip", q)
    assert p.shape == (3,) and np.allclose(p, [-np.sin(0.3), 0.0, 1.0 - np.cos(0.3)], atol=1e-12)
    J = model.frame_jacobian("tip", q)
    assert J.shape == (3, 1) and np.allclose(J[:, 0], [-np.cos(0.3), 0.0, np.sin(0.3)], atol=1e-12)
    assert model.frame_dJdq("tip", q, np.array([2.0])).shape == (3,)
    assert model.com_jacobian(q).shape == (3, 1)
    # gravity torque of the rod about the axis: m g l sin(q)
    assert model.gravity_forces(q)[0] == pytest.approx(2.0 * 9.81 * 0.5 * np.sin(0.3), rel=1e-12)
    ddq, lam = model.dynamics("flight", q, np.zeros(1), np.zeros(1))
    assert ddq[0] == pytest.approx(-2.0 * 9.81 * 0.5 * np.sin(0.3) / 0.6, rel=1e-12)
