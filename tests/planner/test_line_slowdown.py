"""The bound on a straight line's slow-down (``motion.max_line_slowdown``): a line that would
crawl is refused at once, saying where and why; a line within the bound is the line it was."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from motion_fixtures import lab
from scipy.spatial.transform import Rotation

from descriptions.cell import DEFAULT_MAX_LINE_SLOWDOWN, load_cell
from descriptions.objects import load_object
from planner.collision import CollisionChecker
from planner.ik import ArmKinematics
from planner.motion import _line_settings, plan_grasp_motion, pre_grasp_pose
from planner.motion_errors import failure_cause
from planner.trajectory import (
    JointLimits,
    LimitViolationError,
    LineSlowdownError,
    check_limits,
    plan_cartesian_line,
)
from softhand.cli import main
from softhand_common.loading import config_path


@pytest.fixture(scope="module")
def setup():
    arm, cell = lab()
    return arm, cell, ArmKinematics(arm, cell.hand_mount.T_flange_P())


def _cup_grasp(cell, axis_x_m: float, axis_y_m: float, roll_deg: float) -> np.ndarray:
    """A thumb-finger top grasp of the cup in B (docs/execution.md): palm down 5 mm above
    the rim, the cup's axis at (axis_x_m, axis_y_m) in P, turned by ``roll_deg``."""
    top_m = float(load_object("cup", decompose_convex=False).mesh.bounds[1, 2])
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", roll_deg, degrees=True).as_matrix() @ np.diag(
        [-1.0, 1.0, -1.0]
    )
    T[:3, 3] = -T[:3, :3] @ np.array([axis_x_m, axis_y_m, 0.0])
    T[2, 3] = top_m + 0.005
    return cell.T_B_O("cup") @ T


def _kinked_approach(kin, cell):
    """Trial 1813's approach from the third pre-grasp configuration: A2 starts 2.4 degrees
    from its 120 degree limit and runs into it 40 mm down the line (the lab cell's crawl)."""
    T_grasp = _cup_grasp(cell, 0.02, 0.05, 0.0)
    T_pre = pre_grasp_pose(T_grasp, cell.motion.approach_distance_m)
    solutions = list(kin.solutions(T_pre, np.array(cell.home_q_rad), 3))
    q_pre = solutions[2].q
    return q_pre, T_grasp[:3, 3] - kin.fk(q_pre)[:3, 3]


class CountingKinematics:
    """The arm's kinematics, counting the IK calls along lines (the work a plan costs)."""

    def __init__(self, kin: ArmKinematics) -> None:
        self._kin = kin
        self.tracks = 0

    def track(self, *args, **kwargs):
        self.tracks += 1
        return self._kin.track(*args, **kwargs)

    def __getattr__(self, name):
        return getattr(self._kin, name)


def test_a_line_into_a_joint_limit_is_refused_at_once_saying_where(setup):
    arm, cell, kin = setup
    limits = JointLimits.from_arm(arm)
    q_pre, displacement = _kinked_approach(kin, cell)
    a2 = arm.joint_names.index("a2")
    assert limits.upper_rad[a2] - abs(q_pre[a2]) < math.radians(3)  # the geometry of the case
    counting = CountingKinematics(kin)
    with pytest.raises(LineSlowdownError) as caught:
        plan_cartesian_line(
            counting, q_pre, displacement, name="approach", **_line_settings(kin, cell)
        )
    error = caught.value
    # refused after the line at its planned speed, before any slowed try: one IK per sample of
    # the 0.1 m line at 0.1 m/s (1302 samples; the slowed tries took 7856, 20356 and 31826)
    assert counting.tracks < 1400
    assert error.segment == "approach" and error.quantity == "acceleration"
    assert error.max_slowdown == DEFAULT_MAX_LINE_SLOWDOWN < error.slowdown
    assert error.joints_at_limit == ("a2",)
    assert error.length_m == pytest.approx(0.1)
    # the place it names is where A2 meets its limit: the FK of the line so far ends there
    assert 0.0 < error.along_m < error.length_m
    line = plan_cartesian_line(
        kin,
        q_pre,
        displacement * (error.along_m / error.length_m),
        **{**_line_settings(kin, cell), "max_slowdown": math.inf},
    )
    assert abs(abs(line.q[-1][a2]) - limits.upper_rad[a2]) < 1e-3
    assert error.singular_value == pytest.approx(kin.smallest_singular_value(line.q[-1]), rel=0.05)
    assert f"line sample {error.sample} " in str(error) and "a2" in str(error)
    assert failure_cause(error, "approach") == "slow-down limit on approach"


def test_the_same_line_unbounded_crawls_and_is_still_refused(setup):
    # what the bound saves: slowed up to three times, the line above lasts about 32 s and
    # still breaks an acceleration limit at the kink
    _, cell, kin = setup
    q_pre, displacement = _kinked_approach(kin, cell)
    with pytest.raises(LimitViolationError) as caught:
        plan_cartesian_line(
            kin, q_pre, displacement, **{**_line_settings(kin, cell), "max_slowdown": math.inf}
        )
    assert caught.value.quantity == "acceleration" and caught.value.sample > 10_000


