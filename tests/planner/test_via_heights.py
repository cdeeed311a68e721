"""Several via heights, and the refusal that lists every way the planner tried."""

from __future__ import annotations

import json
import re
from collections import Counter

import numpy as np
import pytest
from motion_fixtures import lab
from scipy.spatial.transform import Rotation

from descriptions.cell import ObjectEnvelope, ObjectPlacement, Placement, load_cell
from descriptions.objects import load_object
from planner.collision import CollisionChecker, CollisionError
from planner.ik import ArmKinematics
from planner.motion import plan_grasp_motion
from planner.trajectory import JointLimits, check_limits
from softhand.cli import main
from softhand_common.loading import ConfigError, config_path

# palm down, fingers along +x of the base (away from the robot), thumb towards +y
PALM_DOWN_FINGERS_OUT = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
WALL_TOP_M = 0.35  # above the table top (z = 0 in the base frame of the lab cell)
LOW_VIA_M, HIGH_VIA_M = 0.05, 0.30


def _palm_pose(xyz_m: list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = PALM_DOWN_FINGERS_OUT
    T[:3, 3] = xyz_m
    return T


def _walled_cell():
    """The lab cell with a 35 cm wall across y = 0 (x 0.58 to 0.90 m in the base frame) and the
    via heights 0.05 and 0.30 m."""
    arm, cell = lab()
    wall = ObjectPlacement(
        pose=Placement(xyz_m=[0.29, 0.0, 0.0]),  # table top frame: its centre at x = 0.74 m in B
        envelope=ObjectEnvelope(
            shape="box", size_m=[0.32, 0.03, WALL_TOP_M], center_xyz_m=[0.0, 0.0, WALL_TOP_M / 2]
        ),
    )
    motion = cell.motion.model_copy(update={"via_heights_m": [LOW_VIA_M, HIGH_VIA_M]})
    return arm, cell.model_copy(
        update={"objects": {**cell.objects, "wall": wall}, "motion": motion}
    )


def test_a_transfer_over_a_wall_between_the_via_heights_goes_through_the_higher():
    arm, cell = _walled_cell()
    kin = ArmKinematics(arm, cell.hand_mount.T_flange_P())
    start_palm = [0.70, -0.30, 0.40]  # on the robot's right of the wall, above its top
    grasp_palm = [0.70, 0.25, 0.10]  # on its left, below it; the pre-grasp 0.10 m higher
    pre_z = grasp_palm[2] + cell.motion.approach_distance_m
    # the geometry the test is about: the lower via point is under the wall's top, the higher
    # one above it, and both start and pre-grasp are on either side of it
    assert pre_z + LOW_VIA_M < WALL_TOP_M < pre_z + HIGH_VIA_M
    q_start = kin.solve(_palm_pose(start_palm), np.array(cell.home_q_rad)).q
    with CollisionChecker(arm, cell, "wall") as checker:
        motion = plan_grasp_motion(kin, cell, _palm_pose(grasp_palm), q_start, checker)
        assert motion.transfer.info["via_height_m"] == HIGH_VIA_M
        tried = [(a.candidate, a.via_height_m) for a in motion.failed_attempts]
        assert tried == [(0, None), (0, LOW_VIA_M)]  # direct, then the lower via, then this
        assert all(
            a.segment == "transfer" and "/object on transfer" in a.cause
            for a in motion.failed_attempts
        )
        # the planned transfer keeps every link clear of the wall (PyBullet's distance, every
        # 5th sample and the last) ...
        every = [*range(0, len(motion.transfer.q), 5), len(motion.transfer.q) - 1]
        for k in every:
            assert checker.closest(motion.transfer.q[k], "object", checker.all_link_ids) is None
    for segment in motion.segments:  # the via's transfer within every joint limit too
        check_limits(segment, JointLimits.from_arm(arm))
    # ... and, by plain geometry, the palm crosses the wall's plane above its top
    palms = np.array([kin.fk(q)[:3, 3] for q in motion.transfer.q[::5]])
    crossing = palms[np.argmin(np.abs(palms[:, 1]))]
    assert crossing[2] > WALL_TOP_M
    np.testing.assert_allclose(
        kin.fk(motion.transfer.q[-1])[:3, 3], [*grasp_palm[:2], pre_z], atol=1e-4
    )


def _side_grasp_pose_args() -> list[str]:
    """Palm facing the cup's side 6 cm above the table, fingers level: the wrist is in the
    table whichever way the arm reaches there (as in test_trajectory_collision)."""
    R = np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]], dtype=float).T
    quat_xyzw = Rotation.from_matrix(R).as_quat()
    return [str(v) for v in (-0.05, 0.0, 0.06, *quat_xyzw)]


