"""A URDF's tree as plain data, checked before pinocchio reads it.

pinocchio's URDF parser (urdfdom) reports a broken file as "not a valid URDF model" and
accepts a link with two parents; this reading names the culprit instead: the XML error and
its line, a joint whose link does not exist, a closed chain, a tree without one root, a link
whose inertia is not physical.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from imcic_ros.errors import ParameterError

__all__ = ["JointDescription", "UrdfDescription", "read_description"]

#: Relative tolerance on a link's inertia eigenvalues (a thin rod's zero about its axis is
#: computed, in the file's decimals, as a few 1e-17 either side of zero).
_INERTIA_RTOL = 1e-9


@dataclass(frozen=True)
class JointDescription:
    """One <joint>: its name, URDF type (revolute, continuous, prismatic, fixed ...), parent
    and child link."""

    name: str
    type: str
    parent: str
    child: str


@dataclass(frozen=True)
class UrdfDescription:
    """The tree of a URDF: robot name, link names, joints in file order, the root link."""

    robot: str
    links: tuple[str, ...]
    joints: tuple[JointDescription, ...]
    root: str

    def joint(self, name: str) -> JointDescription:
        """The <joint> named `name` (KeyError if there is none)."""
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(name)


def _attr(element: ET.Element, what: str, key: str, source: str) -> str:
    value = element.get(key)
    if value is None:
        raise ParameterError(f"{source}: {what} has no {key!r} attribute")
    return value


def _floats(element: ET.Element | None, keys: tuple[str, ...], what: str, source: str) -> tuple[float, ...]:
    if element is None:
        return tuple(0.0 for _ in keys)
    try:
        values = tuple(float(element.get(k, "0")) for k in keys)
    except ValueError as err:
        raise ParameterError(f"{source}: {what}: {err}") from err
    if not all(math.isfinite(v) for v in values):
        raise ParameterError(f"{source}: {what} holds a value that is not finite: {values}")
    return values


def _check_inertial(link: ET.Element, name: str, source: str) -> None:
    """A link's mass must be >= 0 kg and its inertia tensor (kg·m²) positive semi-definite."""
    inertial = link.find("inertial")
    if inertial is None:
        return
    (mass,) = _floats(inertial.find("mass"), ("value",), f"link {name!r}'s <mass>", source)
    if mass < 0.0:
        raise ParameterError(f"{source}: link {name!r} has a negative mass {mass} kg")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    ixx, ixy, ixz, iyy, iyz, izz = _floats(inertial.find("inertia"), keys, f"link {name!r}'s <inertia>", source)
    tensor: NDArray[np.float64] = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])  # (3, 3)
    eig = np.linalg.eigvalsh(tensor)
    if eig[0] < -_INERTIA_RTOL * max(float(np.abs(eig).max()), 1e-300):
        raise ParameterError(
            f"{source}: link {name!r}'s inertia is not positive semi-definite (eigenvalues "
            f"{', '.join(f'{v:.6g}' for v in eig)} kg·m²): correct its <inertia>"
        )


def read_description(urdf: str, source: str) -> UrdfDescription:
    """The tree of the URDF text `urdf`; `source` (a file name or "URDF text") begins every
    error's message. Raises ParameterError for XML that does not parse, a <robot> without
    links, a joint that names a missing link, a link that is the child of two joints (a closed
    chain), a tree with no root or several, and a link with a negative mass or an inertia that
    is not positive semi-definite."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as err:
        raise ParameterError(f"{source} is not readable XML: {err}") from err
    if root.tag != "robot":
        raise ParameterError(f"{source} is not a URDF: its root element is <{root.tag}>, not <robot>")
    links = tuple(_attr(e, "a <link>", "name", source) for e in root.findall("link"))
    if not links:
        raise ParameterError(f"{source} has no <link>")
    for element in root.findall("link"):
        _check_inertial(element, element.get("name", ""), source)
    joints = []
    for e in root.findall("joint"):
        name = _attr(e, "a <joint>", "name", source)
        parent, child = e.find("parent"), e.find("child")
        if parent is None or child is None:
            raise ParameterError(f"{source}: joint {name!r} needs a <parent link=...> and a <child link=...>")
        joints.append(
            JointDescription(
                name,
                _attr(e, f"joint {name!r}", "type", source),
                _attr(parent, f"joint {name!r}'s <parent>", "link", source),
                _attr(child, f"joint {name!r}'s <child>", "link", source),
            )
        )
    known = set(links)
    parents: dict[str, str] = {}
    for j in joints:
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in known:
                raise ParameterError(f"{source}: joint {j.name!r}'s {role} link {link!r} is not a <link> of the file")
        if j.child in parents:
            raise ParameterError(
                f"{source}: link {j.child!r} is the child of joints {parents[j.child]!r} and {j.name!r}: a closed "
                "chain, which a URDF tree cannot hold (remove one of the joints)"
            )
        parents[j.child] = j.name
    roots = [link for link in links if link not in parents]
    if len(roots) != 1:
        what = "no root link: the joints form a loop" if not roots else f"several root links {roots}"
        raise ParameterError(f"{source} has {what}; a URDF is a tree with one root")
    robot = root.get("name", "")
    return UrdfDescription(robot, links, tuple(joints), roots[0])