def test_a_line_within_the_bound_is_unchanged(setup):
    arm, cell, kin = setup
    limits = JointLimits.from_arm(arm)
    q0 = np.array(cell.home_q_rad)
    # a lab line at the cell's limits (no slowing) and one three times faster than the cell's
    # limits allow that the joints need slowed about twice: same samples, bound or none
    for speed_m_s in (cell.motion.cartesian_speed_m_s, 1.6):
        scale = speed_m_s / cell.motion.cartesian_speed_m_s
        args = (kin, q0, [0.0, 0.3, 0.0], limits, speed_m_s, 0.5 * scale, 5.0 * scale)
        bounded = plan_cartesian_line(*args, max_slowdown=DEFAULT_MAX_LINE_SLOWDOWN)
        before = plan_cartesian_line(*args, max_slowdown=math.inf)
        assert np.array_equal(bounded.q, before.q) and bounded.info == before.info
        check_limits(bounded, limits)
    assert 1.5 < 1.6 / bounded.info["speed_m_s"] < DEFAULT_MAX_LINE_SLOWDOWN


def test_a_lab_grasp_plans_the_same_motion_with_the_bound(setup):
    # trial 1813 from home: its first pre-grasp configurations put the forearm in the coupler,
    # four others need their approach slowed beyond the bound; the one that plans has its
    # approach and lift unslowed, and they are the lines planned without the bound
    arm, cell, kin = setup
    T_grasp = _cup_grasp(cell, 0.02, 0.05, 0.0)
    with CollisionChecker(arm, cell, "cup") as checker:
        motion = plan_grasp_motion(kin, cell, T_grasp, np.array(cell.home_q_rad), checker)
    causes = [a.cause for a in motion.failed_attempts]
    assert causes.count("slow-down limit on approach") == 4
    assert motion.transfer.info.get("via_height_m") is None  # direct: it ends at the pre-grasp
    unbounded = {**_line_settings(kin, cell), "max_slowdown": math.inf}
    q_pre = motion.transfer.q[-1]
    approach = plan_cartesian_line(
        kin, q_pre, T_grasp[:3, 3] - kin.fk(q_pre)[:3, 3], name="approach", **unbounded
    )
    lift_m = cell.motion.lift_height_m * np.array(cell.motion.lift_direction_W)  # W = B here
    lift = plan_cartesian_line(kin, approach.q[-1], lift_m, name="lift", **unbounded)
    assert np.array_equal(motion.approach.q, approach.q)
    assert np.array_equal(motion.lift.q, lift.q)
    assert len(approach.q) == 1302  # 0.1 m at the cell's 0.1 m/s, not slowed


def test_a_refused_plan_lists_the_slow_down_in_its_failed_attempts(capsys):
    # trial 1838 from home (docs/execution.md): refused; its approach lines would crawl
    cell = load_cell("lab")
    T_O_P = np.linalg.inv(cell.T_B_O("cup")) @ _cup_grasp(cell, 0.04, 0.05, 180.0)
    qx, qy, qz, qw = Rotation.from_matrix(T_O_P[:3, :3]).as_quat()
    pose = [*T_O_P[:3, 3], qx, qy, qz, qw]
    code = main(["motion", "cup", "--json", "--pose", *(f"{v:.12g}" for v in pose)])
    assert code == 1
    out = json.loads(capsys.readouterr().out)
    slowed = [a for a in out["failed_attempts"] if a["cause"] == "slow-down limit on approach"]
    assert slowed
    for attempt in slowed:
        assert set(attempt) == {"candidate", "via_height_m", "segment", "cause", "reason"}
        assert attempt["segment"] == "approach"
        assert "times slower, beyond the allowed 3" in attempt["reason"]


def _cell_file(tmp_path, extra: str):
    text = config_path("cells", "lab").read_text()
    line = "  via_height_m: 0.15\n"
    assert line in text
    path = tmp_path / "lab_copy.yaml"
    path.write_text(text.replace(line, line + extra))
    return path


@pytest.mark.parametrize("value", ["0.5", "0", "-2", "fast", ".nan", ".inf", "[3]"])
def test_a_bad_slow_down_bound_is_refused_naming_the_file_and_field(tmp_path, capsys, value):
    path = _cell_file(tmp_path, f"  max_line_slowdown: {value}\n")
    code = main(
        ["motion", "cup", "--cell", str(path), "--pose", "0", "0", "0.105", "0", "1", "0", "0"]
    )
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{path}: motion.max_line_slowdown" in err


def test_the_bound_defaults_in_code_and_loads_from_the_cell_file(tmp_path):
    assert load_cell("lab").motion.max_line_slowdown == DEFAULT_MAX_LINE_SLOWDOWN
    cell = load_cell(str(_cell_file(tmp_path, "  max_line_slowdown: 1.5\n")))
    assert cell.motion.max_line_slowdown == 1.5
