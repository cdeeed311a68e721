"""The phases of one execution, over the drivers' public APIs only.

Phases (each logged with its start and end): ``plan`` (the motion from the measured start at
the controller's period), ``preflight``, ``open``, ``transfer``, ``approach``, ``close`` (the
campaign's torque profile as motor current, current mode within the board's position
limits), ``settle`` (until the closure stops moving), ``lift``, ``verify``, then ``place``
(lower, open, retreat) or ``hold``. Any failure stops the arm smoothly (the driver's brake
within its acceleration limits), leaves the hand as it is, and ends the run ``aborted`` with
the phase and the reason; a first Ctrl-C or SIGTERM does the same, a second one switches the
board's watchdog off and drops the FRI link (the controller stops the arm itself).
"""

from __future__ import annotations

import contextlib
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arm_driver.client import Arm
from arm_driver.errors import ArmDriverError
from arm_driver.states import Quality
from arm_driver.wire import sequence_delta
from descriptions.cell import CellConfig
from planner.collision import CollisionChecker
from planner.ik import ArmKinematics
from planner.motion import GraspMotion
from planner.motion_errors import MotionError
from sim_twin.hand_config import HandConfig
from softhand.execution import hand_model
from softhand.execution.plan import (
    LoadedGrasp,
    PreflightError,
    check_motion,
    refused_plan_summary,
    scaled_cell,
)
from softhand.execution.replay import ReplayCommands, commands_record
from softhand.execution.verifier import LiftSignals, Verdict, verify
from softhand.stop_signals import StopRequest
from softhand_common.errors import RuntimeFailureError
from softhand_hw.client import SoftHandClient
from softhand_hw.errors import HandError
from softhand_hw.protocol import ControlMode

POLL_S = 0.05  # the executor's poll of board and controller while the arm moves (20 Hz)
START_TOLERANCE_RAD = 0.01  # measured start against the plan's first sample
OPEN_TIMEOUT_S = 5.0


class InterruptedByOperatorError(Exception):
    """The operator pressed Ctrl-C, or the process got SIGTERM (``StopRequest.first``)."""


class NotConfirmedError(Exception):
    """The operator did not type ``yes``."""


def stop_reason(stop: StopRequest) -> str:
    """Why the run stopped, in the operator's words for the signal(s).

    The first signal stops the run as a fault does (brake, hand left holding); the second, of
    either kind, drops the FRI link at once (``StopRequest`` raises ``KeyboardInterrupt``).
    """
    if stop.count < 2:
        return "terminated (SIGTERM)" if stop.terminated else "interrupted by the operator (Ctrl-C)"
    if stop.first == stop.second == signal.SIGINT:
        return "interrupted twice: FRI link dropped at once"
    return f"interrupted twice ({stop.signals()}): FRI link dropped at once"


@dataclass
class ExecutionResult:
    outcome: str  # held, empty, slipped, unknown, aborted
    phase: str | None
    reason: str | None
    signals: dict[str, Any]
    phases: dict[str, dict[str, float | None]]
    fri_perfect_share: float | None
    plan_summary: dict[str, Any] = field(default_factory=dict)
    hand_range: dict[str, Any] = field(default_factory=dict)
    exit_code: int = 0
    verdict: Verdict | None = None


@dataclass
class ExecutorSettings:
    backend: str  # twin or real
    speed: float
    end: str | None  # place, hold or None (stay where the lift ended, hand holding)
    # the real board's hand range (calibration.hand_range.HandRangeCalibration) and what the
    # execution row records of it; the real backend refuses to run without one
    hand_calibration: Any = None
    hand_calibration_source: str | None = None
    watchdog_s: float = 0.5  # board watchdog while the executor runs
    dry_run: bool = False  # plan and pre-flight only


