"""``softhand arm urdf`` and ``softhand ik`` as a user runs them."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
from motion_fixtures import lab

from planner.collision import quaternion_xyzw
from planner.ik import ArmKinematics, pose_errors
from softhand.cli import main


def test_arm_urdf_prints_the_arm_and_with_hand_adds_mount_and_hand(capsys):
    assert main(["arm", "urdf"]) == 0
    arm_only = ET.fromstring(capsys.readouterr().out)
    revolute = [j.get("name") for j in arm_only.findall("joint") if j.get("type") == "revolute"]
    assert revolute == ["a1", "a2", "e1", "a3", "a4", "a5", "a6"]
    assert main(["arm", "urdf", "--with-hand"]) == 0
    with_hand = ET.fromstring(capsys.readouterr().out)
    links = {link.get("name") for link in with_hand.findall("link")}
    assert {"coupler", "clamp", "hand_base", "palm"} <= links
    assert len(links) > len(arm_only.findall("link")) + 4  # the fingers came along


def test_ik_json_gives_a_configuration_that_reaches_the_pose(capsys):
    # palm facing down (rotated pi about y), 0.6 m in front, 0.3 m up
    assert main(["ik", "--pose", "0.6", "0", "0.3", "0", "1", "0", "0", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["ok"] and data["frame"] == "palm"
    arm, cell = lab()
    kin = ArmKinematics(arm, cell.hand_mount.T_flange_P())
    target = np.eye(4)
    target[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    target[:3, 3] = [0.6, 0.0, 0.3]
    position, angle = pose_errors(kin.fk(np.array(data["q_rad"])), target)
    assert position < 1e-6 and angle < 1e-6
    assert data["position_error_m"] < 1e-6


def test_ik_seed_and_flange_frame(capsys):
    arm, cell = lab()
    kin = ArmKinematics(arm, cell.hand_mount.T_flange_P())
    seed = np.array([0.1, -0.5, 0.0, 1.5, 0.0, 0.9, 0.0])
    target = kin.fk(seed + 0.05, "flange")
    pose = [*target[:3, 3], *quaternion_xyzw(target[:3, :3])]
    code = main(
        [
            "ik",
            "--pose",
            *(str(float(v)) for v in pose),
            "--frame",
            "flange",
            "--seed-q",
            *(str(float(v)) for v in seed),
            "--json",
        ]
    )
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert data["frame"] == "flange" and data["seeds_tried"] == 1
    q = np.array(data["q_rad"])
    assert pose_errors(kin.fk(q, "flange"), target)[0] < 1e-6
    assert np.max(np.abs(q - seed)) < 0.3  # a neighbour of the seed, not another branch


def test_ik_unreachable_pose_exits_1_with_the_reason(capsys):
    code = main(["ik", "--pose", "2", "0", "0.3", "0", "0", "0", "1", "--json"])
    assert code == 1
    data = json.loads(capsys.readouterr().out)
    assert data["ok"] is False and data["reason"] == "out_of_reach"


def test_ik_bad_input_exits_2(capsys):
    assert main(["ik", "--pose", "0.6", "0", "0.3", "0", "0.5", "0", "0"]) == 2
    assert "quaternion" in capsys.readouterr().err
    assert main(["ik", "--pose", "0.6", "0", "0.3", "0", "1", "0", "0", "--frame", "wrist"]) == 2
    assert main(["ik", "--pose", "0.6", "0", "0.3"]) == 2