def test_a_refused_grasp_lists_every_attempt_and_its_summary_counts_them(capsys):
    code = main(["motion", "cup", "--pose", *_side_grasp_pose_args(), "--json"])
    assert code == 1
    data = json.loads(capsys.readouterr().out)
    attempts = data["failed_attempts"]
    assert data["error"] == "CollisionError" and data["attempts"] == len(attempts) > 1
    assert [a["candidate"] for a in attempts] == list(range(len(attempts)))
    assert data["message"].startswith(attempts[0]["reason"])
    summary = re.search(r"\((\d+) attempts: (.*)\)$", data["message"])
    assert summary is not None and int(summary.group(1)) == len(attempts)
    counted = {}
    for part in summary.group(2).split(", "):
        count, cause = part.split(" ", 1)
        counted[cause] = int(count)
    assert counted == Counter(a["cause"] for a in attempts)
    assert all(a["segment"] == "pre_grasp" and a["via_height_m"] is None for a in attempts)


def _cup_thumb_finger_grasp(top_m: float, axis_x_m: float, axis_y_m: float, roll_deg: float):
    """T_O_P palm down 5 mm above the cup's top, the cup's axis at P (x, y), rolled about it
    (the thumb-finger grasps of docs/execution.md)."""
    a = np.radians(roll_deg)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", a).as_matrix() @ np.diag([-1.0, 1.0, -1.0])
    T[:3, 3] = -T[:3, :3] @ np.array([axis_x_m, axis_y_m, 0.0])
    T[2, 3] = top_m + 0.005
    return T


def test_a_refused_cup_grasp_keeps_the_first_failure_type_and_says_what_stopped_the_rest():
    # docs/execution.md's trial 1838 (axis at P (40, 50) mm, rolled 180 degrees) from home:
    # the first pre-grasp configurations put the forearm in the coupler, the others' approach
    # lines would need slowing beyond motion.max_line_slowdown (A2 runs into its limit)
    arm, cell = lab()
    kin = ArmKinematics(arm, cell.hand_mount.T_flange_P())
    top_m = float(load_object("cup", decompose_convex=False).mesh.bounds[1, 2])
    T_B_P = cell.T_B_O("cup") @ _cup_thumb_finger_grasp(top_m, 0.04, 0.05, 180.0)
    with CollisionChecker(arm, cell, "cup") as checker, pytest.raises(CollisionError) as caught:
        plan_grasp_motion(kin, cell, T_B_P, np.array(cell.home_q_rad), checker)
    error = caught.value
    attempts = error.failed_attempts
    assert error.attempts == len(attempts) and error.segment == "pre_grasp"
    assert (attempts[0].candidate, attempts[0].segment) == (0, "pre_grasp")
    assert str(error).startswith(attempts[0].reason)
    counts = Counter(a.cause for a in attempts)
    assert len(counts) > 1  # the first failure alone would have hidden the others
    assert str(error).endswith(
        f"({len(attempts)} attempts: "
        + ", ".join(f"{n} {cause}" for cause, n in counts.most_common())
        + ")"
    )
    for a in attempts:
        if a.cause.startswith("slow-down limit"):
            assert a.segment == "approach" and "acceleration" in a.reason
            assert "times slower, beyond the allowed" in a.reason


def _cell_file(tmp_path, replace: str):
    text = config_path("cells", "lab").read_text()
    line = "  via_height_m: 0.15\n"
    assert line in text
    path = tmp_path / "lab_copy.yaml"
    path.write_text(text.replace(line, replace))
    return path


@pytest.mark.parametrize(
    ("value", "field"),
    [
        ("  via_heights_m: [0.25, 0.15]\n", "motion.via_heights_m"),
        ("  via_heights_m: []\n", "motion.via_heights_m"),
        ("  via_heights_m: [0.15, -0.1]\n", "motion.via_heights_m[1]"),
        ("  via_heights_m: 0.15\n", "motion.via_heights_m"),
        ("  via_height_m: 0.15\n  via_heights_m: [0.2]\n", "motion: give via_heights_m"),
        ("  via_height_m: high\n", "motion: via_height_m"),
    ],
)
def test_a_malformed_via_list_is_refused_naming_the_file_and_field(tmp_path, capsys, value, field):
    path = _cell_file(tmp_path, value)
    code = main(
        ["motion", "cup", "--cell", str(path), "--pose", "0", "0", "0.105", "0", "1", "0", "0"]
    )
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{path}: {field}" in err


def test_a_single_via_height_loads_as_a_list_of_one(tmp_path):
    cell = load_cell(str(_cell_file(tmp_path, "  via_height_m: 0.2\n")))
    assert cell.motion.via_heights_m == [0.2]
    with pytest.raises(ConfigError):
        load_cell(str(_cell_file(tmp_path, "  via_height_m: 0\n")))
