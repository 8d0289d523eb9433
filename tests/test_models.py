"""Model sanity (issue 2): masses, standing COM, physically valid inertias, named frames."""
from __future__ import annotations

import numpy as np
import pytest
import yourdfpy
from conftest import REPO

from codegen.model.urdf import build_tree


def test_dog_mass(dog):
    assert dog.mass == pytest.approx(26.9, abs=1e-9)
    assert dog.n == 18 and dog.m == 12


def test_human_mass_and_standing_com(human):
    assert human.mass == pytest.approx(75.0, abs=1e-9)
    assert human.n == 12 and human.m == 6
    q = np.zeros(human.n)
    feet = human.frame_position("R_foot", q)
    q[2] = -feet[2]  # put the soles on the ground
    assert human.frame_position("L_foot", q)[2] == pytest.approx(0.0, abs=1e-12)
    com = human.center_of_mass(q)
    assert 1.00 <= com[2] <= 1.03
    assert q[2] == pytest.approx(0.9275, abs=1e-9)  # Winter: hip at 0.530 H


@pytest.mark.parametrize("urdf", ["vision60.urdf", "human.urdf"])
def test_every_urdf_inertia_is_physical(urdf):
    """Read independently with yourdfpy: positive masses, positive principal moments that satisfy
    the triangle inequality (any real body), for every link that has mass."""
    robot = yourdfpy.URDF.load(str(REPO / "urdf" / urdf), build_scene_graph=False, load_meshes=False).robot
    massive = 0
    for link in robot.links:
        if link.inertial is None or not link.inertial.mass:
            continue
        massive += 1
        ev = np.linalg.eigvalsh(link.inertial.inertia)
        assert link.inertial.mass > 0
        assert ev.min() > 0, link.name
        assert ev[0] + ev[1] >= ev[2], link.name
    assert massive >= 5


def test_vision60_inertial_fixes():
    """DESIGN section 3: thigh and shank COM mid-segment, shank inertia long axis along x."""
    robot = yourdfpy.URDF.load(str(REPO / "urdf" / "vision60.urdf"), build_scene_graph=False, load_meshes=False).robot
    links = {l.name: l for l in robot.links}
    for leg in ("FL", "FR", "HL", "HR"):
        thigh, shank = links[f"{leg}_thigh"].inertial, links[f"{leg}_shank"].inertial
        assert thigh.origin[0, 3] == pytest.approx(-0.125)
        assert shank.origin[0, 3] == pytest.approx(0.14)
        I = shank.inertia
        assert I[0, 0] < I[1, 1] == I[2, 2]  # rod along x
    tree = build_tree(REPO / "urdf" / "vision60.urdf")
    assert tree.total_mass == pytest.approx(26.9)


def test_named_frames(dog, human):
    for leg in ("FL", "FR", "HL", "HR"):
        assert f"{leg}_foot" in dog.frames and f"{leg}_hip" in dog.frames
    assert {"head", "torso"} <= set(dog.frames)
    assert {"R_foot", "L_foot", "R_hip", "L_hip", "hand", "torso"} <= set(human.frames)
    q = np.zeros(dog.n)
    # head at the front face of the body, hips at the ab/ad joints, feet 3 cm below the toe centres
    assert np.allclose(dog.frame_position("head", q), [0.44, 0, 0])
    assert np.allclose(dog.frame_position("FL_hip", q), [0.325, 0.1575, 0])
    assert np.allclose(dog.frame_position("HR_hip", q), [-0.325, -0.1575, 0])
    toe = np.array([0.325 - 0.25 + 0.28, 0.1575 + 0.068, -0.0461])
    assert np.allclose(dog.frame_position("FL_foot", q), toe + [0, 0, -0.03])
    assert dog.leash == {"frame": "head", "sign": -1.0}
    assert human.leash == {"frame": "hand", "sign": 1.0}
