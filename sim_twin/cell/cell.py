"""The running twin cell: one world, the board emulator and the FRI controller around it.

The drivers reach the cell only through their wires: ``softhand_hw`` through the board
emulator (a pty or a python-can channel), ``arm_driver`` through the simulated controller's
FRI packets over UDP. The world advances one FRI cycle per measurement packet (the controller
calls the arm plant once per cycle), which paces it to the wall clock; ``truth()`` and the
status server give the ground truth for tests.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from arm_driver.config import ArmConfig, load_arm
from arm_driver.emulator import ControllerEmulator, EmulatorSettings
from arm_driver.quality import QualityThresholds
from arm_driver.realtime import use_realtime_priority
from descriptions.cell import CellConfig
from sim_twin.cell.arm_plant import TwinArmPlant, WrenchEstimateSettings
from sim_twin.cell.hand_plant import TwinHandPlant
from sim_twin.cell.status import StatusServer
from sim_twin.cell.world import CellWorld, ObjectOffset
from sim_twin.hand_config import HandConfig, load_hand
from sim_twin.object_body import ObjectLike
from sim_twin.trial import object_frame_pose
from sim_twin.trial_settings import TrialTiming
from softhand_hw.emulator.faults import FaultSettings
from softhand_hw.emulator.firmware import BoardSettings

DEFAULT_PERIOD_S = 0.002
"""FRIControl.src opens FRI at 2 ms (``friOpen(2)``), docs facts 6."""
IN_HAND_DISTANCE_M = 0.01
"""Object within this of a hand link counts as in the hand (the grasp trial's default)."""


@dataclass
class CellSettings:
    """How the cell is wired and how its sensors err; defaults are those of the CLI."""

    remote: tuple[str, int] = ("127.0.0.1", 49938)
    controller_bind: tuple[str, int] = ("127.0.0.1", 0)
    period_s: float = DEFAULT_PERIOD_S
    answer_timeout_s: float | None = None  # as the real controller: one period
    entry_cycles: int = 100
    # quality grading of the controller (None: the KRC-like defaults of arm_driver.quality)
    thresholds: QualityThresholds | None = None
    realtime_priority: int | None = None  # SCHED_FIFO for the controller (physics) thread
    can_channel: str | None = None  # None: the board on a pty
    can_interface: str = "socketcan"
    board_faults: FaultSettings = field(default_factory=FaultSettings)
    device_id: int = 1
    wrench: WrenchEstimateSettings = field(default_factory=WrenchEstimateSettings)
    status_bind: tuple[str, int] = ("127.0.0.1", 0)
    offset: ObjectOffset = field(default_factory=ObjectOffset)
    # the grasp trial's step and solver iterations (a campaign's ``trial:``); the FRI period
    # must be a whole number of steps
    physics: TrialTiming = field(default_factory=TrialTiming)


def physics_steps_per_cycle(period_s: float, time_step_s: float) -> int:
    """Physics steps in one FRI cycle; ``ValueError`` unless the period holds a whole number."""
    steps = period_s / time_step_s
    if round(steps) < 1 or abs(steps - round(steps)) > 1e-6:
        raise ValueError(
            f"the FRI period of {period_s * 1e3:g} ms is not a whole number of the trial's "
            f"{time_step_s * 1e3:g} ms physics steps"
        )
    return round(steps)


def _fmt(address: tuple[str, int]) -> str:
    return f"{address[0]}:{address[1]}"


class TwinCell:
    """The whole cell; ``start()``, then talk to it over its wires; ``stop()`` closes all."""

    def __init__(
        self,
        cell: CellConfig,
        obj: ObjectLike,
        settings: CellSettings | None = None,
        arm: ArmConfig | None = None,
        hand: HandConfig | None = None,
    ) -> None:
        self.cell = cell
        self.obj = obj
        self.settings = s = settings or CellSettings()
        self.arm_config = arm or load_arm(cell.arm)
        if hand is None and cell.hand is None:
            raise ValueError(f"cell {cell.name!r} names no hand: the twin needs the SoftHand")
        self.hand_config = hand or load_hand(cell.hand)
        physics_steps_per_cycle(s.period_s, s.physics.time_step_s)
        self.world = CellWorld(cell, self.arm_config, self.hand_config, obj, s.offset, s.physics)
        self.board = None
        self.controller = None
        self.status_server = None
        try:
            self.hand_plant = TwinHandPlant(self.hand_config)
            self.arm_plant = TwinArmPlant(self.world, self.hand_plant, s.wrench)
            closed = min(32767, math.floor(self.hand_plant.full_closure_ticks))
            self.hand_range_ticks = (0, closed)
            board = BoardSettings(device_id=s.device_id, position_limits_ticks=(0, closed))
            if s.can_channel:
                from softhand_hw.emulator.can_runner import CanEmulator

                self.board = CanEmulator(
                    s.can_channel, s.can_interface, board, self.hand_plant, s.board_faults
                )
            else:
                from softhand_hw.emulator.pty_runner import PtyEmulator

                self.board = PtyEmulator(board, self.hand_plant, s.board_faults)
            fri = EmulatorSettings(
                period_s=s.period_s,
                entry_cycles=s.entry_cycles,
                answer_timeout_s=s.answer_timeout_s,
                initial_position_rad=tuple(cell.home_q_rad),
                thresholds=s.thresholds or QualityThresholds(),
                realtime_priority=s.realtime_priority,
            )
            self.controller = ControllerEmulator(
                s.remote, fri, arm=self.arm_config, plant=self.arm_plant, bind=s.controller_bind
            )
            self.status_server = StatusServer(self.status, s.status_bind)
        except BaseException:
            self.stop()
            raise
        with self.arm_plant.lock:
            self._object_start = object_frame_pose(self.world.client, self.world.object)
        self.started = False

    # --- addresses -------------------------------------------------------------------------
    @property
    def hand_port(self) -> str | None:
        return getattr(self.board, "device_path", None)

    def addresses(self) -> dict:
        """The first line of ``softhand twin-cell --json``: where each wire ends."""
        s = self.settings
        return {
            "hand_port": self.hand_port,
            "can_channel": s.can_channel,
            "fri_remote": _fmt(self.controller.remote),
            "fri_controller": _fmt(self.controller.address),
            "period_s": s.period_s,
            "status": _fmt(self.status_server.address),
        }

    # --- life ------------------------------------------------------------------------------
    def start(self) -> TwinCell:
        self.status_server.start()
        prio = self.settings.realtime_priority
        if prio is None:
            self.board.start()
        else:
            # the board's thread shares the GIL with the physics thread: under SCHED_FIFO too
            # (one step lower), so that it is never preempted while holding it
            def serve_board() -> None:
                use_realtime_priority(max(1, prio - 1))
                self.board.run()

            self._board_thread = threading.Thread(target=serve_board, name="board", daemon=True)
            self._board_thread.start()
        self.controller.start(open_fri=True)
        self.started = True
        return self

    def stop(self) -> None:
        """Close everything (idempotent): controller, board, status server, world."""
        if self.controller is not None:
            self.controller.stop()
        if self.board is not None:
            self.board.stop()
            thread = getattr(self, "_board_thread", None)
            if thread is not None:
                thread.join(2.0)
        if self.status_server is not None:
            self.status_server.stop()
        self.world.close()
        self.started = False

    def __enter__(self) -> TwinCell:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- ground truth ----------------------------------------------------------------------
    def truth(self) -> dict:
        """What really happens in the world (for tests; the drivers never see it).

        Keys: ``object_position_m``, ``object_quaternion_xyzw`` (object frame O in the cell
        frame), ``object_start_position_m``, ``height_gained_m``, ``palm_position_m``,
        ``distance_from_palm_m`` (palm origin to the object's centre of mass),
        ``hand_object_gap_m`` (closest hand link to the object; 0 or less when touching),
        ``contacts`` (hand links touching the object: ``link``, ``point_m``,
        ``normal_force_N``), ``object_on_table``, ``robot_table_contacts`` (links of arm or
        hand touching the table), ``in_hand`` (within 10 mm of a hand link),
        ``held`` (in the hand and off the table), ``arm_q_rad``, ``hand_q_rad``,
        ``tendon_rad``, ``eta_Nm``, ``sim_time_s``, ``real_time_factor`` (last second),
        ``real_time_factor_overall``, ``below_real_time`` (now under 0.95), ``slow_stretches``
        (each ``start_sim_s``, ``end_sim_s``, ``min_factor``), ``cycles``.
        """
        world, plant = self.world, self.arm_plant
        cid, robot, obj = world.client, world.robot, world.object
        with plant.lock:
            pos, quat = object_frame_pose(cid, obj)
            com = np.array(p.getBasePositionAndOrientation(obj, physicsClientId=cid)[0])
            palm = np.array(
                p.getLinkState(
                    robot, world.palm_link, computeForwardKinematics=True, physicsClientId=cid
                )[4]
            )
            points = p.getContactPoints(robot, obj, physicsClientId=cid)
            hand_links = world.hand.link_names
            contacts = [
                {
                    "link": hand_links[c[3]],
                    "point_m": [round(v, 5) for v in c[6]],
                    "normal_force_N": round(float(c[9]), 4),
                }
                for c in points
                if c[3] in hand_links
            ]
            near = p.getClosestPoints(robot, obj, 0.05, physicsClientId=cid)
            gap = min((float(c[8]) for c in near if c[3] in hand_links), default=math.inf)
            on_table = bool(p.getContactPoints(world.table, obj, physicsClientId=cid))
            names = world.link_names
            robot_on_table = sorted(
                {
                    names.get(c[3], "base_link")
                    for c in p.getContactPoints(robot, world.table, physicsClientId=cid)
                }
            )
            arm_q = plant.position_rad.tolist()
            hand_q = world.hand.joint_angles().tolist()
            meter = plant.meter
            rtf, overall = meter.factor, meter.overall
            below = meter.below
            stretches = [dict(x) for x in meter.stretches[:100]]
            sim_s = meter.sim_s
            cycles = plant.cycles
        in_hand = gap <= IN_HAND_DISTANCE_M
        return {
            "object_position_m": [round(float(v), 6) for v in pos],
            "object_quaternion_xyzw": [round(float(v), 6) for v in quat],
            "object_start_position_m": [round(float(v), 6) for v in self._object_start[0]],
            "height_gained_m": round(float(pos[2] - self._object_start[0][2]), 6),
            "palm_position_m": [round(float(v), 6) for v in palm],
            "distance_from_palm_m": round(float(np.linalg.norm(com - palm)), 6),
            "hand_object_gap_m": None if math.isinf(gap) else round(gap, 6),
            "contacts": contacts,
            "object_on_table": on_table,
            "robot_table_contacts": robot_on_table,
            "in_hand": in_hand,
            "held": bool(in_hand and not on_table),
            "arm_q_rad": [round(v, 7) for v in arm_q],
            "hand_q_rad": [round(v, 5) for v in hand_q],
            "tendon_rad": round(self.hand_plant.tendon_rad, 6),
            "eta_Nm": round(self.hand_plant.eta_Nm, 5),
            "sim_time_s": round(sim_s, 4),
            "real_time_factor": round(rtf, 4),
            "real_time_factor_overall": round(overall, 4),
            "below_real_time": below,
            "slow_stretches": stretches,
            "cycles": cycles,
        }

    def status(self) -> dict:
        """``truth()`` plus the wiring, the hand's range and the controller's FRI state.

        Extra keys: ``addresses`` (as printed), ``object``, ``hand_range_ticks`` (the board's
        position limits: open, and the tendon at every joint limit), ``ticks_per_tendon_rad``,
        ``torque_constant_Nm_per_A``, ``fri_state``, ``fri_quality``, ``fri_reason``,
        ``fri_late_sends``, ``fri_overruns``, ``physics_step_s``, ``solver_iterations``,
        ``cycle_wall_s_median``, ``cycle_wall_s_p99``.
        """
        out = self.truth()
        st = self.controller.status()
        walls = np.array(self.arm_plant.step_wall_s) if self.arm_plant.step_wall_s else None
        model = self.hand_plant.model
        out.update(
            {
                "addresses": self.addresses(),
                "object": self.obj.name,
                "hand_range_ticks": list(self.hand_range_ticks),
                "ticks_per_tendon_rad": round(model.ticks_per_tendon_rad, 4),
                "torque_constant_Nm_per_A": model.torque_constant_Nm_per_A,
                "fri_state": st.state.name,
                "fri_quality": st.quality.name,
                "fri_reason": st.reason.name,
                "fri_late_sends": self.controller.late_sends,
                "fri_overruns": st.overruns,
                "physics_step_s": self.world.time_step_s,
                "solver_iterations": self.world.solver_iterations,
                "cycle_wall_s_median": None if walls is None else float(np.median(walls)),
                "cycle_wall_s_p99": None if walls is None else float(np.percentile(walls, 99)),
            }
        )
        return out

    def snapshot(self) -> dict:
        """Poses for a recording: hand and arm links, object, contacts, arm joints, RTF."""
        world, plant = self.world, self.arm_plant
        cid, robot = world.client, world.robot
        with plant.lock:
            links = {}
            indices = sorted(world.link_of.values())
            for name, s in zip(
                sorted(world.link_of, key=world.link_of.get),
                p.getLinkStates(robot, indices, computeForwardKinematics=True, physicsClientId=cid),
                strict=True,
            ):
                links[name] = (np.array(s[4]), np.array(s[5]))
            obj = object_frame_pose(cid, world.object)
            points = [
                (c[6], c[9]) for c in p.getContactPoints(robot, world.object, physicsClientId=cid)
            ]
            data = {
                "sim_time_s": plant.meter.sim_s,
                "links": links,
                "object_pose": obj,
                "contacts": points,
                "arm_q_rad": plant.position_rad.copy(),
                "wrench": plant.external_wrench.copy(),
                "tendon_ticks": self.hand_plant.model.ticks(self.hand_plant.tendon_rad),
                "real_time_factor": plant.meter.factor,
                "below_real_time": plant.meter.below,
            }
        return data
