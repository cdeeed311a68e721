"""Joint trajectories sampled at the FRI cycle: ruckig joint motion, straight Cartesian lines.

Every segment is an (N, 7) array of joint positions in rad, sample ``k`` at ``k * cycle_s``,
starting and ending at rest: exactly what the FRI driver's ``Arm.follow_trajectory`` takes.
Before a segment leaves this module it is checked sample by sample against the position,
velocity and acceleration limits (finite differences of the samples, i.e. what the robot will be
commanded); a violation raises ``LimitViolationError`` naming the sample and the joint.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import ruckig

from arm_driver.config import ArmConfig
from planner.ik import ArmKinematics, Frame
from planner.motion_errors import MotionError

LIMIT_TOLERANCE = 1e-9  # absolute slack on checks (rad, rad/s, rad/s^2): rounding only
AT_LIMIT_RAD = 1e-4  # a joint this near a position limit counts as stopped there (IK clamps)


class TrajectoryError(MotionError):
    """A trajectory could not be planned (ruckig refused, the path left the workspace)."""


class LimitViolationError(MotionError):
    """A sampled trajectory breaks a joint limit: which segment, sample, joint and quantity."""

    def __init__(
        self, segment: str, sample: int, joint: str, quantity: str, value: float, limit: float
    ) -> None:
        self.segment = segment
        self.sample = sample
        self.joint = joint
        self.quantity = quantity
        self.value = value
        self.limit = limit
        super().__init__(
            f"segment {segment!r} sample {sample}: joint {joint} {quantity} {value:.6g} "
            f"beyond its limit {limit:.6g}"
        )


class PathTrackingError(TrajectoryError):
    """IK along a Cartesian line lost the path at a sample (singularity or joint limit)."""

    def __init__(self, segment: str, sample: int, position_error_m: float, angle_error_rad: float):
        self.segment = segment
        self.sample = sample
        self.position_error_m = position_error_m
        self.angle_error_rad = angle_error_rad
        super().__init__(
            f"segment {segment!r} sample {sample}: IK along the line left the path by "
            f"{position_error_m * 1e3:.4f} mm / {math.degrees(angle_error_rad):.4f} deg"
        )


class LineSlowdownError(TrajectoryError):
    """A Cartesian line would have to be slowed by more than the cell allows, and would crawl.

    On the lab cell this is a joint running into its position limit mid-line: IK holds it
    there and the others change speed at once, a kink whose acceleration falls only as fast as
    the line is slowed (not as its square), so slowing the whole line does not converge; near
    a singularity the joints race too. Where it happens: the line's sample, how far along the
    line that is, the joint whose velocity or acceleration needs the slow-down, the slow-down
    (cumulative over the tries) against ``max_slowdown``, the joints at a position limit there
    and the smallest singular value of the palm Jacobian
    (``ArmKinematics.smallest_singular_value``).
    """

    def __init__(
        self,
        segment: str,
        sample: int,
        along_m: float,
        length_m: float,
        joint: str,
        quantity: str,
        slowdown: float,
        max_slowdown: float,
        singular_value: float,
        joints_at_limit: tuple[str, ...] = (),
    ) -> None:
        self.segment = segment
        self.sample = sample
        self.along_m = along_m
        self.length_m = length_m
        self.joint = joint
        self.quantity = quantity
        self.slowdown = slowdown
        self.max_slowdown = max_slowdown
        self.singular_value = singular_value
        self.joints_at_limit = joints_at_limit
        stopped = ", ".join(joints_at_limit) or "none"
        super().__init__(
            f"segment {segment!r} line sample {sample} ({along_m:.4f} m of {length_m:.4f} m "
            f"along it): joint {joint} {quantity} needs the line {slowdown:.3g} times slower, "
            f"beyond the allowed {max_slowdown:.3g}; joints at a position limit there: "
            f"{stopped}; smallest singular value of the palm Jacobian {singular_value:.3g}"
        )

    def diagnostics(self) -> dict:
        """The refusal as plain data (for ``--json``)."""
        return {
            "along_line_m": self.along_m,
            "line_length_m": self.length_m,
            "slowdown": self.slowdown,
            "max_slowdown": self.max_slowdown,
            "singular_value": self.singular_value,
            "joints_at_limit": list(self.joints_at_limit),
        }


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits of the arm (arrays of 7): position, velocity, acceleration, jerk."""

    names: tuple[str, ...]
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    velocity_rad_s: np.ndarray
    acceleration_rad_s2: np.ndarray
    jerk_rad_s3: np.ndarray

    @classmethod
    def from_arm(cls, arm: ArmConfig) -> JointLimits:
        joints = arm.joints
        return cls(
            names=tuple(arm.joint_names),
            lower_rad=np.array([j.lower_rad for j in joints]),
            upper_rad=np.array([j.upper_rad for j in joints]),
            velocity_rad_s=np.array([j.velocity_rad_s for j in joints]),
            acceleration_rad_s2=np.array([j.acceleration_rad_s2 for j in joints]),
            jerk_rad_s3=np.array([j.jerk_rad_s3 for j in joints]),
        )


