"""Inverse kinematics of the arm for the palm (or flange) pose in the robot base frame.

Damped least squares on Pinocchio's frame Jacobian (Newton steps on the SE(3) log error, with
joint-limit clamping), started from the current configuration, then from seeds near it, then
from random seeds. The first solution from the start or a nearby seed stays close to the start;
a pose that cannot be reached raises ``IKError`` with the reason and the error left, never a
bad answer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import pinocchio as pin

from arm_driver.config import ArmConfig
from descriptions.arm_urdf import FLANGE_LINK, PALM_LINK, arm_urdf
from planner.motion_errors import MotionError

POSITION_TOLERANCE_M = 1e-8
ORIENTATION_TOLERANCE_RAD = 1e-8
# turns of the third joint (E1) tried from each solution to explore the elbow's null space
ELBOW_OFFSETS_RAD = (0.6, -0.6, 1.2, -1.2)


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


class Frame(StrEnum):
    """The frames a target pose may be given for."""

    PALM = "palm"  # the palm frame P of the hand (the tool frame)
    FLANGE = "flange"  # the arm's flange


class IKFailure(StrEnum):
    """Why IK found no configuration."""

    OUT_OF_REACH = "out_of_reach"  # wrist centre beyond the arm's reach, or inside the elbow's
    JOINT_LIMITS = "joint_limits"  # the best attempt ended against joint limits
    NOT_CONVERGED = "not_converged"  # no seed converged


class IKError(MotionError):
    """No configuration within limits reaches the pose.

    ``reason`` says why (``IKFailure``, a string enum: its value is what ``--json`` prints);
    the residual errors are those of the best attempt.
    """

    def __init__(
        self,
        reason: IKFailure,
        detail: str,
        position_error_m: float,
        orientation_error_rad: float,
        seeds_tried: int,
        best_q: np.ndarray | None,
        joints_at_limit: tuple[str, ...] = (),
    ) -> None:
        self.reason = reason
        self.detail = detail
        self.position_error_m = position_error_m
        self.orientation_error_rad = orientation_error_rad
        self.seeds_tried = seeds_tried
        self.best_q = best_q
        self.joints_at_limit = joints_at_limit
        message = f"IK failed ({reason}): {detail}"
        if math.isfinite(position_error_m):
            message += (
                f"; position error {position_error_m * 1e3:.3f} mm, orientation error "
                f"{math.degrees(orientation_error_rad):.3f} deg after {seeds_tried} seed(s)"
            )
        super().__init__(message)

    def diagnostics(self) -> dict:
        """The failure as plain data (for ``--json``)."""
        return {
            "reason": self.reason,
            "detail": self.detail,
            "position_error_m": _finite_or_none(self.position_error_m),
            "orientation_error_rad": _finite_or_none(self.orientation_error_rad),
            "seeds_tried": self.seeds_tried,
            "joints_at_limit": list(self.joints_at_limit),
            "best_q_rad": None if self.best_q is None else self.best_q.tolist(),
        }


@dataclass(frozen=True)
class IKSolution:
    """A configuration that reaches the target, with the pose it reaches and its errors."""

    q: np.ndarray  # rad, within limits
    pose: np.ndarray  # 4x4 reached frame in the base frame
    position_error_m: float
    orientation_error_rad: float
    iterations: int
    seeds_tried: int
    solve_time_s: float = field(default=0.0)


def _se3(T: np.ndarray) -> pin.SE3:
    return pin.SE3(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


class ArmKinematics:
    """Pinocchio model of the arm with a tool frame (the palm) fixed to the flange."""

    def __init__(self, arm: ArmConfig, T_flange_palm: np.ndarray | None = None) -> None:
        self.arm = arm
        self.model = pin.buildModelFromXML(arm_urdf(arm))
        if self.model.nq != len(arm.joints):
            raise MotionError(f"arm model has {self.model.nq} joints, config has {len(arm.joints)}")
        self.data = self.model.createData()
        self.joint_names = tuple(arm.joint_names)
        self.lower = np.array([j.lower_rad for j in arm.joints])
        self.upper = np.array([j.upper_rad for j in arm.joints])
        flange_id = self.model.getFrameId(FLANGE_LINK)
        flange = self.model.frames[flange_id]
        T_tool = np.eye(4) if T_flange_palm is None else np.asarray(T_flange_palm, dtype=float)
        self.T_flange_palm = T_tool.copy()
        placement = flange.placement * _se3(T_tool)
        self.model.addFrame(
            pin.Frame(PALM_LINK, flange.parentJoint, flange_id, placement, pin.FrameType.OP_FRAME)
        )
        self.data = self.model.createData()
        self.frame_ids = {
            Frame.PALM: self.model.getFrameId(PALM_LINK),
            Frame.FLANGE: self.model.getFrameId(FLANGE_LINK),
        }
        self._reach = self._reach_model()
        self._analytic = self._reach is not None and self._analytic_seeds_work()

    # ----------------------------------------------------------------- forward kinematics
    def fk(self, q: np.ndarray, frame: Frame = Frame.PALM) -> np.ndarray:
        """Pose (4x4) of ``frame`` in the base frame at ``q`` (rad)."""
        fid = self.frame_ids[frame]
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return pin.updateFramePlacement(self.model, self.data, fid).homogeneous

    def smallest_singular_value(self, q: np.ndarray, frame: Frame = Frame.PALM) -> float:
        """Smallest singular value of ``frame``'s 6x7 Jacobian at ``q``: 0 at a singularity.

        Its rows mix units (linear velocity in m/s, angular in rad/s, per rad/s of the joints),
        so it is a distance to a singularity to compare between configurations of this arm.
        """
        fid = self.frame_ids[frame]
        pin.computeJointJacobians(self.model, self.data, np.asarray(q, dtype=float))
        pin.updateFramePlacement(self.model, self.data, fid)
        J = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
        return float(np.linalg.svd(J, compute_uv=False)[-1])

    def joint_origins(self, q: np.ndarray) -> np.ndarray:
        """Origins of the joint frames (7, 3) in the base frame at ``q``."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return np.array([self.data.oMi[i].translation for i in range(1, self.model.njoints)])

    # ----------------------------------------------------------------- reach pre-check
    def _reach_model(self) -> tuple[float, float, np.ndarray] | None:
        """Shoulder/elbow/wrist reach bounds for a 7-axis S-E-W chain, if this arm is one.

        The shoulder is the origin of joint 2, the elbow that of joint 4, the wrist centre that
        of joint 6; the check is kept only if those points behave as such on random
        configurations (it decides nothing when it does not hold).
        """
        if self.model.nq != 7:
            return None
        zero = np.zeros(7)
        o = self.joint_origins(zero)
        L1 = float(np.linalg.norm(o[3] - o[1]))
        L2 = float(np.linalg.norm(o[5] - o[3]))
        elbow_limit = max(abs(self.lower[3]), abs(self.upper[3]))
        # wrist centre in the tool frame: the joint-6 origin seen from the last link
        T_last = self.data.oMi[7].homogeneous
        wrist_in_last = np.linalg.inv(T_last) @ np.append(o[5], 1.0)
        wrist_in_tool = np.linalg.inv(self.T_flange_palm) @ (
            np.linalg.inv(self.model.frames[self.frame_ids[Frame.FLANGE]].placement.homogeneous)
            @ wrist_in_last
        )
        rng = np.random.default_rng(1)
        for _ in range(8):
            q = rng.uniform(self.lower, self.upper)
            o = self.joint_origins(q)
            d = np.linalg.norm(o[5] - o[1])
            expected = math.sqrt(L1 * L1 + L2 * L2 + 2 * L1 * L2 * math.cos(q[3]))
            wrist = self.fk(q, Frame.PALM) @ wrist_in_tool
            if abs(d - expected) > 1e-9 or np.linalg.norm(wrist[:3] - o[5]) > 1e-9:
                return None
        d_max = L1 + L2
        d_min = math.sqrt(
            max(L1 * L1 + L2 * L2 + 2 * L1 * L2 * math.cos(min(elbow_limit, math.pi)), 0.0)
        )
        self._shoulder = self.joint_origins(zero)[1]
        self._arm_lengths = (L1, L2)
        return d_min, d_max, wrist_in_tool

    # ----------------------------------------------------------------- analytic seeds
    def analytic_seeds(self, T_palm: np.ndarray) -> list[np.ndarray]:
        """Closed-form configurations with the third joint at zero (up to 8), as IK seeds.

        With that joint locked the arm is a 6-axis shoulder-elbow-spherical-wrist chain: the
        wrist centre fixes the first, second and fourth joints (two shoulder and two elbow
        branches), the remaining rotation the wrist joints (two branches). Angles are wrapped
        to (-pi, pi] but not clipped; a seed may lie outside the limits.
        """
        if self._reach is None:
            return []
        L1, L2 = self._arm_lengths
        wrist = (T_palm @ self._reach[2])[:3] - self._shoulder
        rho, h = math.hypot(wrist[0], wrist[1]), float(wrist[2])
        c3 = (wrist @ wrist - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
        c3 = min(1.0, max(-1.0, c3))
        flange = self.model.frames[self.frame_ids[Frame.FLANGE]].placement.rotation
        R_last = T_palm[:3, :3] @ (flange @ self.T_flange_palm[:3, :3]).T
        seeds = []
        base_angle = math.atan2(wrist[1], wrist[0])
        for q1, r in ((base_angle, rho), (base_angle + math.pi, -rho)):
            for q4 in (math.acos(c3), -math.acos(c3)):
                phi = math.atan2(r, h) - math.atan2(L2 * math.sin(q4), L1 + L2 * math.cos(q4))
                q = np.array([q1, -phi, 0.0, q4, 0.0, 0.0, 0.0])
                pin.forwardKinematics(self.model, self.data, q)
                R = self.data.oMi[4].rotation.T @ R_last  # = Rz(q5) Ry(-q6) Rz(q7)
                beta = math.atan2(math.hypot(R[0, 2], R[1, 2]), R[2, 2])
                alpha = math.atan2(R[1, 2], R[0, 2])
                gamma = math.atan2(R[2, 1], -R[2, 0])
                for q5, q6, q7 in ((alpha, -beta, gamma), (alpha + math.pi, beta, gamma + math.pi)):
                    seed = q.copy()
                    seed[4:] = (q5, q6, q7)
                    seeds.append(np.mod(seed + math.pi, 2.0 * math.pi) - math.pi)
        return seeds

    def _analytic_seeds_work(self) -> bool:
        """Keep the closed-form seeds only if they reproduce poses of this arm exactly."""
        rng = np.random.default_rng(2)
        for _ in range(8):
            q = rng.uniform(0.8 * self.lower, 0.8 * self.upper)
            q[2] = 0.0
            T = self.fk(q)
            errors = [pose_errors(self.fk(seed), T) for seed in self.analytic_seeds(T)]
            if not errors or min(p + a for p, a in errors) > 1e-9:
                return False
        return True

    def wrist_centre(self, T_palm: np.ndarray) -> np.ndarray | None:
        """The wrist centre (origin of the sixth joint, base frame) the palm pose fixes, or None
        when this arm is not a shoulder-elbow-wrist chain. No IK solution can move it."""
        if self._reach is None:
            return None
        return (np.asarray(T_palm, dtype=float) @ self._reach[2])[:3]

    def shoulder_reach(self) -> tuple[np.ndarray, float] | None:
        """The shoulder (origin of the second joint, base frame) and the longest shoulder to
        wrist-centre distance (m), or None when this arm is not a shoulder-elbow-wrist chain."""
        if self._reach is None:
            return None
        return self._shoulder.copy(), self._reach[1]

    def reach_problem(self, T_target: np.ndarray, frame: Frame = Frame.PALM) -> str | None:
        """Why the pose is surely out of reach, or None when the pre-check cannot tell."""
        if self._reach is None:
            return None
        d_min, d_max, wrist_in_tool = self._reach
        T = T_target if frame == Frame.PALM else T_target @ self.T_flange_palm
        wrist = (T @ wrist_in_tool)[:3]
        d = float(np.linalg.norm(wrist - self._shoulder))
        if d > d_max + 1e-6:
            return f"wrist centre {d:.4f} m from the shoulder, the arm reaches {d_max:.4f} m"
        if d < d_min - 1e-6:
            return (
                f"wrist centre {d:.4f} m from the shoulder, "
                f"the elbow limit allows no less than {d_min:.4f} m"
            )
        return None

    # ----------------------------------------------------------------- inverse kinematics
    def _descend(
        self,
        q: np.ndarray,
        target: pin.SE3,
        fid: int,
        max_iterations: int,
        pos_tol: float,
        rot_tol: float,
    ) -> tuple[np.ndarray, float, float, int]:
        """Damped least-squares Newton steps from ``q``: (q, position error, angle error, steps)."""
        model, data = self.model, self.data
        lower, upper = self.lower, self.upper
        eye6 = np.eye(6)
        previous = math.inf
        stalled = 0
        pos_err = rot_err = math.inf
        for iteration in range(1, max_iterations + 1):
            pin.computeJointJacobians(model, data, q)
            oMf = pin.updateFramePlacement(model, data, fid)
            dM = oMf.actInv(target)
            err = pin.log6(dM).vector
            pos_err = float(np.linalg.norm(target.translation - oMf.translation))
            rot_err = float(np.linalg.norm(err[3:]))
            if pos_err < pos_tol and rot_err < rot_tol:
                return q, pos_err, rot_err, iteration
            total = pos_err + 0.1 * rot_err
            if total > 0.999 * previous:
                stalled += 1
                if stalled >= 4:
                    break
            else:
                stalled = 0
            previous = min(previous, total)
            J = pin.Jlog6(dM.inverse()) @ pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            damping = 1e-8 + 1e-2 * min(total, 1.0)
            dq = J.T @ np.linalg.solve(J @ J.T + damping * eye6, err)
            # joints held at a limit by the step drop out of it, so the others take over
            blocked = ((q <= lower) & (dq < 0.0)) | ((q >= upper) & (dq > 0.0))
            if blocked.any():
                J[:, blocked] = 0.0
                dq = J.T @ np.linalg.solve(J @ J.T + damping * eye6, err)
            step = float(np.max(np.abs(dq)))
            if step > 1.0:
                dq *= 1.0 / step
            q = np.clip(q + dq, lower, upper)
        return q, pos_err, rot_err, iteration

    def _seeds(
        self,
        T_target: np.ndarray,
        frame: Frame,
        q_start: np.ndarray,
        extra: list[np.ndarray],
        seed: int,
    ) -> Iterator[np.ndarray]:
        """Start configurations in the order tried, each within the limits.

        The start itself, the caller's extra seeds, the closed-form seeds nearest the start
        first, one neighbour of the start, then uniform random configurations (from ``seed``).
        Later seeds are only computed when earlier ones failed.
        """
        lower, upper = self.lower, self.upper
        yield np.clip(q_start, lower, upper)
        for q in extra:
            yield np.clip(np.asarray(q, dtype=float), lower, upper)
        if self._analytic:
            T_palm = T_target if frame == Frame.PALM else T_target @ self.T_flange_palm
            closed_form = [np.clip(q, lower, upper) for q in self.analytic_seeds(T_palm)]
            closed_form.sort(key=lambda q: float(np.sum((q - q_start) ** 2)))
            yield from closed_form
        rng = np.random.default_rng(seed)
        yield np.clip(
            q_start + rng.normal(0.0, 0.15, q_start.shape) * (upper - lower), lower, upper
        )
        while True:
            yield rng.uniform(lower, upper)

    def solve(
        self,
        T_target: np.ndarray,
        q_start: np.ndarray,
        frame: Frame = Frame.PALM,
        *,
        max_seeds: int = 40,
        max_iterations: int = 60,
        position_tolerance_m: float = POSITION_TOLERANCE_M,
        orientation_tolerance_rad: float = ORIENTATION_TOLERANCE_RAD,
        seed: int = 0,
        extra_seeds: list[np.ndarray] | None = None,
    ) -> IKSolution:
        """Configuration (rad, within limits) that puts ``frame`` at ``T_target`` (base frame).

        Tries ``q_start`` first, then ``extra_seeds``, then closed-form seeds nearest the
        start, then a neighbour of the start and random configurations (from ``seed``: same
        inputs, same answer). Raises ``IKError``.
        """
        started = time.perf_counter()
        if frame not in self.frame_ids:
            raise ValueError(f"frame must be one of {sorted(self.frame_ids)}, not {frame!r}")
        T_target = np.asarray(T_target, dtype=float)
        q_start = np.asarray(q_start, dtype=float)
        if q_start.shape != (self.model.nq,):
            raise ValueError(f"q_start must have {self.model.nq} values, not shape {q_start.shape}")
        problem = self.reach_problem(T_target, frame)
        if problem is not None:
            raise IKError(IKFailure.OUT_OF_REACH, problem, math.nan, math.nan, 0, None)
        fid = self.frame_ids[frame]
        target = _se3(T_target)
        best: tuple[float, np.ndarray, float, float] | None = None
        iterations = 0
        seeds = self._seeds(T_target, frame, q_start, extra_seeds or [], seed)
        for attempt in range(max_seeds):
            q0 = next(seeds)
            q, pos_err, rot_err, its = self._descend(
                q0, target, fid, max_iterations, position_tolerance_m, orientation_tolerance_rad
            )
            iterations += its
            if pos_err < position_tolerance_m and rot_err < orientation_tolerance_rad:
                pose = self.data.oMf[fid].homogeneous
                return IKSolution(
                    q=q,
                    pose=pose,
                    position_error_m=pos_err,
                    orientation_error_rad=rot_err,
                    iterations=iterations,
                    seeds_tried=attempt + 1,
                    solve_time_s=time.perf_counter() - started,
                )
            score = pos_err + 0.1 * rot_err
            if best is None or score < best[0]:
                best = (score, q.copy(), pos_err, rot_err)
        assert best is not None
        _, q_best, pos_err, rot_err = best
        at_limit = tuple(
            name
            for name, value, lo, hi in zip(
                self.joint_names, q_best, self.lower, self.upper, strict=True
            )
            if value <= lo + 1e-6 or value >= hi - 1e-6
        )
        if at_limit:
            raise IKError(
                IKFailure.JOINT_LIMITS,
                f"best attempt stopped against the limits of {', '.join(at_limit)}",
                pos_err,
                rot_err,
                max_seeds,
                q_best,
                at_limit,
            )
        raise IKError(
            IKFailure.NOT_CONVERGED, "no seed converged", pos_err, rot_err, max_seeds, q_best
        )

    def solutions(
        self,
        T_target: np.ndarray,
        q_start: np.ndarray,
        count: int,
        frame: Frame = Frame.PALM,
        elbow_offsets_rad: tuple[float, ...] = ELBOW_OFFSETS_RAD,
    ) -> Iterator[IKSolution]:
        """Up to ``count`` distinct configurations reaching the pose, the one from the start first.

        After the solution ``solve`` gives from ``q_start`` come those from each closed-form seed
        (nearest the start first), then the elbow's null space: each solution found so far with
        its third joint (E1) turned by ``elbow_offsets_rad``, descended back onto the pose. A
        7-axis arm reaches most poses along a circle of elbow positions; the closed-form seeds
        have E1 at zero only, so a pose whose E1 = 0 configurations touch the table or a limit
        can still have a good one there. Solutions within 0.1 rad (every joint) of one already
        given are skipped. The first ``IKError`` propagates (a pose out of reach stays so).
        """
        first = self.solve(T_target, q_start, frame)
        yield first
        given = [first]
        T_palm = T_target if frame == Frame.PALM else T_target @ self.T_flange_palm
        seeds = sorted(
            self.analytic_seeds(T_palm) if self._analytic else [],
            key=lambda q: float(np.sum((q - q_start) ** 2)),
        )

        def fresh(seed: np.ndarray) -> IKSolution | None:
            try:
                found = self.solve(
                    T_target, np.clip(seed, self.lower, self.upper), frame, max_seeds=1
                )
            except IKError:
                return None
            if all(np.max(np.abs(found.q - g.q)) > 0.1 for g in given):
                return found
            return None

        for seed in seeds:
            if len(given) >= count:
                return
            found = fresh(seed)
            if found is not None:
                given.append(found)
                yield found
        for offset in elbow_offsets_rad:
            for base in list(given):
                if len(given) >= count:
                    return
                seed = base.q.copy()
                seed[2] += offset
                found = fresh(seed)
                if found is not None:
                    given.append(found)
                    yield found

    def track(
        self,
        T_target: np.ndarray,
        q_previous: np.ndarray,
        frame: Frame = Frame.PALM,
        max_iterations: int = 30,
    ) -> tuple[np.ndarray, float, float]:
        """One IK from the previous configuration only (no restarts), for paths sampled finely.

        Returns q and the position/orientation error left; the caller decides what is too much.
        """
        q, pos_err, rot_err, _ = self._descend(
            np.asarray(q_previous, dtype=float),
            _se3(np.asarray(T_target, dtype=float)),
            self.frame_ids[frame],
            max_iterations,
            1e-9,
            1e-9,
        )
        return q, pos_err, rot_err


def pose_errors(T_reached: np.ndarray, T_target: np.ndarray) -> tuple[float, float]:
    """Position error (m) and orientation error (rad) between two poses (4x4)."""
    position = float(np.linalg.norm(T_reached[:3, 3] - T_target[:3, 3]))
    R = T_reached[:3, :3].T @ T_target[:3, :3]
    return position, float(np.linalg.norm(pin.log3(R)))
