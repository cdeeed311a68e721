"""The arm motion for one grasp: transfer to the pre-grasp, straight approach, straight lift.

The pre-grasp pose backs the palm off against the approach direction (by default along its own
normal, -z of P) by the cell's approach distance; the approach runs straight in to the grasp
pose; after the hand closes, the lift runs straight along the cell's lift direction (+z). Each
segment is limit-checked where it is planned and, with a ``CollisionChecker``, checked against
the table and the object and for arm-hand self-collision (every 10th sample and the last, the
executor's pre-flight rule) before it is returned.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from descriptions.cell import CellConfig
from planner.collision import CollisionChecker, CollisionError
from planner.ik import ArmKinematics, IKError, IKSolution
from planner.motion_errors import MotionError, PlanAttempt, failure_cause, with_attempts
from planner.trajectory import (
    JointLimits,
    LimitViolationError,
    Segment,
    TrajectoryError,
    check_limits,
    plan_cartesian_line,
    plan_joint_motion,
)


@dataclass
class GraspMotion:
    """Segments in execution order; the hand closes between ``approach`` and ``lift``."""

    transfer: Segment
    approach: Segment
    lift: Segment
    pre_grasp: IKSolution
    T_B_P_grasp: np.ndarray
    collision_checked: bool
    pre_grasp_attempts: int = 1  # ways tried until this one passed (failed ones + 1)
    failed_attempts: tuple[PlanAttempt, ...] = ()  # the ways tried before, in order

    @property
    def segments(self) -> list[Segment]:
        return [self.transfer, self.approach, self.lift]

    def to_grasp(self) -> np.ndarray:
        """Transfer then approach as one (N, 7) array (the shared sample appears once)."""
        return np.vstack([self.transfer.q, self.approach.q[1:]])

    def summary(self) -> dict:
        """Durations, sample counts, peak joint speeds and the checks that passed (for JSON)."""
        segments = {}
        for seg in self.segments:
            segments[seg.name] = {
                "duration_s": seg.duration_s,
                "samples": len(seg.q),
                "peak_joint_speed_rad_s": seg.peak_joint_speeds().tolist(),
                **{k: v for k, v in seg.info.items() if isinstance(v, int | float)},
            }
        return {
            **motion_totals(self.segments),
            "segments": segments,
            "pre_grasp_q_rad": self.transfer.q[-1].tolist(),
            "pre_grasp_attempts": self.pre_grasp_attempts,
            "failed_attempts": [attempt.to_json() for attempt in self.failed_attempts],
            "grasp_q_rad": self.approach.q[-1].tolist(),
            "lift_q_rad": self.lift.q[-1].tolist(),
            "checks": {
                "joint_limits": "passed",
                "collision": "passed" if self.collision_checked else "skipped",
            },
        }


def motion_totals(segments: list[Segment]) -> dict:
    """Duration (s), samples, cycle (s) and per-joint peak speed (rad/s) of consecutive
    segments: the figures every motion summary reports, planned or replayed."""
    peak = np.max([seg.peak_joint_speeds() for seg in segments], axis=0)
    return {
        "duration_s": sum(seg.duration_s for seg in segments),
        "samples": sum(len(seg.q) for seg in segments),
        "cycle_s": segments[0].cycle_s,
        "peak_joint_speed_rad_s": peak.tolist(),
    }


def pre_grasp_pose(
    T_B_P: np.ndarray, distance_m: float, direction_P: np.ndarray | None = None
) -> np.ndarray:
    """The grasp pose backed off by ``distance_m`` against the approach direction.

    ``direction_P`` is the way the palm travels on the approach, in the palm frame (default +z,
    along the palm normal); the orientation is the grasp's.
    """
    T = np.array(T_B_P, dtype=float)
    d = np.array([0.0, 0.0, 1.0]) if direction_P is None else np.asarray(direction_P, dtype=float)
    T[:3, 3] = T[:3, 3] - distance_m * (T[:3, :3] @ (d / np.linalg.norm(d)))
    return T


def pre_grasp_candidates(
    kin: ArmKinematics, T_pre: np.ndarray, q_start: np.ndarray, count: int
) -> Iterator[IKSolution]:
    """Distinct IK solutions of the pre-grasp pose, the one nearest the start first.

    ``ArmKinematics.solutions``: after the solution from the start come those from each
    closed-form seed (nearest the start first), then the elbow's null space; solutions within
    0.1 rad of one already given are skipped. The first IK failure propagates (a pose out of
    reach stays out of reach).
    """
    yield from kin.solutions(T_pre, q_start, count)


PLANNING_ERRORS = (TrajectoryError, LimitViolationError, CollisionError, IKError)
"""What one way to the grasp may fail with; the next way is then tried."""


def plan_grasp_motion(
    kin: ArmKinematics,
    cell: CellConfig,
    T_B_P_grasp: np.ndarray,
    q_start: np.ndarray,
    checker: CollisionChecker | None = None,
    alternatives: int = 8,
) -> GraspMotion:
    """Plan, limit-check and (with ``checker``) collision-check the motion for one grasp.

    The pre-grasp configuration nearest the start is tried first, straight from the start and
    then through a point above the pre-grasp at each of ``motion.via_heights_m``, lowest first
    (joint motion there, a straight line down). If a motion breaks a limit, loses its line or
    collides, up to ``alternatives`` other IK solutions of the pre-grasp are tried in turn. If
    none works, the first failure is raised, carrying every attempt (``failed_attempts``, their
    count in ``attempts``) and ending its message with their summary.
    """
    T_grasp = np.asarray(T_B_P_grasp, dtype=float)
    T_pre = pre_grasp_pose(
        T_grasp, cell.motion.approach_distance_m, np.asarray(cell.motion.approach_direction_P)
    )
    q_start = np.asarray(q_start, dtype=float)
    failures: list[tuple[PlanAttempt, MotionError]] = []
    candidates = pre_grasp_candidates(kin, T_pre, q_start, 1 + alternatives)
    for index, pre in enumerate(candidates):
        motion = _plan_candidate(kin, cell, T_grasp, q_start, (index, pre), checker, failures)
        if motion is not None:
            motion.pre_grasp_attempts = len(failures) + 1
            motion.failed_attempts = tuple(attempt for attempt, _ in failures)
            return motion
    assert failures, "pre_grasp_candidates gives at least one solution or raises"
    raise with_attempts(failures[0][1], [attempt for attempt, _ in failures])


def _plan_candidate(
    kin: ArmKinematics,
    cell: CellConfig,
    T_grasp: np.ndarray,
    q_start: np.ndarray,
    candidate: tuple[int, IKSolution],
    checker: CollisionChecker | None,
    failures: list[tuple[PlanAttempt, MotionError]],
) -> GraspMotion | None:
    """The motion through one pre-grasp configuration: direct, then each via height; None
    (the failures appended) when every way fails."""
    index, pre = candidate
    if checker is not None:
        try:  # a pre-grasp configuration that touches something is no candidate at all
            single = Segment("pre_grasp", pre.q[None, :], cell.motion.cycle_s)
            checker.check_segment(single)
            checker.check_self_segment(single)
        except CollisionError as exc:
            failures.append((_attempt(index, None, exc), exc))
            return None
    for via_height_m in (None, *cell.motion.via_heights_m):
        try:
            return _plan_from(kin, cell, T_grasp, q_start, pre, via_height_m, checker)
        except PLANNING_ERRORS as exc:
            failures.append((_attempt(index, via_height_m, exc), exc))
            if getattr(exc, "segment", "transfer") != "transfer":
                return None  # approach and lift do not depend on the way to the pre-grasp
    return None


def _attempt(index: int, via_height_m: float | None, error: MotionError) -> PlanAttempt:
    """The record of one failed way (an error without a segment failed on the transfer: the
    via point's IK)."""
    segment = str(getattr(error, "segment", "transfer"))
    reason = str(error).splitlines()[0] if str(error) else type(error).__name__
    cause = failure_cause(error, segment)
    return PlanAttempt(index, via_height_m, segment, cause, reason)


def _line_settings(kin: ArmKinematics, cell: CellConfig) -> dict:
    """Keyword arguments of ``plan_cartesian_line`` from the cell's motion settings."""
    settings = cell.motion
    return {
        "limits": JointLimits.from_arm(kin.arm),
        "speed_m_s": settings.cartesian_speed_m_s,
        "acceleration_m_s2": settings.cartesian_acceleration_m_s2,
        "jerk_m_s3": settings.cartesian_jerk_m_s3,
        "cycle_s": settings.cycle_s,
        "limit_scale": settings.joint_limit_scale,
        "max_slowdown": settings.max_line_slowdown,
    }


def _via_transfer(
    kin: ArmKinematics, cell: CellConfig, q_start: np.ndarray, pre: IKSolution, via_height_m: float
) -> Segment:
    """Joint motion to a point ``via_height_m`` above the pre-grasp (cell z), then straight
    down to it: one segment, limit-checked as a whole (collision is the caller's)."""
    settings = cell.motion
    limits = JointLimits.from_arm(kin.arm)
    up_in_base = np.linalg.inv(cell.T_W_B())[:3, :3] @ np.array([0.0, 0.0, 1.0])
    T_via = kin.fk(pre.q)
    T_via[:3, 3] += via_height_m * up_in_base
    via = kin.solve(T_via, pre.q)
    to_via = plan_joint_motion(
        q_start,
        via.q,
        limits,
        name="transfer",
        cycle_s=settings.cycle_s,
        limit_scale=settings.joint_limit_scale,
    )
    down = plan_cartesian_line(
        kin,
        via.q,
        kin.fk(pre.q)[:3, 3] - T_via[:3, 3],
        name="transfer",
        **_line_settings(kin, cell),
    )
    # both parts rest where they meet, so one array holds them
    transfer = Segment(
        "transfer",
        np.vstack([to_via.q, down.q[1:]]),
        settings.cycle_s,
        to_via.plan_time_s,
        {"via_height_m": via_height_m},
    )
    check_limits(transfer, limits)
    return transfer


def _plan_from(
    kin: ArmKinematics,
    cell: CellConfig,
    T_grasp: np.ndarray,
    q_start: np.ndarray,
    pre: IKSolution,
    via_height_m: float | None,
    checker: CollisionChecker | None,
) -> GraspMotion:
    """The three segments from one pre-grasp configuration, each checked once planned."""

    def checked(segment: Segment) -> Segment:
        if checker is not None:
            checker.check_segment(segment)
            checker.check_self_segment(segment)
        return segment

    settings = cell.motion
    line = _line_settings(kin, cell)
    R_B_W = np.linalg.inv(cell.T_W_B())[:3, :3]
    lift_dir = R_B_W @ np.asarray(settings.lift_direction_W, dtype=float)
    lift_in_base = lift_dir / np.linalg.norm(lift_dir)
    if via_height_m is None:
        transfer = checked(
            plan_joint_motion(
                q_start,
                pre.q,
                line["limits"],
                name="transfer",
                cycle_s=settings.cycle_s,
                limit_scale=settings.joint_limit_scale,
            )
        )
    else:
        transfer = checked(_via_transfer(kin, cell, q_start, pre, via_height_m))
    q_pre = pre.q if via_height_m is None else transfer.q[-1]
    reached = kin.fk(q_pre)
    approach = checked(
        plan_cartesian_line(kin, q_pre, T_grasp[:3, 3] - reached[:3, 3], name="approach", **line)
    )
    lift = checked(
        plan_cartesian_line(
            kin, approach.q[-1], settings.lift_height_m * lift_in_base, name="lift", **line
        )
    )
    return GraspMotion(transfer, approach, lift, pre, T_grasp, checker is not None)
