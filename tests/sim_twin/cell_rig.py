"""A twin cell in its own process, the real drivers in this one, and a scripted pick.

Shared by the cell tests and ``benchmarks/twin_cell.py`` (imported by name: several test
folders have a conftest). The pick needs no planner campaign: a fixed palm pose on the cup
whose grasp trial is stable, the cell's approach and lift planned by ``planner.motion``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from arm_driver.client import Arm, ClientSettings
from sim_twin.cell.status import query_status
from softhand_hw.client import SoftHandClient

SOFTHAND = [sys.executable, "-m", "softhand"]
START_TIMEOUT_S = 30.0

# A palm-down grasp of the cup from above its handle: palm 5 mm over the rim's height, 75 mm
# out on the handle's side, fingers pointing across the cup (towards -x of O). Stable in the
# grasp trial (as are its neighbours 20 mm to the side); grasps from the side or below that
# the trial finds stable are blocked by the table in the cell (docs/twin_cell.md).
CUP_GRASP_XYZ_M = (0.075, 0.0, 0.100)


def cup_grasp_T_O_P() -> np.ndarray:
    """T_O_P of the scripted cup grasp: palm facing down, fingers along -x of O."""
    T = np.eye(4)
    y = np.array([-1.0, 0.0, 0.0])
    z = np.array([0.0, 0.0, -1.0])
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = np.cross(y, z), y, z, CUP_GRASP_XYZ_M
    return T


@dataclass
class CellProcess:
    """``softhand twin-cell`` running in a child process, with its printed addresses."""

    proc: subprocess.Popen
    addresses: dict
    stderr_path: Path

    def status(self) -> dict:
        return query_status(self.addresses["status"])

    def stop(self, timeout_s: float = 15.0) -> tuple[int, list[dict]]:
        """SIGTERM, wait; returns (exit code, JSON lines printed after the first)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        lines = [json.loads(x) for x in out.splitlines() if x.startswith("{")]
        return self.proc.returncode, lines

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5.0)


