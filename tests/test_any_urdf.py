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
