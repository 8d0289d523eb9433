"""Bad input gets a clear error naming the file and the link / joint at fault (issue 2)."""
from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

import generated
from codegen.model.errors import ModelError
from codegen.model.spec import load_spec
from codegen.model.urdf import build_tree

LINK = '<link name="{0}"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>'


def joint(name, parent, child, jtype="revolute"):
    lim = '<limit lower="-1" upper="1" effort="10" velocity="10"/>' if jtype in ("revolute", "prismatic") else ""
    return (f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
            f'<axis xyz="0 1 0"/>{lim}</joint>')


def urdf(tmp_path, body: str, name="bad.urdf"):
    p = tmp_path / name
    p.write_text(f'<?xml version="1.0"?><robot name="r">{body}</robot>')
    return p


def error_of(path) -> str:
    with pytest.raises(ModelError) as e:
        build_tree(path)
    assert str(path) in str(e.value)
    return str(e.value)


def test_unparseable(tmp_path):
    p = tmp_path / "broken.urdf"
    p.write_text("<robot name='r'><link name='a'></robot")
    assert "not a valid URDF" in error_of(p)


def test_missing_file(tmp_path):
    assert "file not found" in error_of(tmp_path / "nope.urdf")


def test_loop(tmp_path):
    p = urdf(tmp_path, LINK.format("a") + LINK.format("b") + LINK.format("c")
             + joint("j1", "a", "b") + joint("j2", "b", "c") + joint("j3", "a", "c"))
    msg = error_of(p)
    assert "loop" in msg and "'c'" in msg and "j3" in msg


def test_disconnected_link(tmp_path):
    p = urdf(tmp_path, LINK.format("a") + LINK.format("b") + LINK.format("island") + joint("j1", "a", "b"))
    msg = error_of(p)
    assert "not connected" in msg and "island" in msg


def test_unsupported_joint_type(tmp_path):
    p = urdf(tmp_path, LINK.format("a") + LINK.format("b") + joint("wobble", "a", "b", "planar"))
    msg = error_of(p)
    assert "wobble" in msg and "unsupported type 'planar'" in msg


def test_missing_inertial_singular_mass_matrix(tmp_path):
    """A moving link without <inertial> is massless (as in Pinocchio); when nothing below its
    joint has inertia the mass matrix is singular, and the error names the coordinate and link."""
    p = urdf(tmp_path, LINK.format("a") + '<link name="ghost"/>' + joint("j1", "a", "ghost"))
    msg = error_of(p)
    assert "'ghost'" in msg and "without <inertial>" in msg and "coordinate 'j1' carries no inertia" in msg
    assert "singular" in msg


def test_unphysical_inertia(tmp_path):
    bad = ('<link name="b"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.5" '
           'ixy="0" ixz="0" iyz="0"/></inertial></link>')
    p = urdf(tmp_path, LINK.format("a") + bad + joint("j1", "a", "b"))
    assert "triangle inequality" in error_of(p)


def test_unknown_joint_link(tmp_path):
    p = urdf(tmp_path, LINK.format("a") + joint("j1", "a", "nowhere"))
    assert "unknown link 'nowhere'" in error_of(p)


def test_spec_unknown_key(tmp_path):
    s = tmp_path / "r.toml"
    s.write_text(f'urdf = "{REPO / "urdf/human.urdf"}"\nlegs = 2\n')
    with pytest.raises(ModelError, match=r"unknown key\(s\) \['legs'\].*valid keys"):
        load_spec(s)


