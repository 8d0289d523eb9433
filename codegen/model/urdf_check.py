"""Structural checks of a URDF's XML before the parser sees it (issue 14).

yourdfpy turns many malformed files into exceptions that name neither the element nor what to
do (``KeyError: 'name'`` for an unexpanded xacro file, ``could not convert string to float``
for a bad origin).  `check_urdf_xml` walks the element tree once and reports the first problem
as a `ModelError` naming the link / joint and the attribute, so every parser failure that a
user can cause by editing the file gets a one-line answer.
"""
from __future__ import annotations

import math
from xml.etree import ElementTree

from .errors import ModelError

XACRO_NAMESPACES = ("http://www.ros.org/wiki/xacro", "http://ros.org/wiki/xacro", "http://wiki.ros.org/xacro")
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_LIMIT_KEYS = ("lower", "upper", "effort", "velocity")
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _is_xacro(root: ElementTree.Element) -> str | None:
    """What makes this file a xacro file (an element in the xacro namespace, a ${...} or
    $(...) substitution), or None."""
    for el in root.iter():
        tag = el.tag if isinstance(el.tag, str) else ""
        if tag.startswith("{") and tag[1:].split("}")[0] in XACRO_NAMESPACES:
            return f"<xacro:{tag.split('}')[1]}>"
        for value in el.attrib.values():
            if "${" in value or "$(" in value:
                return f"the substitution '{value}'"
    return None


def _origin(path, where: str, el) -> None:
    """The element's <origin> (if any): xyz and rpy, three finite numbers each."""
    o = el.find("origin")
    if o is not None:
        _numbers(path, f"{where} <origin>", "xyz", o.get("xyz"), 3)
        _numbers(path, f"{where} <origin>", "rpy", o.get("rpy"), 3)


def _numbers(path: object, where: str, attr: str, text: str | None, count: int | None) -> list[float]:
    if text is None:
        return []
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise ModelError(path, f"{where}: {attr}=\"{text}\" is not {'a number' if count == 1 else 'a list of numbers'}"
                         ) from None
    if count is not None and len(values) != count:
        raise ModelError(path, f"{where}: {attr}=\"{text}\" needs {count} numbers, got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise ModelError(path, f"{where}: {attr}=\"{text}\" is not finite")
    return values


def check_urdf_xml(path: object, root: ElementTree.Element) -> None:
    """Raise a ModelError for the first structural problem of a parsed URDF element tree."""
    if root.tag != "robot":
        raise ModelError(path, f"not a valid URDF: the root element is <{root.tag}>, not <robot>")
    xacro = _is_xacro(root)
    if xacro is not None:
        raise ModelError(path, f"this is a xacro file ({xacro}), not a URDF: expand it first, e.g. "
                               f"`xacro {getattr(path, 'name', path)} > robot.urdf`, and give the result")
    if not root.get("name"):
        raise ModelError(path, "the <robot> element has no name attribute; give it one, e.g. <robot name=\"myrobot\">")
    links = root.findall("link")
    if not links:
        raise ModelError(path, "the URDF has no <link>")
    for k, link in enumerate(links):
        name = link.get("name")
        if not name:
            raise ModelError(path, f"<link> number {k + 1} has no name attribute")
        ine = link.find("inertial")
        if ine is not None:
            where = f"link '{name}' <inertial>"
            _origin(path, where, ine)
            mass = ine.find("mass")
            if mass is not None:
                if mass.get("value") is None:
                    raise ModelError(path, f"{where}: <mass> has no value attribute")
                _numbers(path, f"{where} <mass>", "value", mass.get("value"), 1)
            inertia = ine.find("inertia")
            if inertia is not None:
                for key in _INERTIA_KEYS:
                    _numbers(path, f"{where} <inertia>", key, inertia.get(key), 1)
    joint_names = {j.get("name") for j in root.findall("joint")}
    for k, joint in enumerate(root.findall("joint")):
        name = joint.get("name")
        if not name:
            raise ModelError(path, f"<joint> number {k + 1} has no name attribute")
        where = f"joint '{name}'"
        jtype = joint.get("type")
        if jtype is None:
            raise ModelError(path, f"{where} has no type attribute (one of {', '.join(JOINT_TYPES)})")
        for end in ("parent", "child"):
            el = joint.find(end)
            if el is None or not el.get("link"):
                raise ModelError(path, f"{where} has no <{end} link=\"...\"/>")
        _origin(path, where, joint)
        axis = joint.find("axis")
        if axis is not None:
            _numbers(path, f"{where} <axis>", "xyz", axis.get("xyz"), 3)
        lim = joint.find("limit")
        if lim is not None:
            for key in _LIMIT_KEYS:
                text = lim.get(key)
                if text is not None:
                    try:
                        float(text)
                    except ValueError:
                        raise ModelError(path, f"{where} <limit>: {key}=\"{text}\" is not a number") from None
        mimic = joint.find("mimic")
        if mimic is not None:
            master = mimic.get("joint")
            if not master:
                raise ModelError(path, f"{where} <mimic> has no joint attribute (the joint it follows)")
            if master not in joint_names:
                raise ModelError(path, f"{where} <mimic joint=\"{master}\">: there is no joint '{master}'")
            for key in ("multiplier", "offset"):
                _numbers(path, f"{where} <mimic>", key, mimic.get(key), 1)