@dataclass
class Segment:
    """One piece of motion: joint positions (N, 7) in rad sampled every ``cycle_s``."""

    name: str
    q: np.ndarray
    cycle_s: float
    plan_time_s: float = 0.0  # time spent computing it (ruckig only, for joint segments)
    info: dict = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return (len(self.q) - 1) * self.cycle_s

    def joint_velocities(self) -> np.ndarray:
        """Finite-difference joint velocities (N-1, 7) in rad/s."""
        return np.diff(self.q, axis=0) / self.cycle_s

    def peak_joint_speeds(self) -> np.ndarray:
        """Largest |velocity| of each joint over the segment (rad/s)."""
        if len(self.q) < 2:
            return np.zeros(self.q.shape[1])
        return np.max(np.abs(self.joint_velocities()), axis=0)


def check_limits(segment: Segment, limits: JointLimits) -> None:
    """Raise ``LimitViolationError`` at the first sample that breaks a limit.

    The arm is taken to rest before the first sample and after the last (the FRI driver holds
    the last command), so a segment that starts or ends moving is caught too.
    """
    q = segment.q
    if q.ndim != 2 or q.shape[1] != len(limits.names):
        raise TrajectoryError(
            f"segment {segment.name!r}: expected (N, {len(limits.names)}) samples"
        )
    if not np.all(np.isfinite(q)):
        k, j = np.argwhere(~np.isfinite(q))[0]
        raise LimitViolationError(
            segment.name, int(k), limits.names[j], "position", float(q[k, j]), math.nan
        )
    bad = (q > limits.upper_rad + LIMIT_TOLERANCE) | (q < limits.lower_rad - LIMIT_TOLERANCE)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        limit = limits.upper_rad[j] if q[k, j] > limits.upper_rad[j] else limits.lower_rad[j]
        raise LimitViolationError(
            segment.name, int(k), limits.names[j], "position", float(q[k, j]), float(limit)
        )
    dt = segment.cycle_s
    padded = np.vstack([q[:1], q, q[-1:]])
    velocity = np.diff(padded, axis=0) / dt  # row k: from sample k-1 into sample k
    acceleration = np.diff(padded, n=2, axis=0) / (dt * dt)  # row k: around sample k
    for quantity, values, bound in (
        ("velocity", velocity, limits.velocity_rad_s),
        ("acceleration", acceleration, limits.acceleration_rad_s2),
    ):
        bad = np.abs(values) > bound + LIMIT_TOLERANCE
        if bad.any():
            k, j = np.argwhere(bad)[0]
            raise LimitViolationError(
                segment.name,
                min(int(k), len(q) - 1),
                limits.names[j],
                quantity,
                float(values[k, j]),
                float(bound[j]),
            )