def test_cli_reports_error_and_exit_code(tmp_path):
    p = urdf(tmp_path, LINK.format("a") + LINK.format("b") + joint("wobble", "a", "b", "floating"))
    res = subprocess.run([sys.executable, "-m", "codegen", str(p), "--name", "x", "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, cwd=REPO)
    assert res.returncode == 2
    assert "codegen: error:" in res.stderr and "wobble" in res.stderr and "floating" in res.stderr


def test_unknown_frame_and_contact_set(dog):
    with pytest.raises(generated.UnknownName, match=r"no frame 'nose'.*frames: \['FL_foot'"):
        dog.frame_position("nose", np.zeros(dog.n))
    with pytest.raises(generated.UnknownName, match="contact sets"):
        dog.dynamics("FL_FR", np.zeros(18), np.zeros(18), np.zeros(12))
    with pytest.raises(generated.UnknownName, match="no foot 'XX'"):
        dog.contact_set(["FL", "XX"])
    with pytest.raises(generated.UnknownName, match="generated models"):
        generated.load("cat")


def test_wrong_shapes(dog):
    with pytest.raises(ValueError, match=r"mass_matrix: input 'q' must have shape \(18,\), got \(17,\)"):
        dog.mass_matrix(np.zeros(17))
    with pytest.raises(ValueError, match=r"input 'dq' must have shape \(18,\), got \(\)"):
        dog.bias_forces(np.zeros(18), 0.0)
    with pytest.raises(TypeError, match="takes 2 arguments"):
        dog.function("bias_forces")(np.zeros(18))
    with pytest.raises(TypeError, match="array of numbers"):
        dog.mass_matrix(["a"] * 18)
    # lists and column vectors of the right size are accepted
    assert np.allclose(dog.mass_matrix([0.0] * 18), dog.mass_matrix(np.zeros((18, 1))))


def _wrapper_in(tmp_path, with_manifest: dict | None):
    d = tmp_path / "gen"
    d.mkdir()
    shutil.copy(REPO / "generated" / "__init__.py", d / "__init__.py")
    if with_manifest is not None:
        (d / "manifest.json").write_text(json.dumps(with_manifest))
    spec = importlib.util.spec_from_file_location(f"gen_{tmp_path.name}", d / "__init__.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_call_before_codegen_says_make_codegen(tmp_path):
    mod = _wrapper_in(tmp_path, None)
    with pytest.raises(mod.GeneratedLibraryMissing, match="run `make codegen`"):
        mod.load("vision60")
    assert mod.available() == []


def test_missing_library_says_make_codegen(tmp_path):
    info = json.loads((REPO / "generated" / "manifest.json").read_text())
    mod = _wrapper_in(tmp_path, info)  # manifest but no .so next to it
    with pytest.raises(mod.GeneratedLibraryMissing, match="libvision60.so not found: run `make codegen`"):
        mod.load("vision60")


def test_committed_wrapper_is_generator_output():
    """generated/__init__.py is written by codegen, never by hand."""
    from codegen.library.emit import wrapper_text

    assert (REPO / "generated" / "__init__.py").read_text() == wrapper_text()


def test_xacro_file_says_expand_it_first(tmp_path):
    """An unexpanded xacro file used to give `not a valid URDF: KeyError: 'name'`."""
    p = tmp_path / "arm.urdf.xacro"
    p.write_text('<?xml version="1.0"?><robot xmlns:xacro="http://www.ros.org/wiki/xacro">'
                 '<xacro:macro name="leg" params="side"><link name="${side}_leg"/></xacro:macro>'
                 '<xacro:leg side="left"/></robot>')
    msg = error_of(p)
    assert "xacro file" in msg and "expand it first" in msg and "xacro arm.urdf.xacro > robot.urdf" in msg
    res = subprocess.run([sys.executable, "-m", "codegen", str(p), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, cwd=REPO)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "expand it first" in res.stderr


def test_expanded_file_with_xacro_namespace_is_fine(tmp_path):
    """Published expanded URDFs keep xmlns:xacro on <robot>; only xacro elements or ${...} count."""
    p = tmp_path / "ok.urdf"
    p.write_text(f'<?xml version="1.0"?><robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">'
                 f'{LINK.format("a")}{LINK.format("b")}{joint("j1", "a", "b")}</robot>')
    assert build_tree(p).coordinates[-1] == "j1"


@pytest.mark.parametrize("body, expected", [
    ('<robot>' + LINK.format("a") + '</robot>', "the <robot> element has no name attribute"),
    ('<robot name="r"><link/></robot>', "<link> number 1 has no name attribute"),
    ('<robot name="r">' + LINK.format("a") + LINK.format("b")
     + '<joint name="j1" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 zero 0"/></joint></robot>',
     "joint 'j1' <origin>: xyz=\"0 zero 0\" is not a list of numbers"),
    ('<robot name="r">' + LINK.format("a") + LINK.format("b")
     + '<joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1"/></joint></robot>',
     "joint 'j1' <axis>: xyz=\"0 1\" needs 3 numbers, got 2"),
    ('<robot name="r">' + LINK.format("a") + LINK.format("b")
     + '<joint name="j1" type="revolute"><parent link="a"/></joint></robot>', "joint 'j1' has no <child link="),
    ('<robot name="r">' + LINK.format("a") + LINK.format("b")
     + '<joint name="j1" type="revolute"><parent link="a"/><child link="b"/><limit lower="low"/></joint></robot>',
     "joint 'j1' <limit>: lower=\"low\" is not a number"),
    ('<robot name="r"><link name="a"><inertial><mass value="heavy"/></inertial></link></robot>',
     "link 'a' <inertial> <mass>: value=\"heavy\" is not a number"),
    ('<robot name="r"><link name="a"><inertial><mass value="1"/><inertia ixx="nan" iyy="1" izz="1" ixy="0" '
     'ixz="0" iyz="0"/></inertial></link></robot>', "link 'a' <inertial> <inertia>: ixx=\"nan\" is not finite"),
    ('<robot name="r">' + LINK.format("a") + LINK.format("b") + joint("j1", "a", "b").replace(
        "</joint>", '<mimic joint="nobody"/></joint>') + '</robot>',
     "joint 'j1' <mimic joint=\"nobody\">: there is no joint 'nobody'"),
    ('<robot name="r">' + LINK.format("a") + LINK.format("b") + LINK.format("c")
     + joint("j1", "a", "b").replace("</joint>", '<mimic joint="j2"/></joint>')
     + joint("j2", "b", "c").replace("</joint>", '<mimic joint="j1"/></joint>') + '</robot>', "form a loop"),
])
def test_malformed_urdf_names_the_element(tmp_path, body, expected):
    p = tmp_path / "bad.urdf"
    p.write_text('<?xml version="1.0"?>' + body)
    msg = error_of(p)
    assert expected in msg, msg
    assert "\n" not in msg and "KeyError" not in msg and "Traceback" not in msg


def test_unphysical_lumped_body_still_an_error_and_strict_inertia(tmp_path):
    """A link with a tiny violation (1e-4 of its largest moment) warns; --strict-inertia: error."""
    tiny = ('<link name="b"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.20002" '
            'ixy="0" ixz="0" iyz="0"/></inertial></link>')
    p = urdf(tmp_path, LINK.format("a") + tiny + joint("j1", "a", "b"))
    tree = build_tree(p)
    assert len(tree.warnings) == 1 and "link 'b', moved by joint 'j1'" in tree.warnings[0]
    assert "triangle inequality" in tree.warnings[0] and "0.01%" in tree.warnings[0]
    with pytest.raises(ModelError, match="triangle inequality.*fix the <inertial> of this link"):
        build_tree(p, strict_inertia=True)


def test_fixed_base_spec_refuses_feet(tmp_path):
    s = tmp_path / "r.toml"
    s.write_text(f'urdf = "{REPO / "urdf/human.urdf"}"\nfixed_base = true\n[frames.f]\nlink = "torso"\n'
                 '[contacts]\nfeet = { F = "f" }\n')
    with pytest.raises(ModelError, match="fixed-base model has no feet or gait"):
        load_spec(s)
    s.write_text(f'urdf = "{REPO / "urdf/human.urdf"}"\nfixed_base = "yes"\n')
    with pytest.raises(ModelError, match="'fixed_base' must be true or false, got 'yes'"):
        load_spec(s)


@pytest.mark.parametrize("text, expected", [
    ('urdf = "nowhere.urdf"\n', "'urdf' = 'nowhere.urdf':"),
    ('urdf = "{h}"\ngravity = "down"\n', "'gravity' must be a finite number, got 'down'"),
    ('urdf = "{h}"\n[control]\nbezier_degree = "six"\n', "'control.bezier_degree' must be an integer, got 'six'"),
    ('urdf = "{h}"\n[contacts]\nfeet = 3\n', "'contacts.feet' must be a table, got 3"),
    ('urdf = "{h}"\n[gait]\ncycle = ["R", "L"]\n', "'gait.cycle' must be a list of lists of foot names"),
    ('urdf = "{h}"\ncontacts = "none"\n', "'contacts' must be a table, got 'none'"),
])
def test_spec_values_are_checked(tmp_path, text, expected):
    s = tmp_path / "r.toml"
    s.write_text(text.replace("{h}", str(REPO / "urdf/human.urdf")))
    with pytest.raises(ModelError) as e:
        load_spec(s)
    assert expected in str(e.value) and str(s) in str(e.value)
