"""How much slowing the lab cell's straight lines need: the basis of ``motion.max_line_slowdown``.

Grasp poses spread over the lab table (palm down at random yaw, and palm sideways, at random
places and heights; a fixed seed), each pre-grasp configuration the planner would try
(``ArmKinematics.solutions`` from the cell's home, up to 9), and for each the three lines
the planner plans there: the approach (0.10 m along the palm normal), the lift (0.10 m up)
and a via's way down (0.15 m down onto the pre-grasp). Each line is planned at the cell's
Cartesian limits and its joint demand taken at that timing (``joint_demand``: the slow-down
it needs, 1 or less when none); with ``--unbounded``, a line needing slowing up to 5 times is
also slowed as the planner did before ``motion.max_line_slowdown`` (up to three tries, then
the limit check). No collision check: this is about the joints only.

Per line it records the slow-down needed and the smallest singular value of the palm Jacobian
along the line (every 10th sample; at the worst sample for a line needing slowing, with the
joints at a position limit there), and prints how many lines fall in each band. Nothing here
is a test.

    .venv/bin/python benchmarks/line_slowdown.py            # 40 poses
    .venv/bin/python benchmarks/line_slowdown.py --poses 80 --json
    .venv/bin/python benchmarks/line_slowdown.py --unbounded   # and each slowed as before
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
import time

import numpy as np
from scipy.spatial.transform import Rotation

from arm_driver.config import load_arm
from descriptions.cell import CellConfig, load_cell
from planner.ik import ArmKinematics, IKError
from planner.motion import pre_grasp_pose
from planner.trajectory import (
    JointLimits,
    LimitViolationError,
    LineSlowdownError,
    PathTrackingError,
    joint_demand,
    plan_cartesian_line,
)

BANDS = (1.0, 1.5, 2.0, 3.0, 5.0, math.inf)  # upper edges of the slow-down bands printed
# --unbounded slows lines needing up to this much as before; one needing more is a crawl of
# over 6.5 s per 0.1 m whatever it ends as, and slowing it costs up to 90 CPU s
UNBOUNDED_UP_TO = 5.0


def random_grasps(count: int, seed: int) -> list[tuple[str, np.ndarray]]:
    """Palm poses in B over the lab table (x 0.35-0.75 m, y -0.3-0.3 m): two in three palm
    down at 0.05-0.30 m, one in three palm sideways (normal horizontal) at 0.10-0.35 m."""
    rng = np.random.default_rng(seed)
    grasps = []
    for k in range(count):
        x, y = rng.uniform(0.35, 0.75), rng.uniform(-0.3, 0.3)
        yaw = rng.uniform(-math.pi, math.pi)
        T = np.eye(4)
        if k % 3 < 2:
            T[:3, :3] = Rotation.from_euler("z", yaw).as_matrix() @ np.diag([-1.0, 1.0, -1.0])
            T[:3, 3] = (x, y, rng.uniform(0.05, 0.30))
            grasps.append(("top", T))
        else:  # palm normal horizontal, fingers up
            turn = Rotation.from_euler("z", yaw).as_matrix()
            T[:3, :3] = turn @ Rotation.from_euler("x", math.pi / 2).as_matrix()
            T[:3, 3] = (x, y, rng.uniform(0.10, 0.35))
            grasps.append(("side", T))
    return grasps


def unbounded(
    kin: ArmKinematics, cell: CellConfig, q_start: np.ndarray, displacement_m: np.ndarray
) -> dict:
    """The line as the planner slowed it before the bound: passed or refused, its slow-down
    in all and its duration (s), and the CPU seconds it took."""
    m = cell.motion
    started = time.process_time()
    try:
        segment = plan_cartesian_line(
            kin,
            q_start,
            displacement_m,
            JointLimits.from_arm(kin.arm),
            m.cartesian_speed_m_s,
            m.cartesian_acceleration_m_s2,
            m.cartesian_jerk_m_s3,
            m.cycle_s,
            m.joint_limit_scale,
        )
    except LimitViolationError as exc:
        return {"passed": False, "cpu_s": time.process_time() - started, "reason": str(exc)}
    return {
        "passed": True,
        "slowdown": m.cartesian_speed_m_s / segment.info["speed_m_s"],
        "duration_s": segment.duration_s,
        "cpu_s": time.process_time() - started,
    }


def line_record(
    kin: ArmKinematics,
    cell: CellConfig,
    q_start: np.ndarray,
    displacement_m: np.ndarray,
    slowed: bool = False,
) -> dict:
    """The slow-down one line needs at the cell's Cartesian limits, and how near a
    singularity it passes."""
    m = cell.motion
    limits = JointLimits.from_arm(kin.arm)
    try:  # max_slowdown 1: the line at its nominal timing, refused if it needs any slowing
        segment = plan_cartesian_line(
            kin,
            q_start,
            displacement_m,
            limits,
            m.cartesian_speed_m_s,
            m.cartesian_acceleration_m_s2,
            m.cartesian_jerk_m_s3,
            m.cycle_s,
            m.joint_limit_scale,
            max_slowdown=1.0,
        )
    except LineSlowdownError as exc:
        return {
            "slowdown": exc.slowdown / 1.05,  # the planner's try adds 5 % on top of the need
            "singular_value": exc.singular_value,
            "joints_at_limit": list(exc.joints_at_limit),
            "unbounded": (
                unbounded(kin, cell, q_start, displacement_m)
                if slowed and exc.slowdown / 1.05 <= UNBOUNDED_UP_TO
                else None
            ),
        }
    except PathTrackingError:
        return {
            "slowdown": None,
            "singular_value": None,
            "joints_at_limit": [],
        }  # the line is lost: not timing
    velocity, accel = joint_demand(segment, limits, m.joint_limit_scale)
    demand = max(float(velocity.max(initial=0.0)), math.sqrt(float(accel.max(initial=0.0))))
    sigma = min(kin.smallest_singular_value(q) for q in segment.q[::10])
    return {"slowdown": demand, "singular_value": sigma, "joints_at_limit": [], "unbounded": None}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", default="lab")
    parser.add_argument("--poses", type=int, default=40)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument(
        "--unbounded", action="store_true", help="also slow the lines as before the bound"
    )
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    args = parser.parse_args()
    cell = load_cell(args.cell)
    arm = load_arm(cell.arm)
    kin = ArmKinematics(arm, cell.hand_mount.T_flange_P())
    home = np.asarray(cell.home_q_rad, dtype=float)
    up_B = np.linalg.inv(cell.T_W_B())[:3, :3] @ np.array([0.0, 0.0, 1.0])
    m = cell.motion
    print(f"load average {os.getloadavg()[0]:.1f}", file=sys.stderr)
    started = time.process_time()
    records = []
    for pose, (kind, T_grasp) in enumerate(random_grasps(args.poses, args.seed)):
        T_pre = pre_grasp_pose(T_grasp, m.approach_distance_m, np.asarray(m.approach_direction_P))
        try:
            solutions = list(kin.solutions(T_pre, home, 9))
        except IKError:
            continue
        for candidate, pre in enumerate(solutions):
            lines = {"approach": (pre.q, T_grasp[:3, 3] - T_pre[:3, 3])}
            try:
                grasp_q = kin.solve(T_grasp, pre.q).q
                T_via = T_pre.copy()
                T_via[:3, 3] += m.via_heights_m[0] * up_B
                via_q = kin.solve(T_via, pre.q).q
            except IKError:
                grasp_q = via_q = None
            if grasp_q is not None:
                lines["lift"] = (grasp_q, m.lift_height_m * up_B)
                lines["via_down"] = (via_q, -m.via_heights_m[0] * up_B)
            for name, (q0, d) in lines.items():
                row = {"pose": pose, "kind": kind, "candidate": candidate, "line": name}
                row.update(line_record(kin, cell, q0, d, args.unbounded))
                records.append(row)
                if args.json:
                    print(json.dumps(row))
    cpu_s = time.process_time() - started
    timed = [r for r in records if r["slowdown"] is not None]
    print(f"{len(records)} lines, {len(records) - len(timed)} lost (IK left the line)")
    for lower, upper in itertools.pairwise((0.0, *BANDS)):
        band = [
            r for r in timed if r["slowdown"] <= upper and (lower == 0 or r["slowdown"] > lower)
        ]
        sigmas = [r["singular_value"] for r in band]
        label = "no slowing" if upper == 1.0 else f"slow-down {lower:g}-{upper:g}"
        spread = f", singular value {min(sigmas):.3g}-{max(sigmas):.3g}" if sigmas else ""
        stopped = sum(1 for r in band if r["joints_at_limit"])
        print(f"  {label}: {len(band)} lines{spread}, {stopped} with a joint at a limit")
        before = [r["unbounded"] for r in band if r["unbounded"] is not None]
        if before:
            passed = [b for b in before if b["passed"]]
            longest = max((b["duration_s"] for b in passed), default=0.0)
            print(
                f"    slowed as before: {len(passed)} of {len(before)} pass (longest "
                f"{longest:.1f} s), {sum(b['cpu_s'] for b in before):.1f} CPU s"
            )
    print(f"{cpu_s:.1f} CPU s, load average {os.getloadavg()[0]:.1f}", file=sys.stderr)


if __name__ == "__main__":
    main()
