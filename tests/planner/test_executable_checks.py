"""The table checks of ``grasps list --executable`` (planner/executable.py) and the IK they use:
the wrist a palm pose fixes, the distinct configurations of one pose."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from motion_fixtures import lab

from planner.collision import CollisionChecker
from planner.executable import _check, detour_around_table_m, table_distance_m, wrist_problem
from planner.ik import ArmKinematics, pose_errors


@pytest.fixture(scope="module")
def scene():
    arm, cell = lab()
    kin = ArmKinematics(arm, cell.hand_mount.T_flange_P())
    with CollisionChecker(arm, cell, "cup") as checker:
        yield cell, kin, checker


def _side_grasp_fingers_up(height_m: float) -> np.ndarray:
    """Palm against the cup's -x side facing +x, fingers up (+z_O): the campaign's favourite."""
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    T[:3, 3] = [-0.046, 0.0, height_m]
    return T


def _trial(T_O_P: np.ndarray):
    return SimpleNamespace(T_O_P=T_O_P.tolist(), final_q_rad={"index_j1": 0.0})


def test_table_distance_of_points_above_inside_and_beside_the_table(scene):
    cell, _, _ = scene
    # the lab table: top at z = 0 of the base, 1.4 x 1.2 m around (0.45, 0), 50 mm thick
    assert table_distance_m(cell, np.array([0.6, 0.0, 0.2])) == pytest.approx(0.2)
    assert table_distance_m(cell, np.array([0.6, 0.0, -0.01])) == pytest.approx(-0.01)
    assert table_distance_m(cell, np.array([1.25, 0.0, 0.0])) == pytest.approx(0.1)
    assert table_distance_m(cell, np.array([0.6, 0.0, -0.25])) == pytest.approx(0.2)


def test_the_detour_around_the_edge_is_the_shorter_of_the_ways_round(scene):
    cell, _, _ = scene
    above, below = np.array([0.45, 0.0, 0.3]), np.array([0.45, 0.0, -0.3])
    # the nearest edge is 0.6 m away (the sides at y = +/-0.6): straight to it and back
    assert detour_around_table_m(cell, above, below) == pytest.approx(
        2 * np.hypot(0.6, 0.3), abs=1e-3
    )


def test_fingers_up_at_the_cups_foot_puts_the_wrist_under_the_table(scene):
    cell, kin, checker = scene
    T_B_P = cell.T_B_O("cup") @ _side_grasp_fingers_up(0.02)
    # independent look: the wrist centre is the palm minus 0.2215 m along the fingers (the
    # flange axis: 0.1435 m mount + 0.078 m to the wrist), so 0.2 m under the table top
    assert kin.wrist_centre(T_B_P)[2] == pytest.approx(0.02 - 0.2215, abs=1e-3)
    reason = wrist_problem(kin, checker, cell, T_B_P)
    assert reason is not None and reason.startswith("wrist under the table")
    # the grasp check gives that reason, not an IK failure
    assert _check(
        checker,
        kin,
        cell,
        cell.T_B_O("cup"),
        _trial(_side_grasp_fingers_up(0.02)),
        np.array(cell.home_q_rad),
    ).startswith("wrist under the table")


def test_a_wrist_just_above_the_table_top_is_in_it(scene):
    cell, kin, checker = scene
    # palm against the cup's side 30 mm above the table, fingers level: the wrist centre is at
    # the palm's height, so the wrist link (65 mm) reaches into the table
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    T[:3, 3] = [-0.046, 0.0, 0.03]
    T_B_P = cell.T_B_O("cup") @ T
    assert kin.wrist_centre(T_B_P)[2] == pytest.approx(0.03, abs=0.003)  # mount: 2.85 mm off
    reason = wrist_problem(kin, checker, cell, T_B_P)
    assert reason is not None and reason.startswith("wrist in the table")


def test_a_wrist_under_the_tables_slab_is_under_the_table_not_beside_it(scene):
    cell, kin, checker = scene
    # fingers up with the palm 60 mm above the table: the wrist centre is 0.16 m under the top,
    # below the 50 mm slab (a box check alone would put it 0.11 m from the table)
    T_B_P = cell.T_B_O("cup") @ _side_grasp_fingers_up(0.06)
    assert table_distance_m(cell, kin.wrist_centre(T_B_P)) > 0.07
    assert wrist_problem(kin, checker, cell, T_B_P).startswith("wrist under the table")


def test_a_top_grasp_has_no_wrist_problem(scene):
    cell, kin, checker = scene
    T = np.eye(4)
    T[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    T[:3, 3] = [0.0, 0.0, 0.105]
    assert wrist_problem(kin, checker, cell, cell.T_B_O("cup") @ T) is None


def test_solutions_are_distinct_configurations_of_the_same_pose(scene):
    cell, kin, _ = scene
    T = np.eye(4)
    T[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    T[:3, 3] = [0.55, 0.1, 0.3]
    found = list(kin.solutions(T, np.array(cell.home_q_rad), 12))
    assert len(found) == 12
    for s in found:
        position, angle = pose_errors(kin.fk(s.q), T)  # forward kinematics: the very pose
        assert position < 1e-7 and angle < 1e-6
        assert np.all(s.q >= kin.lower) and np.all(s.q <= kin.upper)
    for i, a in enumerate(found):
        for b in found[:i]:
            assert np.max(np.abs(a.q - b.q)) > 0.1
    # the elbow's null space: configurations with the third joint away from the closed
    # form's zero (which all eight closed-form seeds have)
    assert max(abs(s.q[2]) for s in found) > 0.3