def plan_joint_motion(
    q_start: np.ndarray,
    q_goal: np.ndarray,
    limits: JointLimits,
    cycle_s: float = 0.001,
    limit_scale: float = 0.95,
    name: str = "transfer",
) -> Segment:
    """Time-optimal, jerk-limited, synchronised joint motion from rest to rest (ruckig).

    Planned with ``limit_scale`` times the velocity, acceleration and jerk limits, sampled
    every ``cycle_s`` with the duration rounded up to whole cycles, then checked.
    """
    q_start = np.asarray(q_start, dtype=float)
    q_goal = np.asarray(q_goal, dtype=float)
    dof = len(limits.names)
    for label, q in (("start", q_start), ("goal", q_goal)):
        if q.shape != (dof,):
            raise TrajectoryError(f"{name}: {label} configuration must have {dof} values")
        outside = (q < limits.lower_rad - LIMIT_TOLERANCE) | (
            q > limits.upper_rad + LIMIT_TOLERANCE
        )
        if outside.any():
            j = int(np.argmax(outside))
            raise TrajectoryError(
                f"{name}: {label} configuration has joint {limits.names[j]} at {q[j]:.6f} rad, "
                "outside its limits"
            )
    otg = ruckig.Ruckig(dof, cycle_s)
    inp = ruckig.InputParameter(dof)
    inp.current_position = q_start.tolist()
    inp.target_position = q_goal.tolist()
    inp.current_velocity = inp.current_acceleration = [0.0] * dof
    inp.target_velocity = inp.target_acceleration = [0.0] * dof
    inp.max_velocity = (limit_scale * limits.velocity_rad_s).tolist()
    inp.max_acceleration = (limit_scale * limits.acceleration_rad_s2).tolist()
    inp.max_jerk = (limit_scale * limits.jerk_rad_s3).tolist()
    inp.max_position = limits.upper_rad.tolist()
    inp.min_position = limits.lower_rad.tolist()
    inp.duration_discretization = ruckig.DurationDiscretization.Discrete
    trajectory = ruckig.Trajectory(dof)
    started = time.perf_counter()
    result = otg.calculate(inp, trajectory)
    plan_time = time.perf_counter() - started
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise TrajectoryError(f"{name}: ruckig could not plan the joint motion ({result.name})")
    steps = max(round(trajectory.duration / cycle_s), 1)
    q = np.empty((steps + 1, dof))
    for k in range(steps):
        q[k] = trajectory.at_time(k * cycle_s)[0]
    q[steps] = q_goal
    q[0] = q_start
    segment = Segment(name, q, cycle_s, plan_time, {"ruckig_duration_s": trajectory.duration})
    check_limits(segment, limits)
    return segment


def _path_profile(
    length_m: float, speed: float, acceleration: float, jerk: float, cycle_s: float
) -> np.ndarray:
    """Arc length s(t) (m) at every cycle: jerk-limited, rest to rest, over ``length_m``."""
    otg = ruckig.Ruckig(1, cycle_s)
    inp = ruckig.InputParameter(1)
    inp.current_position = [0.0]
    inp.target_position = [length_m]
    inp.max_velocity = [speed]
    inp.max_acceleration = [acceleration]
    inp.max_jerk = [jerk]
    inp.duration_discretization = ruckig.DurationDiscretization.Discrete
    trajectory = ruckig.Trajectory(1)
    result = otg.calculate(inp, trajectory)
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise TrajectoryError(f"ruckig could not time the Cartesian path ({result.name})")
    steps = max(round(trajectory.duration / cycle_s), 1)
    s = np.array([trajectory.at_time(k * cycle_s)[0][0] for k in range(steps)] + [length_m])
    return np.clip(s, 0.0, length_m)


