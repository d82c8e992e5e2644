"""The planar two-link arm of `ArmModel` as URDF text, with exact inertias.

The frames and names are urdf/imcic_arm.urdf's (base_link, joint1, link1, joint2, link2,
tool_joint, tool_link): both joints turn about z, link i lies along its frame's x axis, the
tool frame sits at the tip with x along link 2. Each link is a uniform thin rod (*assumed*,
docs/scenario.md): mass m at mid-link, inertia m·l²/12 about y and z, none about its own axis.
Every number is written in full (repr) precision, so that `UrdfArm` on this text agrees with
the closed form to rounding. The payload stays out of the text (`UrdfArm.with_payload`); the
arm's gravity, along −y, is `UrdfArm`'s `gravity=(0, −g, 0)`.
"""

from __future__ import annotations

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.parameters.safety import SAFETY_PARAMS

__all__ = ["planar_arm_urdf"]

_DEFAULTS = {p.name: p.default for p in SAFETY_PARAMS}


def _link(name: str, length: float, mass: float) -> str:
    i = mass * length * length / 12.0
    return f"""  <link name="{name}">
    <inertial>
      <origin xyz="{length / 2.0!r} 0 0" rpy="0 0 0"/>
      <mass value="{mass!r}"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="{i!r}" iyz="0" izz="{i!r}"/>
    </inertial>
  </link>
"""


def _joint(name: str, parent: str, child: str, x: float, lower: float, upper: float, effort: float,
           velocity: float) -> str:
    return f"""  <joint name="{name}" type="revolute">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{x!r} 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="{lower!r}" upper="{upper!r}" effort="{effort!r}" velocity="{velocity!r}"/>
  </joint>
"""


def planar_arm_urdf(arm: ArmModel, effort_limit: float = 300.0, velocity_limit: float = 2.0) -> str:
    """URDF text of `arm`'s links (its payload and gravity left out, see the module's doc);
    position limits are the `joint_limits.*` parameters' defaults, `effort_limit` N·m and
    `velocity_limit` rad/s are every joint's."""
    (l1, l2), (m1, m2) = arm.link_lengths, arm.link_masses
    lower, upper = _DEFAULTS["joint_limits.lower"], _DEFAULTS["joint_limits.upper"]
    limits = (effort_limit, velocity_limit)
    return (
        '<?xml version="1.0"?>\n<robot name="imcic_arm">\n  <link name="base_link"/>\n'
        + _joint("joint1", "base_link", "link1", 0.0, lower[0], upper[0], *limits)
        + _link("link1", l1, m1)
        + _joint("joint2", "link1", "link2", l1, lower[1], upper[1], *limits)
        + _link("link2", l2, m2)
        + f'  <joint name="tool_joint" type="fixed">\n    <parent link="link2"/>\n    <child link="tool_link"/>\n'
        f'    <origin xyz="{l2!r} 0 0" rpy="0 0 0"/>\n  </joint>\n  <link name="tool_link"/>\n</robot>\n'
    )
