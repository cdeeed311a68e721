"""The generated URDF: structure from the config, the mount's tool transform, and forward
kinematics that PyBullet and Pinocchio agree on."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from motion_fixtures import bullet_body, bullet_chain_pose, bullet_link_pose, lab

from descriptions.arm_urdf import arm_urdf, attach_hand, envelope_hand_urdf
from planner.ik import ArmKinematics


def test_urdf_joints_match_the_config():
    arm, _ = lab()
    robot = ET.fromstring(arm_urdf(arm))
    joints = [j for j in robot.findall("joint") if j.get("type") == "revolute"]
    assert [j.get("name") for j in joints] == arm.joint_names
    for element, joint in zip(joints, arm.joints, strict=True):
        limit = element.find("limit")
        assert float(limit.get("lower")) == joint.lower_rad
        assert float(limit.get("upper")) == joint.upper_rad
        assert float(limit.get("velocity")) == joint.velocity_rad_s
        assert float(limit.get("effort")) == joint.torque_Nm
        axis = [float(v) for v in element.find("axis").get("xyz").split()]
        assert axis == joint.axis
    # the arm alone ends at the flange
    assert robot.findall("link")[-1].get("name") == "flange"


def test_mount_stack_gives_the_palm_offset_of_the_pisa_description():
    _, cell = lab()
    T = cell.hand_mount.T_flange_P()
    # coupler 23 mm + clamp 10 mm + hand base 4 mm + Pisa palm link 53.5 mm along flange z,
    # then the palm frame P 53 mm further in that palm link (and 6.7 / -9.8 mm across): the
    # centre of the palm's inner surface, which runs from Pisa z 2 to 104 mm
    np.testing.assert_allclose(T[:3, 3], [0.002 + 0.0102, 0.00695 - 0.0098, 0.1435], atol=1e-12)
    # palm +y (towards the middle finger) along flange z, palm normal +z along flange x
    np.testing.assert_allclose(T[:3, 1], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-12)


def test_straight_arm_puts_the_palm_where_the_offsets_say():
    arm, cell = lab()
    kin = ArmKinematics(arm, cell.hand_mount.T_flange_P())
    flange = kin.fk(np.zeros(7), "flange")
    # 0.11 + 0.2005 + 0.2 + 0.2 + 0.2 + 0.19 + 0.078 m straight up
    np.testing.assert_allclose(flange[:3, 3], [0, 0, 1.1785], atol=1e-12)
    palm = kin.fk(np.zeros(7), "palm")
    np.testing.assert_allclose(palm[:3, 3], [0.0122, -0.00285, 1.1785 + 0.1435], atol=1e-12)
    # turning A1 by +90 deg swings the palm offset about z
    palm = kin.fk(np.array([np.pi / 2, 0, 0, 0, 0, 0, 0]), "palm")
    np.testing.assert_allclose(palm[:3, 3], [0.00285, 0.0122, 1.322], atol=1e-12)


def test_with_hand_has_mount_links_and_palm():
    arm, cell = lab()
    robot = ET.fromstring(arm_urdf(arm, cell.hand_mount))
    names = [link.get("name") for link in robot.findall("link")]
    for name in ("flange", "coupler", "clamp", "hand_base", "palm"):
        assert name in names


def test_attaching_a_hand_without_palm_link_is_refused():
    arm, cell = lab()
    robot = ET.fromstring(arm_urdf(arm))
    bad = envelope_hand_urdf(cell.hand_mount).replace('name="palm"', 'name="wrist"')
    with pytest.raises(ValueError, match="palm"):
        attach_hand(robot, "flange", np.eye(4), bad)


@pytest.mark.parametrize(
    ("reading", "tolerance", "seed"),
    [
        (bullet_link_pose, 1e-6, 7),  # PyBullet's link states: single precision
        (bullet_chain_pose, 1e-9, 11),  # PyBullet's reading of the URDF chain, in doubles
    ],
    ids=["link_states", "urdf_chain"],
)
def test_forward_kinematics_agrees_with_pybullet(reading, tolerance, seed):
    arm, cell = lab()
    kin = ArmKinematics(arm, cell.hand_mount.T_flange_P())
    rng = np.random.default_rng(seed)
    with bullet_body(arm_urdf(arm, cell.hand_mount)) as (client, body):
        for _ in range(200):
            q = rng.uniform(kin.lower, kin.upper)
            for frame in ("flange", "palm"):
                ours = kin.fk(q, frame)
                theirs = reading(client, body, frame, arm.joint_names, q)
                assert np.linalg.norm(ours[:3, 3] - theirs[:3, 3]) < tolerance
                assert np.abs(ours[:3, :3] - theirs[:3, :3]).max() < tolerance