def joint_demand(
    segment: Segment, limits: JointLimits, limit_scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """|joint velocity| and |joint acceleration| of the samples over ``limit_scale`` times
    their limits: rows (N-1, 7) between samples k and k + 1, and (N-2, 7) around sample k + 1.

    A line whose largest velocity ratio, or square root of acceleration ratio, is r needs
    slowing r times (uniform time scaling divides velocities by r, accelerations by r**2).
    """
    velocity = np.abs(segment.joint_velocities()) / (limit_scale * limits.velocity_rad_s)
    accel = (
        np.abs(np.diff(segment.q, n=2, axis=0))
        / (segment.cycle_s * segment.cycle_s)
        / (limit_scale * limits.acceleration_rad_s2)
    )
    return velocity, accel


def plan_cartesian_line(
    kin: ArmKinematics,
    q_start: np.ndarray,
    displacement_m: np.ndarray,
    limits: JointLimits,
    speed_m_s: float,
    acceleration_m_s2: float,
    jerk_m_s3: float,
    cycle_s: float = 0.001,
    limit_scale: float = 0.95,
    name: str = "line",
    frame: Frame = Frame.PALM,
    max_slowdown: float = math.inf,
) -> Segment:
    """Move ``frame`` along a straight line by ``displacement_m`` (base frame), orientation held.

    The arc length follows a jerk-limited profile under the Cartesian speed limit; IK runs at
    every sample from the previous one. If joints would move faster than ``limit_scale`` times
    their limits, the whole line is slowed in time (up to three times) before the final check.
    A line that would need slowing by more than ``max_slowdown`` in all (the cell's
    ``motion.max_line_slowdown``) raises ``LineSlowdownError`` at once instead of crawling.
    """
    q_start = np.asarray(q_start, dtype=float)
    displacement = np.asarray(displacement_m, dtype=float)
    length = float(np.linalg.norm(displacement))
    if length < 1e-9:
        return Segment(name, q_start[None, :].copy(), cycle_s)
    direction = displacement / length
    T0 = kin.fk(q_start, frame)
    speed, acceleration, jerk = speed_m_s, acceleration_m_s2, jerk_m_s3
    slowdown = 1.0  # of the line planned so far against the Cartesian limits given
    for _attempt in range(4):
        s = _path_profile(length, speed, acceleration, jerk, cycle_s)
        q = np.empty((len(s), len(q_start)))
        q[0] = q_start
        target = T0.copy()
        for k in range(1, len(s)):
            target[:3, 3] = T0[:3, 3] + s[k] * direction
            q[k], pos_err, rot_err = kin.track(target, q[k - 1], frame)
            if pos_err > 1e-6 or rot_err > 1e-6:
                raise PathTrackingError(name, k, pos_err, rot_err)
        segment = Segment(
            name,
            q,
            cycle_s,
            0.0,
            {"length_m": length, "speed_m_s": speed, "acceleration_m_s2": acceleration},
        )
        velocity, accel = joint_demand(segment, limits, limit_scale)
        ratio = max(float(velocity.max(initial=0.0)), math.sqrt(float(accel.max(initial=0.0))))
        if ratio <= 1.0:
            break
        slow = 1.05 * ratio
        if slowdown * slow > max_slowdown:
            raise _slowdown_error(
                kin, segment, s, (velocity, accel), slowdown * slow, limits, frame, max_slowdown
            )
        slowdown *= slow
        speed, acceleration, jerk = speed / slow, acceleration / slow**2, jerk / slow**3
    check_limits(segment, limits)
    return segment


def _slowdown_error(
    kin: ArmKinematics,
    segment: Segment,
    s_m: np.ndarray,
    ratios: tuple[np.ndarray, np.ndarray],
    slowdown: float,
    limits: JointLimits,
    frame: Frame,
    max_slowdown: float,
) -> LineSlowdownError:
    """The refusal of a line that needs slowing by ``slowdown``: at its worst sample.

    ``ratios`` are the joint velocities and accelerations over their scaled limits, rows
    between samples k and k + 1 and around sample k + 1; an acceleration ratio counts by its
    square root, the slow-down it needs.
    """
    velocity, accel = ratios
    if velocity.max(initial=0.0) >= math.sqrt(accel.max(initial=0.0)):
        quantity, worst = "velocity", velocity
    else:
        quantity, worst = "acceleration", accel
    row, j = np.unravel_index(int(np.argmax(worst)), worst.shape)
    sample = int(row) + 1
    q = segment.q[sample]
    near = (q <= limits.lower_rad + AT_LIMIT_RAD) | (q >= limits.upper_rad - AT_LIMIT_RAD)
    return LineSlowdownError(
        segment.name,
        sample,
        float(s_m[sample]),
        float(s_m[-1]),
        limits.names[int(j)],
        quantity,
        slowdown,
        max_slowdown,
        kin.smallest_singular_value(q, frame),
        tuple(name for name, at in zip(limits.names, near, strict=True) if at),
    )