class Executor:
    """Runs one grasp on the board and the controller it is given."""

    def __init__(
        self,
        grasp: LoadedGrasp,
        cell: CellConfig,
        hand: HandConfig,
        T_B_O: np.ndarray,
        hand_client: SoftHandClient,
        arm: Arm,
        settings: ExecutorSettings,
        *,
        confirm: Callable[[str], bool] | None = None,
        recording: Any = None,
        log: Callable[[str], None] = lambda s: None,
        stop: StopRequest | None = None,
        replay: ReplayCommands | None = None,
        fallbacks: Sequence[LoadedGrasp] = (),
    ) -> None:
        """``replay``: stream these stored commands instead of planning and closing anew.

        ``fallbacks``: grasps of the same object, in order, to plan when the planner refuses
        ``grasp`` (only in the plan phase, before anything moves); ``self.grasp`` becomes the
        one planned. Empty for an operator's explicit choice, which is never swapped.
        """
        self.grasp, self.cell, self.hand = grasp, cell, hand
        self.fallbacks = list(fallbacks)
        self.refused_candidates: list[dict[str, Any]] = []  # {trial_id, reason}, in order
        self.replay = replay
        self.commands: dict[str, Any] | None = None  # what was commanded (commands_record)
        self.T_B_O = T_B_O
        self.board, self.arm = hand_client, arm
        self.settings = settings
        self.confirm = confirm
        self.rec = recording
        self.log = log
        self.stop = stop or StopRequest()
        self.t0 = time.monotonic()
        self.phases: dict[str, dict[str, float | None]] = {}
        self.phase: str | None = None
        self.signals: dict[str, Any] = {}
        self.hand_range: dict[str, Any] = {}
        self.plan_summary: dict[str, Any] = {}
        self._last_hand: tuple[int, int] | None = None
        self._commanded_mA: float | None = None
        self._last_sequence: int | None = None
        self._controller_packets = 0

    # --- bookkeeping ---------------------------------------------------------------------
    def _now(self) -> float:
        return time.monotonic() - self.t0

    @contextlib.contextmanager
    def _phase(self, name: str):
        self.phase = name
        self.phases[name] = {"start_s": round(self._now(), 4), "end_s": None}
        self.log(f"phase {name}: start")
        if self.rec is not None:
            self.rec.event(self._now(), f"{name} start")
        yield
        span = self.phases[name]
        span["end_s"] = round(self._now(), 4)
        self.log(f"phase {name}: end ({span['end_s'] - span['start_s']:.2f} s)")
        if self.rec is not None:
            self.rec.event(self._now(), f"{name} end")

    def _check_stop(self) -> None:
        if self.stop.count:
            raise InterruptedByOperatorError()

    def _poll(self) -> tuple[int, int]:
        """One board reading (current mA, position ticks) and one arm reading, recorded."""
        m = self.board.get_currents_and_positions()
        self._last_hand = (m.current_mA, m.position_ticks)
        st = self.arm.state()
        if self.rec is not None:
            t = self._now()
            self.rec.hand(t, self._commanded_mA, m.current_mA, m.position_ticks)
            palm = st.measured_pose @ self.cell.hand_mount.T_flange_P()
            self.rec.arm(
                t,
                st.commanded_position_rad,
                st.measured_position_rad,
                palm,
                controller_time_s=self._controller_time_s(st.sequence, st.period_s),
            )
        return self._last_hand

    def _controller_time_s(self, sequence: int, period_s: float) -> float:
        """The controller's clock since the first poll: its 16-bit packet counter unwrapped,
        times its period (what ``softhand compare`` aligns runs on)."""
        if self._last_sequence is not None:
            self._controller_packets += sequence_delta(sequence, self._last_sequence)
        self._last_sequence = sequence
        return self._controller_packets * period_s

    def _wait(self, duration_s: float) -> None:
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self._check_stop()
            self._poll()
            time.sleep(min(POLL_S, max(0.0, end - time.monotonic())))

    def _move(self, q: np.ndarray) -> None:
        """Stream one segment; poll the board meanwhile (its silence aborts the motion)."""
        motion = self.arm.follow_trajectory(q, wait=False)
        try:
            while not motion.done:
                self._check_stop()
                self._poll()
                time.sleep(POLL_S)
        except BaseException:
            self._brake()
            raise
        if motion.error is not None:
            raise motion.error

    def _brake(self) -> None:
        """Stop the arm smoothly (the driver's brake) and leave the hand as it is; never raises.

        The brake starts first, so that a board that no longer answers cannot delay it; then
        the board's watchdog goes off (the hand holds, as at the end of every run): waiting for
        the arm to rest and for the controller to leave command mode kept this host silent to
        the board for 0.43-0.47 s of the watchdog's 0.5 s on the emulated cell, and can take up
        to the waits' timeouts when the link is lost; a tripped watchdog opens the hand.
        """
        with contextlib.suppress(Exception):
            self.arm.stop(wait=False)  # a brake replaced by the brake below rests with it
        self._leave_hand("aborted")
        with contextlib.suppress(Exception):
            self.arm.stop(wait=True, timeout_s=5.0)
        with contextlib.suppress(Exception):  # then hand the arm back to the KRL program
            self.arm.stop_command_mode(timeout_s=2.0)

    # --- the run -------------------------------------------------------------------------
    def run(self) -> ExecutionResult:
        """Run every phase; never raises for a failure of the cell (the result says it)."""
        # the FRI loop shares this process; the Arm keeps the interpreter's switch interval
        # short while it runs (ClientSettings.switch_interval_s), so it answers in time
        return self._run_all()

    def _run_all(self) -> ExecutionResult:
        outcome, reason, exit_code, verdict = "aborted", None, 1, None
        try:
            try:
                verdict = self._run()
                outcome, reason, exit_code = verdict.outcome, verdict.reason, 0
                if self.settings.dry_run:
                    outcome, reason = "unknown", "dry run: planned and checked, nothing moved"
            except InterruptedByOperatorError:
                reason, exit_code = stop_reason(self.stop), self.stop.exit_code()
                self._brake()
            except NotConfirmedError as exc:
                reason = str(exc)
            except (
                HandError,
                ArmDriverError,
                MotionError,
                RuntimeFailureError,
                PreflightError,
                OSError,
            ) as exc:
                reason = f"{type(exc).__name__}: {exc}"
                self._brake()
        except KeyboardInterrupt:  # the second signal, also while the first one's brake waits
            self._drop_link()
            reason, exit_code = stop_reason(self.stop), self.stop.exit_code()
        finally:
            if self.phase is not None and self.phases.get(self.phase, {}).get("end_s") is None:
                self.phases[self.phase]["end_s"] = round(self._now(), 4)
        self._leave_hand(outcome)
        share = None
        with contextlib.suppress(Exception):  # every packet the loop answered in command mode
            counts = self.arm.statistics().command_quality_counts
            total = sum(counts.values())
            share = counts.get("PERFECT", 0) / total if total else None
        return ExecutionResult(
            outcome=outcome,
            phase=self.phase if outcome == "aborted" else None,
            reason=reason,
            signals=self.signals,
            phases=self.phases,
            fri_perfect_share=share,
            plan_summary=self.plan_summary,
            hand_range=self.hand_range,
            exit_code=exit_code,
            verdict=verdict,
        )

    def _drop_link(self) -> None:
        """The second signal: the board's watchdog off, then the FRI link closed; never raises.

        The watchdog goes off first, sent once without waiting for the board's answer. Closing
        the link first kept this host silent to the board while the close took its time (the
        driver's brake, the KRL program's end, the loop's release: 0.82-0.85 s in the verify
        phase on the emulated cell), and the board's watchdog opened the hand; waiting for the
        answer of a board that no longer answers would only delay the close. ``_leave_hand``
        confirms the watchdog afterwards.
        """
        if self.phases.get("open") is not None:  # the hand was commanded
            with contextlib.suppress(Exception):
                self.board.set_watchdog(0.0, wait=False)
        with contextlib.suppress(Exception):
            self.arm.close(timeout_s=0.5)

    def _leave_hand(self, outcome: str) -> None:
        """The board's state after the command (docs/execution.md: watchdog off = hold)."""
        if self.phases.get("open") is None:
            return  # the hand was never commanded
        with contextlib.suppress(Exception):
            self.board.set_watchdog(0.0)

    def _run(self) -> Verdict:
        arm, board, s = self.arm, self.board, self.settings
        with self._phase("plan"):
            st = arm.wait_for_monitor(timeout_s=10.0)
            period = st.period_s  # as the controller reports it, never the cell file's
            if not period > 0:
                raise PreflightError(f"the controller reports an FRI period of {period} s")
            cell = scaled_cell(self.cell, period, s.speed)
            kin = ArmKinematics(arm.config, cell.hand_mount.T_flange_P())
            q_start = st.commanded_position_rad
            checker = CollisionChecker(arm.config, self._placed_cell(cell), self.grasp.object_name)
            try:
                if self.replay is not None:
                    motion = self.replay.motion(period)
                else:
                    motion = self._plan_first_accepted(kin, cell, q_start, checker)
            except BaseException as exc:
                checker.close()
                self.plan_summary = {
                    **refused_plan_summary(exc),
                    "refused_candidates": self.refused_candidates,
                }
                raise
            T_B_P = self.T_B_O @ np.asarray(self.grasp.trial.T_O_P, dtype=float)
            self.plan_summary = {
                **motion.summary(),
                "period_s": period,
                "speed": s.speed,
                "refused_candidates": self.refused_candidates,
            }
            self._check_stop()
        with self._phase("preflight"):
            try:
                self.plan_summary["checks"] = check_motion(motion, arm.config, checker)
            finally:
                checker.close()
            board.ping()
            params = board.params(refresh=True)
            board_lo, board_hi = lo, hi = params.position_limits_ticks
            ticks_per_turn = hand_model.board_ticks_per_turn(params.position_resolution)
            calib = s.hand_calibration
            if s.backend == "twin":
                source = "twin board (the cell's own hand range)"
            elif calib is None:
                raise PreflightError(
                    "the board has no hand calibration (make one: softhand calibrate hand)"
                )
            else:
                source = s.hand_calibration_source or "hand calibration"
                lo, hi = calib.open_ticks, calib.closed_ticks
                board.use_range(lo, hi)
                if hi > board_hi:
                    self.log(
                        f"warning: the calibrated closed end {hi} ticks lies beyond the board's "
                        f"position limit {board_hi}: the firmware stops the hand first"
                    )
            limit_mA = params.current_limit_mA
            if self.replay is not None:
                profile = self.replay.profile
            else:
                profile = hand_model.closing_profile(self.hand, limit_mA)
            self.commands = commands_record(
                motion.segments,
                profile,
                period,
                list(arm.config.joint_names),
                replay_of=None if self.replay is None else self.replay.execution_id,
            )
            if profile.peak_abs_mA > limit_mA:
                raise PreflightError(
                    f"closing profile peaks at {profile.peak_abs_mA:.0f} mA, "
                    f"above the board's {limit_mA} mA"
                )
            self.hand_range = {
                "open_ticks": lo,
                "closed_ticks": hi,
                "source": source,
                "empty_closure_from": "hand model" if calib is None else "calibration",
                "current_limit_mA": limit_mA,
                "ticks_per_turn": ticks_per_turn,
            }
            st = arm.wait_for_monitor(timeout_s=10.0, min_quality=Quality.PERFECT)
            gap = float(np.max(np.abs(st.measured_position_rad - motion.transfer.q[0])))
            if gap > START_TOLERANCE_RAD:
                raise PreflightError(
                    f"the arm is {gap:.4f} rad from the plan's start "
                    f"(tolerance {START_TOLERANCE_RAD} rad)"
                )
            self._check_stop()
        if s.dry_run:
            return Verdict("unknown", "dry run", {})
        if self.confirm is not None:
            peak = float(np.max(motion.summary()["peak_joint_speed_rad_s"]))
            if not self.confirm(
                f"move the arm to the pre-grasp and into the grasp of trial "
                f"{self.grasp.trial.id} ({self.grasp.object_name}); palm target "
                f"{np.round(T_B_P[:3, 3], 3).tolist()} m in the base frame, peak joint speed "
                f"{peak:.2f} rad/s, {motion.transfer.duration_s + motion.approach.duration_s:.1f}"
                " s"
            ):
                raise NotConfirmedError("the operator did not confirm the motion")
        with self._phase("open"):
            # command mode first: entering it takes seconds without a word to the board, and
            # the board's watchdog, once set, must keep hearing from this host
            arm.start_command_mode(timeout_s=20.0)  # 100 PERFECT packets: slow when loaded
            arm.reset_statistics()
            board.set_watchdog(s.watchdog_s)
            if board.params().control_mode != ControlMode.POSITION:
                board.set_control_mode(ControlMode.POSITION)
            board.set_position(max(board_lo, min(board_hi, lo)))
            if not board.is_active():
                board.activate()
            deadline = time.monotonic() + OPEN_TIMEOUT_S
            while self._poll()[1] - lo > s_open_band(hi - lo):
                self._check_stop()
                if time.monotonic() > deadline:
                    raise RuntimeFailureError(f"the hand did not open within {OPEN_TIMEOUT_S} s")
                time.sleep(POLL_S)
        with self._phase("transfer"):
            self._move(motion.transfer.q)
        with self._phase("approach"):
            self._move(motion.approach.q)
        if self.confirm is not None and not self.confirm(
            f"close the hand with the campaign's profile (peak {profile.peak_abs_mA:.0f} mA "
            f"over {profile.duration_s:.1f} s)"
        ):
            raise NotConfirmedError("the operator did not confirm the closing")
        with self._phase("close"):
            self._close(profile)
        hold_mA = float(profile.currents_mA[-1])
        th = self.cell.verification
        with self._phase("settle"):
            stall = self._settle(th)
        force_before = self._force(th.wrench_window_s)
        with self._phase("lift"):
            self._move(motion.lift.q)
        with self._phase("verify"):
            self._wait(th.hold_period_s)
            end_cur, end_pos = self._poll()
            force_after = self._force(th.wrench_window_s)
            if calib is not None:  # measured on this hand, at the same current
                empty = calib.empty_closure_ticks(hold_mA)
            else:
                empty = hand_model.empty_closure_ticks(self.hand, hold_mA, limit_mA, ticks_per_turn)
            change = None
            if force_before is not None and force_after is not None:
                change = abs(force_after - force_before)
            signals = LiftSignals(
                empty_closure_ticks=empty,
                stall_ticks=stall - lo,
                end_ticks=end_pos - lo,
                commanded_current_mA=hold_mA,
                holding_current_mA=end_cur,
                object_mass_kg=self.grasp.object_mass_kg,
                force_change_N=change,
                force_before_N=force_before,
                force_after_N=force_after,
            )
            verdict = verify(signals, th)
            self.signals = verdict.signals
        if s.end == "place":
            with self._phase("place"):
                self._move(motion.lift.q[::-1].copy())
                self._commanded_mA = None
                board.set_control_mode(ControlMode.POSITION)
                board.set_position(max(board_lo, min(board_hi, lo)))
                self._wait(1.0)
                self._move(motion.approach.q[::-1].copy())
        elif s.end == "hold":
            with self._phase("hold"):
                board.set_watchdog(0.0)  # the board keeps the holding current when we go
        # The hand's end state before the arm's: leaving command mode can take longer than
        # the watchdog, which would then let go of the object while the arm still holds it up.
        board.set_watchdog(0.0)
        with contextlib.suppress(ArmDriverError):
            arm.stop_command_mode(timeout_s=5.0)
        return verdict

    def _plan_first_accepted(
        self,
        kin: ArmKinematics,
        cell: CellConfig,
        q_start: np.ndarray,
        checker: CollisionChecker,
    ) -> GraspMotion:
        """The motion of the first grasp, of ``self.grasp`` then the fallbacks, that the planner
        accepts; ``self.grasp`` becomes that one.

        Why here: a refusal is known only once the controller reports its start and period,
        and nothing has moved yet, so trying the next grasp is as safe as the first try. Each
        refusal is logged and kept in ``refused_candidates``. When every grasp is refused, the
        first refusal (the best-ranked grasp's) is raised, its message ending with how many
        were refused (unchanged when there was only one).
        """
        from softhand.execution.plan import plan_motion

        candidates = [self.grasp, *self.fallbacks]
        first: MotionError | None = None
        for k, grasp in enumerate(candidates):
            T_B_P = self.T_B_O @ np.asarray(grasp.trial.T_O_P, dtype=float)
            try:
                motion = plan_motion(kin, cell, T_B_P, q_start, checker)
            except MotionError as exc:
                reason = f"{type(exc).__name__}: {exc}"
                self.refused_candidates.append({"trial_id": grasp.trial.id, "reason": reason})
                first = first or exc
                if k + 1 < len(candidates):
                    self.log(
                        f"trial {grasp.trial.id} refused by the planner: {reason}; trying "
                        f"trial {candidates[k + 1].trial.id}"
                    )
                    self._check_stop()
                continue
            self.grasp = grasp
            return motion
        assert first is not None
        self.grasp = candidates[0]
        if len(candidates) > 1:
            trials = ", ".join(str(g.trial.id) for g in candidates)
            first.args = (
                f"{first} [all {len(candidates)} candidate grasps refused by the planner: "
                f"trials {trials}; this is trial {candidates[0].trial.id}'s reason]",
            )
        raise first

    def _placed_cell(self, cell: CellConfig) -> CellConfig:
        """The cell with the object where the executor believes it is (for the checks)."""
        from descriptions.cell import Placement

        name = self.grasp.object_name
        if name not in cell.objects:
            return cell
        T_W_O = cell.T_W_B() @ self.T_B_O
        T_top_O = np.linalg.inv(cell.T_W_table_top()) @ T_W_O
        from scipy.spatial.transform import Rotation

        rpy = Rotation.from_matrix(T_top_O[:3, :3]).as_euler("xyz").tolist()
        placed = cell.objects[name].model_copy(
            update={"pose": Placement(xyz_m=T_top_O[:3, 3].tolist(), rpy_rad=rpy)}
        )
        return cell.model_copy(update={"objects": {**cell.objects, name: placed}})

    def _close(self, profile) -> None:
        """Follow the current profile in current mode (interruptible: the hand then keeps
        its last current)."""
        board = self.board
        board.set_current(0) if board.params().control_mode == ControlMode.CURRENT else None
        if board.params().control_mode != ControlMode.CURRENT:
            board.set_control_mode(ControlMode.CURRENT)
            board.set_current(0)
        if not board.is_active():
            board.activate()
        start = time.monotonic()
        while True:
            self._check_stop()
            t = time.monotonic() - start
            commanded = round(profile.current_at(t))
            board.set_current(int(commanded))
            self._commanded_mA = float(commanded)
            self._poll()
            if t >= profile.duration_s:
                return
            time.sleep(POLL_S / 2)

    def _settle(self, th) -> float:
        """Wait until the motor moved less than the band over the window; its position."""
        history: list[tuple[float, int]] = []
        deadline = time.monotonic() + th.settle_timeout_s
        while True:
            self._check_stop()
            _, pos = self._poll()
            now = time.monotonic()
            history.append((now, pos))
            window = [p for t, p in history if t >= now - th.settle_window_s]
            if (
                now - history[0][0] >= th.settle_window_s
                and max(window) - min(window) < th.settle_band_ticks
            ):
                return float(pos)
            if now > deadline:
                self.log("warning: the closure had not settled; verifying with its last reading")
                return float(pos)
            time.sleep(POLL_S)

    def _force(self, window_s: float) -> float | None:
        """Mean vertical external force (base z, N) over ``window_s`` from estExtTcpFT (None:
        the controller sends no estimate).

        The board is polled meanwhile as in every other wait: its watchdog (0.5 s) must never
        see this live host silent, or the board opens the hand with the object lifted.
        """
        values = []
        end = time.monotonic() + window_s
        next_board_s = time.monotonic() + POLL_S
        while True:
            st = self.arm.state()
            wrench = getattr(st, "external_wrench", None)
            if wrench is None:
                return None
            # estExtTcpFT is in the TCP frame: the tool set on the controller, the palm frame P
            R = st.measured_pose[:3, :3] @ self.cell.hand_mount.T_flange_P()[:3, :3]
            values.append(float((R @ np.asarray(wrench[:3], dtype=float))[2]))
            now = time.monotonic()
            if now >= end:
                break
            if now >= next_board_s:
                self._poll()
                next_board_s = now + POLL_S
            time.sleep(0.01)
        return float(np.mean(values))


def s_open_band(range_ticks: int) -> float:
    """How near the open end counts as open: 2 % of the range."""
    return max(50.0, 0.02 * abs(range_ticks))
