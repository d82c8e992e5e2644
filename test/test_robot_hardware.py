"""core/robot/hardware.py: the joints and the F/T sensor that a URDF's <ros2_control> block gives
the controllers, read from the shipped files and from files wrong in one place each."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from imcic_ros.core.robot.description import read_description
from imcic_ros.core.robot.hardware import FT_INTERFACES, chain_joints, read_hardware, with_hardware
from imcic_ros.errors import ParameterError

ROOT = Path(__file__).resolve().parent.parent
PLANAR = (ROOT / "urdf" / "imcic_arm.urdf").read_text(encoding="utf-8")
PANDA = (ROOT / "urdf" / "panda.urdf").read_text(encoding="utf-8")
CONTROLLERS = yaml.safe_load((ROOT / "config" / "ros2_control.yaml").read_text(encoding="utf-8"))
PANDA_CHAIN = tuple(f"panda_joint{i}" for i in range(1, 8))


def _block(efforts: tuple[str, ...], sensors: str) -> str:
    joints = "".join(
        f'<joint name="{j}"><command_interface name="effort"/><state_interface name="position"/></joint>'
        for j in efforts
    )
    hardware = "<hardware><plugin>x/Y</plugin></hardware>"
    return f'<ros2_control name="arm" type="system">{hardware}{joints}{sensors}</ros2_control>'


def _sensor(name: str = "ft", frame: str | None = "panda_link8") -> str:
    param = "" if frame is None else f'<param name="frame_id">{frame}</param>'
    states = "".join(f'<state_interface name="{s}"/>' for s in FT_INTERFACES)
    return f'<sensor name="{name}">{param}{states}</sensor>'


def _panda(efforts: tuple[str, ...] = PANDA_CHAIN, sensors: str | None = None) -> str:
    block = _block(efforts, _sensor() if sensors is None else sensors)
    return PANDA.replace("</robot>", block + "</robot>")


def test_the_planar_arm_gives_the_controllers_of_the_shipped_file():
    hw = read_hardware(PLANAR, "imcic_arm.urdf")
    assert hw.joints == ("joint1", "joint2")
    assert (hw.sensor, hw.sensor_frame, hw.base_frame, hw.tool_frame) == (
        "ft_sensor",
        "tool_link",
        "base_link",
        "tool_link",
    )
    # The shipped controllers file already says what the URDF says: derived, it is unchanged.
    assert with_hardware(CONTROLLERS, hw, "effort_controller") == CONTROLLERS


def test_a_panda_block_gives_its_seven_joints_base_first_and_not_the_fingers():
    hw = read_hardware(_panda(), "panda.urdf")
    assert hw.joints == PANDA_CHAIN
    assert (hw.base_frame, hw.tool_frame, hw.sensor, hw.sensor_frame) == (
        "panda_link0",
        "panda_link8",
        "ft",
        "panda_link8",
    )
    derived = with_hardware(CONTROLLERS, hw, "effort_controller")
    assert derived["effort_controller"]["ros__parameters"]["joints"] == list(PANDA_CHAIN)
    ft = derived["force_torque_sensor_broadcaster"]["ros__parameters"]
    assert (ft["sensor_name"], ft["frame_id"]) == ("ft", "panda_link8")
    assert derived["controller_manager"] == CONTROLLERS["controller_manager"]
    assert CONTROLLERS["effort_controller"]["ros__parameters"]["joints"] == ["joint1", "joint2"]  # not changed


def test_a_sensor_without_frame_id_measures_in_the_tool_frame_given():
    hw = read_hardware(_panda(sensors=_sensor(frame=None)), "panda.urdf", "", "panda_hand")
    assert (hw.tool_frame, hw.sensor_frame, hw.joints) == ("panda_hand", "panda_hand", PANDA_CHAIN)


def test_chain_joints_walks_from_base_to_tool_over_movable_joints_only():
    d = read_description(PANDA, "panda.urdf")
    assert chain_joints(d, "panda_link0", "panda_hand_tcp", "panda.urdf") == PANDA_CHAIN  # fixed joints skipped
    assert chain_joints(d, "panda_link3", "panda_link5", "panda.urdf") == ("panda_joint4", "panda_joint5")
    assert chain_joints(d, "panda_link0", "panda_leftfinger", "panda.urdf")[-1] == "panda_finger_joint1"


@pytest.mark.parametrize(
    ("urdf", "base", "tool", "said"),
    [
        (PANDA, "", "", r"no <ros2_control> block"),
        (_panda().replace("</robot>", _block((), "") + "</robot>"), "", "", r"2 <ros2_control> blocks"),
        (_panda(sensors=""), "", "", r"no <sensor> with the state interfaces force\.x"),
        (_panda(sensors=_sensor("a") + _sensor("b")), "", "", r"2 <sensor>s \(a, b\)"),
        (_panda(sensors=_sensor(frame=None)), "", "", r"no tool_frame given .* 'ft' has no frame_id"),
        (_panda(), "", "panda_hand", r"measures in 'panda_link8' .* tool_frame is 'panda_hand'"),
        (_panda(sensors=_sensor(frame="wrist")), "", "", r"no link 'wrist' \(tool_frame\)"),
        (
            _panda(),
            "panda_link3",
            "",
            r"effort command interfaces on panda_joint1, panda_joint2, panda_joint3, off the chain",
        ),
        (_panda(PANDA_CHAIN[:-1]), "", "", r"the chain's panda_joint7 without an effort command interface"),
        (
            _panda((*PANDA_CHAIN, "panda_finger_joint1")),
            "",
            "",
            r"effort command interfaces on panda_finger_joint1, off the chain",
        ),
        (
            _panda(sensors=_sensor(frame="panda_leftfinger")),
            "panda_rightfinger",
            "",
            r"does not hang from base_frame 'panda_rightfinger'",
        ),
    ],
)
def test_a_file_wrong_in_one_place_is_refused_with_what_to_change(urdf, base, tool, said):
    read_hardware(_panda(), "panda.urdf")  # the same file, right: taken
    with pytest.raises(ParameterError, match=said) as err:
        read_hardware(urdf, "panda.urdf", base, tool)
    assert str(err.value).startswith("panda.urdf")
    assert re.search(said, str(err.value))
