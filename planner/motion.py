"""The arm motion for one grasp: transfer to the pre-grasp, straight approach, straight lift.

The pre-grasp pose backs the palm off along its own normal (-z of P) by the cell's approach
distance; the approach runs straight in to the grasp pose; after the hand closes, the lift runs
straight up along the cell's +z. Each segment is limit-checked where it is planned and, with a
``CollisionChecker``, checked against the table and the object before it is returned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.collision import CollisionChecker
from planner.ik import ArmKinematics, IKSolution
from planner.trajectory import JointLimits, Segment, plan_cartesian_line, plan_joint_motion
from softhand.config.cell import CellConfig


@dataclass
class GraspMotion:
    """Segments in execution order; the hand closes between ``approach`` and ``lift``."""

    transfer: Segment
    approach: Segment
    lift: Segment
    pre_grasp: IKSolution
    T_B_P_grasp: np.ndarray
    collision_checked: bool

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
        peak = np.max([seg.peak_joint_speeds() for seg in self.segments], axis=0)
        return {
            "duration_s": sum(seg.duration_s for seg in self.segments),
            "samples": sum(len(seg.q) for seg in self.segments),
            "cycle_s": self.transfer.cycle_s,
            "peak_joint_speed_rad_s": peak.tolist(),
            "segments": segments,
            "pre_grasp_q_rad": self.pre_grasp.q.tolist(),
            "grasp_q_rad": self.approach.q[-1].tolist(),
            "lift_q_rad": self.lift.q[-1].tolist(),
            "checks": {
                "joint_limits": "passed",
                "collision": "passed" if self.collision_checked else "skipped",
            },
        }


def pre_grasp_pose(T_B_P: np.ndarray, distance_m: float) -> np.ndarray:
    """The grasp pose backed off by ``distance_m`` against the palm normal (+z of P)."""
    T = np.array(T_B_P, dtype=float)
    T[:3, 3] = T[:3, 3] - distance_m * T[:3, 2]
    return T


def plan_grasp_motion(
    kin: ArmKinematics,
    cell: CellConfig,
    T_B_P_grasp: np.ndarray,
    q_start: np.ndarray,
    checker: CollisionChecker | None = None,
) -> GraspMotion:
    """Plan, limit-check and (with ``checker``) collision-check the motion for one grasp."""
    settings = cell.motion
    limits = JointLimits.from_arm(kin.arm)
    T_grasp = np.asarray(T_B_P_grasp, dtype=float)
    pre = kin.solve(pre_grasp_pose(T_grasp, settings.approach_distance_m), q_start)
    transfer = plan_joint_motion(
        q_start, pre.q, limits, settings.cycle_s, settings.joint_limit_scale, name="transfer"
    )
    line = {
        "limits": limits,
        "speed_m_s": settings.cartesian_speed_m_s,
        "acceleration_m_s2": settings.cartesian_acceleration_m_s2,
        "jerk_m_s3": settings.cartesian_jerk_m_s3,
        "cycle_s": settings.cycle_s,
        "limit_scale": settings.joint_limit_scale,
    }
    reached = kin.fk(pre.q)
    approach = plan_cartesian_line(
        kin, pre.q, T_grasp[:3, 3] - reached[:3, 3], name="approach", **line
    )
    up_in_base = np.linalg.inv(cell.T_W_B())[:3, :3] @ np.array([0.0, 0.0, 1.0])
    lift = plan_cartesian_line(
        kin, approach.q[-1], settings.lift_height_m * up_in_base, name="lift", **line
    )
    motion = GraspMotion(transfer, approach, lift, pre, T_grasp, checker is not None)
    if checker is not None:
        for segment in motion.segments:
            checker.check_segment(segment)
    return motion