def start_cell(args: list[str], tmp: Path) -> CellProcess:
    """Start ``softhand twin-cell ARGS --json``; wait for its first line."""
    stderr_path = tmp / f"cell-{time.monotonic_ns()}.err"
    err = stderr_path.open("w")
    proc = subprocess.Popen(
        [*SOFTHAND, "twin-cell", *args, "--json"],
        stdout=subprocess.PIPE,
        stderr=err,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    err.close()
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    if not sel.select(START_TIMEOUT_S):
        proc.kill()
        raise RuntimeError(
            f"twin cell printed nothing in {START_TIMEOUT_S} s: {stderr_path.read_text()[-2000:]}"
        )
    line = proc.stdout.readline()
    if not line:
        proc.wait(5.0)
        raise RuntimeError(f"twin cell exited {proc.returncode}: {stderr_path.read_text()[-2000:]}")
    try:
        addresses = json.loads(line)
    except json.JSONDecodeError:
        proc.kill()  # a cell left running would load the machine for every later test
        proc.wait(5.0)
        raise RuntimeError(f"twin cell's first line is not JSON: {line[:200]!r}") from None
    return CellProcess(proc, addresses, stderr_path)


@dataclass
class Drivers:
    arm: Arm
    hand: SoftHandClient | None = None
    extra: dict = field(default_factory=dict)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            if self.hand is not None:
                self.hand.close()
        self.arm.close()


def open_arm(link_timeout_s: float = 0.1) -> Arm:
    """The FRI remote on a free loopback port, bound before the cell starts sending."""
    arm = Arm(port=0, settings=ClientSettings(link_timeout_s=link_timeout_s))
    arm.bind()
    return arm


def command_mode(arm: Arm, timeout_s: float = 20.0) -> None:
    arm.connect(10.0)
    arm.wait_for_monitor(10.0)
    arm.start_command_mode(timeout_s)


def settle(hand: SoftHandClient, timeout_s: float = 30.0) -> int:
    """Wait until the motor stops moving (ticks change by less than 20 in half a second).

    A loaded machine runs the cell slower than real time: the closure then takes its
    simulated second whatever the wall clock says, as a real executor waits for the stall.
    """
    deadline = time.monotonic() + timeout_s
    last = hand.get_position()
    while time.monotonic() < deadline:
        time.sleep(0.5)
        now = hand.get_position()
        if abs(now - last) < 20:
            return now
        last = now
    return last


def mean_wrench(arm: Arm, duration_s: float = 0.5) -> np.ndarray:
    """Mean of estExtTcpFT over ``duration_s`` (one sample per packet period, about)."""
    samples = []
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        samples.append(arm.state().external_wrench)
        time.sleep(0.004)
    return np.mean(samples, axis=0)


def palm_rotation(arm: Arm, T_flange_P: np.ndarray) -> np.ndarray:
    """R_B_P from the measured flange pose of the last packet."""
    return arm.state().measured_pose[:3, :3] @ T_flange_P[:3, :3]


@dataclass
class PickResult:
    stall_ticks: int
    hold_current_mA: int
    commanded_mA: int
    wrench_before: np.ndarray
    wrench_after: np.ndarray
    R_B_P: np.ndarray
    truth_after_lift: dict
    phases_s: dict


def handle_facing_cell(folder: Path) -> Path:
    """The lab cell with the cup turned a quarter turn, its handle to the side (+y).

    The lab cell's cup has its handle away from the robot, where a grasp from above the
    handle puts the wrist out of the arm's reach.
    """
    import yaml

    from softhand_common import config_path

    data = yaml.safe_load(config_path("cells", "lab").read_text())
    data["name"] = "lab-cup-handle-in"
    data["objects"]["cup"]["pose"]["rpy_rad"] = [0.0, 0.0, math.pi / 2]
    path = folder / "lab-cup-handle-in.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def plan_cup_pick(period_s: float, cell_name: str | Path = "lab"):
    """The cell's transfer, approach and lift for the scripted cup grasp, from home.

    Planned before command mode: planning takes a core for a few seconds, which on a small
    machine would starve the cell while it waits for command mode.
    """
    from arm_driver.config import load_arm
    from descriptions.cell import load_cell
    from planner.ik import ArmKinematics
    from planner.motion import plan_grasp_motion

    cell = load_cell(cell_name)
    cell = cell.model_copy(update={"motion": cell.motion.model_copy(update={"cycle_s": period_s})})
    kin = ArmKinematics(load_arm(cell.arm), cell.hand_mount.T_flange_P())
    T_B_P = cell.T_B_O("cup") @ cup_grasp_T_O_P()
    return plan_grasp_motion(kin, cell, T_B_P, np.asarray(cell.home_q_rad, dtype=float))


def scripted_pick(
    arm: Arm, hand: SoftHandClient, motion, cell_name: str | Path = "lab", probe=None
) -> PickResult:
    """Transfer, approach, close with the hand's closing profile, lift; no planner campaign.

    Everything it needs is imported and loaded before the first motion: importing a module
    (an extension's initialisation) holds the interpreter for milliseconds, which the FRI
    loop in this process would pay with missed answers.
    """
    from descriptions.cell import load_cell
    from sim_twin.cell.hand_plant import MotorTendonModel
    from sim_twin.hand_config import load_hand
    from softhand_hw.profile import CurrentProfile

    cell = load_cell(cell_name)
    hand_config = load_hand(cell.hand)
    model = MotorTendonModel.from_hand(hand_config)
    prof = hand_config.closing_profile
    currents = [model.current_mA(e) for e in prof.eta_Nm]
    profile = CurrentProfile(
        np.asarray([*prof.time_s, prof.time_s[-1] + 1.0]), np.asarray([*currents, currents[-1]])
    )
    T_flange_P = cell.hand_mount.T_flange_P()
    phases = {}
    t = time.monotonic()
    arm.follow_trajectory(motion.transfer.q)
    arm.follow_trajectory(motion.approach.q)
    phases["transfer_approach"] = time.monotonic() - t
    time.sleep(0.3)
    empty = mean_wrench(arm)  # the hand open at the grasp, touching nothing yet
    if probe:
        probe("approached")
    t = time.monotonic()
    record = hand.close_with_profile(profile)
    settle(hand)
    phases["close"] = time.monotonic() - t
    m = hand.get_currents_and_positions()
    if probe:
        probe("closed")
    t = time.monotonic()
    arm.follow_trajectory(motion.lift.q)
    phases["lift"] = time.monotonic() - t
    time.sleep(0.3)
    after = mean_wrench(arm)
    return PickResult(
        stall_ticks=m.position_ticks,
        hold_current_mA=m.current_mA,
        commanded_mA=record.commanded_mA[-1],
        wrench_before=empty,
        wrench_after=after,
        R_B_P=palm_rotation(arm, T_flange_P),
        truth_after_lift={},
        phases_s=phases,
    )


def quat_angle_rad(q1: list[float], q2: list[float]) -> float:
    return float((Rotation.from_quat(q1).inv() * Rotation.from_quat(q2)).magnitude())
