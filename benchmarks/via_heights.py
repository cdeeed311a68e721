"""What trying several via heights costs the planner: the cup's thumb-finger top grasps of
docs/execution.md ("The ten best executable grasps with the current default hand"), each
planned from the cell's home as the executor's plan phase does (``plan_grasp_motion`` with the
collision checker), with the cell's via heights or with those given on the command line.

Per grasp it prints: planned or refused, the via height the transfer used (``direct`` when
none), a planned motion's segment durations, the attempts, the CPU seconds of the plan (this
process: IK, ruckig, PyBullet DIRECT) and the failed attempts counted by cause (a refused
plan's error ends with the same count). ``--detour`` adds a start where every transfer fails,
so that every via height is tried; ``--max-line-slowdown inf`` plans as before the bound
(``motion.max_line_slowdown``: lines slowed as far as their joints need).
Nothing here is a test: CPU seconds depend on the machine and its load.

    .venv/bin/python benchmarks/via_heights.py --detour                            # the cell's
    .venv/bin/python benchmarks/via_heights.py --detour --via-heights-m 0.15 0.25  # two vias
    .venv/bin/python benchmarks/via_heights.py --detour --max-line-slowdown inf    # unbounded
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from arm_driver.config import load_arm
from descriptions.cell import CellConfig, load_cell
from descriptions.objects import load_object
from planner.collision import CollisionChecker
from planner.ik import ArmKinematics
from planner.motion import plan_grasp_motion
from planner.motion_errors import MotionError

sys.path.insert(0, str(Path(__file__).resolve().parent))
from thumb_finger_grasps import top_pose

# docs/execution.md: the seven executable thumb-finger grasps (trial, axis in P (m), roll (deg))
CUP_GRASPS = (
    (1813, 0.02, 0.05, 0.0),
    (1809, 0.02, 0.04, 0.0),
    (1812, 0.00, 0.05, 0.0),
    (1814, 0.04, 0.05, 0.0),
    (1838, 0.04, 0.05, 180.0),
    (1837, 0.02, 0.05, 180.0),
    (1829, 0.02, 0.03, 180.0),
)


# tests/planner/test_trajectory_collision.py's detour: a start it gave up (palm low in front of
# the cup, at (0.5, 0.1, 0.08) m in B, fingers +y; the top grasp turned by -45 degrees), where
# every way to the pre-grasp fails on the transfer, so every via height is tried
DETOUR_START_PALM_M = (0.5, 0.1, 0.08)
DETOUR_TURN_DEG = -45.0


def with_via_heights(cell: CellConfig, heights_m: list[float]) -> CellConfig:
    """The cell with other via heights (either field name, so the parent commit runs it too)."""
    fields = type(cell.motion).model_fields
    key = "via_heights_m" if "via_heights_m" in fields else "via_height_m"
    if key == "via_height_m" and len(heights_m) != 1:
        raise SystemExit("this tree plans through one via height only")
    value = heights_m if key == "via_heights_m" else heights_m[0]
    return cell.model_copy(update={"motion": cell.motion.model_copy(update={key: value})})


def with_max_line_slowdown(cell: CellConfig, factor: float) -> CellConfig:
    """The cell with another bound on the lines' slow-down (inf: slow as far as needed, the
    planner before ``motion.max_line_slowdown``)."""
    if "max_line_slowdown" not in type(cell.motion).model_fields:
        raise SystemExit("this tree has no motion.max_line_slowdown")
    motion = cell.motion.model_copy(update={"max_line_slowdown": factor})
    return cell.model_copy(update={"motion": motion})


def detour_case(kin: ArmKinematics, cell: CellConfig) -> tuple[np.ndarray, np.ndarray]:
    """The palm pose of the detour grasp in B and the start configuration."""
    start = np.eye(4)
    start[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    start[:3, 3] = DETOUR_START_PALM_M
    q_start = kin.solve(start, np.asarray(cell.home_q_rad)).q
    a = np.radians(DETOUR_TURN_DEG)
    T_O_P = np.eye(4)
    T_O_P[:3, :3] = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    T_O_P[:3, :3] = T_O_P[:3, :3] @ np.diag([-1.0, 1.0, -1.0])
    T_O_P[2, 3] = 0.105  # palm 5 mm above the cup's rim
    return cell.T_B_O("cup") @ T_O_P, q_start


def causes(attempts) -> str:
    """The failed ways counted by cause (empty on a tree without ``failed_attempts``)."""
    if not attempts:
        return ""
    from planner.motion_errors import attempts_summary

    return attempts_summary(list(attempts))


def plan_one(
    kin: ArmKinematics, cell: CellConfig, checker, T_B_P: np.ndarray, q_start: np.ndarray
) -> dict:
    """Plan one grasp; what happened and the CPU seconds it took."""
    started = time.process_time()
    try:
        motion = plan_grasp_motion(kin, cell, T_B_P, q_start, checker)
    except MotionError as exc:
        return {
            "planned": False,
            "via_height_m": None,
            "attempts": getattr(exc, "attempts", None),
            "cpu_s": time.process_time() - started,
            "error": str(exc).splitlines()[-1],
        }
    return {
        "planned": True,
        "via_height_m": motion.transfer.info.get("via_height_m"),
        "attempts": motion.pre_grasp_attempts,
        "cpu_s": time.process_time() - started,
        "duration_s": {seg.name: seg.duration_s for seg in motion.segments},
        "error": causes(getattr(motion, "failed_attempts", ())) or None,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", default="lab")
    parser.add_argument("--via-heights-m", type=float, nargs="+", default=None)
    parser.add_argument(
        "--max-line-slowdown", type=float, default=None, help="inf: the unbounded slow-down"
    )
    parser.add_argument("--json", action="store_true", help="one JSON object per grasp")
    parser.add_argument("--detour", action="store_true", help="add the detour start (above)")
    args = parser.parse_args()
    cell = load_cell(args.cell)
    if args.via_heights_m is not None:
        cell = with_via_heights(cell, args.via_heights_m)
    if args.max_line_slowdown is not None:
        cell = with_max_line_slowdown(cell, args.max_line_slowdown)
    arm = load_arm(cell.arm)
    kin = ArmKinematics(arm, cell.hand_mount.T_flange_P())
    top_m = float(load_object("cup", decompose_convex=False).mesh.bounds[1, 2])
    heights = getattr(cell.motion, "via_heights_m", None) or [cell.motion.via_height_m]
    bound = getattr(cell.motion, "max_line_slowdown", None)
    print(
        f"via heights {heights} m, max line slow-down {bound}, "
        f"load average {os.getloadavg()[0]:.1f}",
        file=sys.stderr,
    )
    total = 0.0
    home = np.asarray(cell.home_q_rad, dtype=float)
    cases = [
        (str(trial), cell.T_B_O("cup") @ top_pose(top_m, x_m, y_m, roll_deg), home)
        for trial, x_m, y_m, roll_deg in CUP_GRASPS
    ]
    if args.detour:
        cases.append(("detour", *detour_case(kin, cell)))
    with CollisionChecker(arm, cell, "cup") as checker:
        for label, T_B_P, q_start in cases:
            row = {"grasp": label, **plan_one(kin, cell, checker, T_B_P, q_start)}
            total += row["cpu_s"]
            if args.json:
                print(json.dumps(row))
                continue
            via = "direct" if row["via_height_m"] is None else f"via {row['via_height_m']} m"
            what = f"planned {via}" if row["planned"] else "refused"
            if row["planned"]:
                parts = ", ".join(f"{k} {v:.2f}" for k, v in row["duration_s"].items())
                what += f" ({parts} s)"
            print(f"{label}: {what}, {row['attempts']} attempts, {row['cpu_s']:.1f} CPU s")
            if row["error"]:
                print(f"    {row['error']}")
    print(f"total {total:.1f} CPU s, load average {os.getloadavg()[0]:.1f}", file=sys.stderr)


if __name__ == "__main__":
    main()
