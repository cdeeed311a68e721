"""The remote side of FRI: a control loop on its own thread and the ``Arm`` API around it.

The loop answers every measurement packet with a command packet: its own sequence counter
plus one, the received counter reflected, and joint positions (with stiffness, damping and added
torque in joint impedance). In monitor mode it mirrors the controller (``cmdJntPos +
cmdJntPosFriOffset``); in command mode it streams the active motion (a trajectory sampled at the
cycle, an online target, or a smooth stop). Every command passes ``StepGuard``. The loop
allocates no arrays (except once when command mode ends, to work out why), logs nothing and
measures its answer latency. Modes change through the KRL
hand-over of FRIControl.src (docs/fri.md), which reports nothing but where it is: why the
controller refused or left command mode is inferred here from what the client saw.
"""

from __future__ import annotations

import contextlib
import gc
import socket
import struct
import threading
import time
from dataclasses import dataclass

import numpy as np

from arm_driver.config import ArmConfig, load_arm
from arm_driver.errors import (
    ArmInputError,
    ArmRuntimeError,
    CommandModeLostError,
    CommandModeRefusedError,
    ConnectionTimeoutError,
    LinkLostError,
    MotionAbortedError,
    MotionStoppedError,
    QualityTooLowError,
    SafetyAbortError,
)
from arm_driver.impedance import (
    KRL_DEFAULT_DAMPING,
    JointImpedance,
    impedance_violation,
)
from arm_driver.kinematics import ChainKinematics
from arm_driver.realtime import switch_interval_at_most, use_realtime_priority
from arm_driver.safety import (
    STEP_TOLERANCE_RAD,
    Brake,
    JointLimits,
    OnlineTracker,
    StepGuard,
    check_position,
    synchronized_move,
    validate_trajectory,
)
from arm_driver.states import (
    CLOSE_CODES,
    FRM_CALL_INDEX,
    FRM_STRATEGY_INDEX,
    TO_CLOSE_CODE_INDEX,
    TO_STATUS_INDEX,
    CommandFlags,
    ControlMode,
    FallbackReason,
    InterfaceState,
    KrlCall,
    KrlStatus,
    KrlStrategy,
    Quality,
    flags_fit,
)
from arm_driver.wire import (
    MSR_DTYPE,
    CommandPacket,
    MeasurementPacket,
    field_offsets,
    next_sequence,
    sequence_delta,
)

DEFAULT_REMOTE_PORT = 49938
_STATE_QUALITY = struct.Struct("<HH")
_STATE_OFFSET = field_offsets(MSR_DTYPE)["intf.state"][0]
_PERIOD = struct.Struct("<f")
_PERIOD_OFFSET = field_offsets(MSR_DTYPE)["intf.desiredCmdSampleTime"][0]
_MISSES = struct.Struct("<I")
_MISSES_OFFSET = field_offsets(MSR_DTYPE)["intf.missCounter"][0]
_TRAJECTORY, _TARGET, _BRAKE = 1, 2, 3
# Packets in a row with an unchanged reported commanded position that show the controller's arm
# at rest in monitor mode. Braking shrinks the step by far more than a float32 step per cycle, so
# one unchanged packet could only hide a last sub-resolution step; two cannot.
REST_PACKETS = 3
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux; Python does not export it
_TIMESPEC = struct.Struct("@qq")


@dataclass(frozen=True)
class ClientSettings:
    """How the remote loop behaves."""

    link_timeout_s: float = 0.1  # no measurement packet for this long: the link is lost
    min_quality: Quality = Quality.OK  # below this during a motion: stop smoothly and raise
    latency_samples: int = 1 << 17  # answer latencies kept (ring) for the statistics
    freeze_gc: bool = True  # gc.freeze() when the loop starts: older objects are never scanned
    disable_gc: bool = False  # gc.disable() while the loop runs (process-wide: opt in)
    first_sequence: int = 0  # sendSeqCount before the first answer
    # SCHED_FIFO priority (1..99) for the loop thread, as FRI setups run the remote; None keeps
    # the normal scheduler. Needs CAP_SYS_NICE; whether it took is in ``Arm.realtime_active``.
    realtime_priority: int | None = None
    # Python hands the interpreter between threads every 5 ms by default: longer than two
    # periods, so any other thread of the process (an executor talking to the hand board) could
    # make the loop miss two answers in a row and the controller leave command mode. While the
    # loop runs, the process's switch interval is at most this (s; restored when it ends).
    # None leaves it alone.
    switch_interval_s: float | None = 0.0002


@dataclass(frozen=True)
class ArmState:
    """What the controller reported in the last measurement packet."""

    interface: InterfaceState
    quality: Quality
    krl_status: KrlStatus | int  # $FRI_TO_INT[16]; an int if the program uses other codes
    krl_close_code: int  # $FRI_TO_INT[15]: the call (30 or 40) that ends the KRL program
    control_mode: ControlMode | int  # robot.control: the controller running
    strategy: KrlStrategy  # the strategy the client asked for last
    # why the controller last refused or left command mode, as the client infers it
    # (FRIControl.src reports no reason); NONE until it happens
    fallback_reason: FallbackReason
    fallback_detail: str
    sequence: int
    period_s: float
    measured_position_rad: np.ndarray
    commanded_position_rad: np.ndarray  # cmdJntPos + cmdJntPosFriOffset
    measured_pose: np.ndarray  # 4x4 flange pose in the base frame, as reported
    commanded_pose: np.ndarray
    measured_torque_Nm: np.ndarray
    external_torque_Nm: np.ndarray
    external_wrench: np.ndarray  # estExtTcpFT: Fx Fy Fz (N), Tz Ty Tx (N m), TCP frame
    answer_rate: float
    latency_s: float
    jitter_s: float
    miss_rate: float
    miss_counter: int
    age_s: float  # time since this packet arrived


@dataclass(frozen=True)
class LoopStatistics:
    """The client loop's own view since the last reset."""

    packets: int  # valid measurement packets answered
    missing_packets: int  # gaps in the controller's sequence counter
    stale_packets: int  # duplicated or reordered packets ignored
    invalid_datagrams: int  # wrong size or datagram ID
    late_answers: int  # answers that left later than one period after the packet arrived
    # answer latency: packet arrival (kernel stamp) -> answer sent; includes the loop's wake-up
    latency_p50_s: float
    latency_p99_s: float
    latency_p999_s: float
    latency_max_s: float
    # processing only: packet returned by the socket -> answer sent
    processing_p50_s: float
    processing_p99_s: float
    processing_p999_s: float
    processing_max_s: float
    quality_counts: dict[str, int]  # packets seen per quality level
    command_quality_counts: dict[str, int]  # the same, only packets in command mode


def _name(enum: type, value: int) -> str:
    """The member's name, or the number if this controller's KRL program uses another code."""
    try:
        return enum(value).name
    except ValueError:
        return str(value)


def _member(enum: type, value: int):
    try:
        return enum(value)
    except ValueError:
        return value


class Motion:
    """A motion handed to the loop; ``wait()`` returns when it finished or raises why not."""

    def __init__(
        self, kind: int, samples: np.ndarray | None = None, goal: np.ndarray | None = None
    ) -> None:
        self.kind = kind
        self.samples = samples
        self.goal = goal
        self.index = -1  # trajectory sample last commanded (-1: not started)
        self.settle_cycles = 0  # cycles since the last sample was sent
        # a brake's: the motions it ended, each with its error, told only when the brake rests
        self.stopped: list[tuple[Motion, MotionAbortedError | None]] = []
        self._done = threading.Event()
        self.error: MotionAbortedError | None = None

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def _finish(self, error: MotionAbortedError | None = None) -> None:
        if not self._done.is_set():
            self.error = error
            self._done.set()

    def _settle(self, error: MotionAbortedError | None = None) -> None:
        """Finish this motion and every motion it stopped (the arm is at rest now)."""
        for motion, stopped_with in self.stopped:
            motion._settle(stopped_with)
        self.stopped = []
        self._finish(error)

    def _stopping(self, motion: Motion, error: MotionAbortedError | None) -> None:
        """Take over ``motion``: its error is told once this brake has brought the arm to rest."""
        if motion is self or motion.done:
            return
        if motion.kind == _BRAKE:  # a brake replaced by a brake: it rests when this one does
            self.stopped.extend(motion.stopped)
            motion.stopped = []
        self.stopped.append((motion, error))

    def wait(self, timeout_s: float | None = None) -> None:
        """Block until the motion ends; raise its ``MotionAbortedError`` if it did not finish.

        An aborted motion is told only once the arm's commanded position has come to rest (by
        the client's brake or the controller's), except ``LinkLostError``: without packets the
        client cannot see the arm, and the controller stops it on its own.
        """
        if timeout_s is None and self.samples is not None:
            timeout_s = 2.0 + 0.2 * len(self.samples)  # generous: 200 ms per sample at worst
        if not self._done.wait(timeout_s):
            raise ConnectionTimeoutError("motion", timeout_s or 0.0, "still running")
        if self.error is not None:
            raise self.error


class Arm:
    """Remote side of an FRI 1.x connection to a KUKA LWR4+ (or the simulated controller).

    Example::

        with Arm(port=49938) as arm:
            arm.connect()
            arm.wait_for_monitor()
            arm.start_command_mode()
            arm.move_to(q_goal_rad)
            arm.stop_command_mode()
    """

    def __init__(
        self,
        port: int = DEFAULT_REMOTE_PORT,
        host: str = "127.0.0.1",
        arm: ArmConfig | None = None,
        settings: ClientSettings | None = None,
    ) -> None:
        self.config = arm or load_arm()
        self.limits = JointLimits.from_arm(self.config)
        self.kinematics = ChainKinematics(self.config)
        self.settings = settings or ClientSettings()
        self._bind = (host, port)
        self._sock: socket.socket | None = None
        self.address: tuple[str, int] | None = None
        self.controller: tuple[str, int] | None = None
        n = self.limits.n

        self._msr = MeasurementPacket()
        self._cmd = CommandPacket()
        self._strategy = KrlStrategy.JOINT_POSITION
        self._cmd.cmd_flags[0] = int(self._flags_for(self._strategy))
        self._cmd.krl_int[FRM_STRATEGY_INDEX] = int(self._strategy)
        # joint impedance values: set by the caller, copied into the packet by the loop
        self._impedance = JointImpedance.krl_default(n)
        self._impedance_dirty = True
        self._fallback = FallbackReason.NONE
        # the controller left command mode on its own since the last entry (not friStop)
        self._command_mode_lost = False
        self._fallback_detail = ""
        self._last_state = InterfaceState.OFF
        self._miss_ring = [0, 0, 0, 0]  # missCounter of the last four packets
        self._worst_quality = Quality.PERFECT  # since the last reset (start_command_mode)
        self._reported = np.zeros(n)
        self._target = np.zeros(n)
        self._own_last = np.zeros(n)
        self._step = np.zeros(n)
        self._ref = np.zeros(n)
        self._have_last = False
        self._seq = self.settings.first_sequence & 0xFFFF
        self._last_seq = -1
        self.period_s = 0.0
        self._guard: StepGuard | None = None
        self._brake: Brake | None = None
        self._tracker: OnlineTracker | None = None
        self._tracker_speed = 1.0

        self._krl_call = int(KrlCall.NONE)
        self._motion: Motion | None = None
        self._pending: Motion | None = None
        self._finished: Motion | None = None
        self._at_rest = True
        # motions ended by a fallback, told once the controller's own brake has stopped the arm
        self._awaiting_rest: list[tuple[Motion, MotionAbortedError | None]] = []
        self._previous_reported = np.zeros(n)
        self._changed = np.zeros(n, dtype=bool)
        self._rest_packets = 0  # consecutive packets with the same reported commanded position

        cap = self.settings.latency_samples
        self._lat_ns = np.zeros(cap, dtype=np.int64)  # arrival -> sent
        self._proc_ns = np.zeros(cap, dtype=np.int64)  # returned by recv -> sent
        self._lat_count = 0
        self._counts = np.zeros(5, dtype=np.int64)  # packets, missing, stale, invalid, late
        self._quality_counts = np.zeros((2, 4), dtype=np.int64)
        self._reset_stats = False

        self._lock = threading.Lock()
        self._motion_lock = threading.Lock()
        self._snapshot = np.zeros(self._msr.size, dtype=np.uint8)
        self._snapshot_time = 0.0
        self._have_snapshot = False
        self._first_packet = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._loop_error: BaseException | None = None
        self._link_up = False
        self.realtime_active = False
        self.realtime_error = ""

    # --- lifecycle --------------------------------------------------------------------------
    def connect(self, timeout_s: float = 5.0) -> ArmState:
        """Bind the remote port, start the loop and wait for the first measurement packet."""
        if self._thread is None:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.bind(self._bind)
            except OSError as exc:
                sock.close()
                raise ArmInputError(
                    f"cannot bind {self._bind[0]}:{self._bind[1]}: {exc.strerror}"
                ) from None
            sock.settimeout(self.settings.link_timeout_s)
            with contextlib.suppress(OSError):  # without it, latency counts from recv's return
                sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
            self._sock = sock
            self.address = sock.getsockname()
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="fri-remote", daemon=True)
            self._thread.start()
        if not self._first_packet.wait(timeout_s):
            raise ConnectionTimeoutError(
                "first measurement packet", timeout_s, f"listening on {self.address}"
            )
        return self.state()

    def bind(self) -> tuple[str, int]:
        """Bind and start the loop without waiting (the controller may start afterwards)."""
        with contextlib.suppress(ConnectionTimeoutError):
            self.connect(timeout_s=0.0)
        assert self.address is not None
        return self.address

    def _release(self, timeout_s: float = 2.0) -> None:
        """Stop the loop and release the port; a running motion ends with MotionStoppedError."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        self._abandon(MotionStoppedError("the client was closed"))

    def __enter__(self) -> Arm:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- reading ----------------------------------------------------------------------------
    def state(self) -> ArmState:
        """The last measurement packet as an ``ArmState`` (raises if none arrived yet)."""
        self._raise_loop_error()
        m = MeasurementPacket()
        with self._lock:
            if not self._have_snapshot:
                raise ConnectionTimeoutError("first measurement packet", 0.0, "none yet")
            m.buffer[:] = self._snapshot
            at = self._snapshot_time
            link_up = self._link_up
        seq, _, _, _ = m.read_header()
        intf = m.intf[0]
        pose = np.eye(4)
        pose[:3] = m.msr_cart_pos.reshape(3, 4)
        cpose = np.eye(4)
        cpose[:3] = m.cmd_cart_pos.reshape(3, 4)
        return ArmState(
            interface=InterfaceState(int(intf["state"])) if link_up else InterfaceState.OFF,
            quality=Quality(int(intf["quality"])),
            krl_status=_member(KrlStatus, int(m.krl_int[TO_STATUS_INDEX])),
            krl_close_code=int(m.krl_int[TO_CLOSE_CODE_INDEX]),
            control_mode=_member(ControlMode, int(m.robot[0]["control"])),
            strategy=self._strategy,
            fallback_reason=self._fallback,
            fallback_detail=self._fallback_detail,
            sequence=seq,
            period_s=float(intf["desiredCmdSampleTime"]),
            measured_position_rad=m.msr_jnt_pos.astype(float),
            commanded_position_rad=m.cmd_jnt_pos.astype(float) + m.cmd_jnt_pos_offset.astype(float),
            measured_pose=pose,
            commanded_pose=cpose,
            measured_torque_Nm=m.msr_jnt_trq.astype(float),
            external_torque_Nm=m.est_ext_jnt_trq.astype(float),
            external_wrench=m.est_ext_tcp_ft.astype(float),
            answer_rate=float(intf["answerRate"]),
            latency_s=float(intf["latency"]),
            jitter_s=float(intf["jitter"]),
            miss_rate=float(intf["missRate"]),
            miss_counter=int(intf["missCounter"]),
            age_s=time.perf_counter() - at,
        )

    def statistics(self) -> LoopStatistics:
        """Answer latency percentiles and packet counts since the last reset."""
        with self._lock:
            n = min(self._lat_count, len(self._lat_ns))
            lat = self._lat_ns[:n].copy()
            proc = self._proc_ns[:n].copy()
            counts = self._counts.copy()
            qc = self._quality_counts.copy()

        def percentiles(a: np.ndarray) -> tuple[float, float, float, float]:
            if not len(a):
                return (float("nan"),) * 4
            p50, p99, p999 = np.percentile(a, [50, 99, 99.9]) * 1e-9
            return float(p50), float(p99), float(p999), float(a.max()) * 1e-9

        p50, p99, p999, mx = percentiles(lat)
        q50, q99, q999, qmx = percentiles(proc)
        names = [q.name for q in Quality]
        return LoopStatistics(
            packets=int(counts[0]),
            missing_packets=int(counts[1]),
            stale_packets=int(counts[2]),
            invalid_datagrams=int(counts[3]),
            late_answers=int(counts[4]),
            latency_p50_s=float(p50),
            latency_p99_s=float(p99),
            latency_p999_s=float(p999),
            latency_max_s=mx,
            processing_p50_s=q50,
            processing_p99_s=q99,
            processing_p999_s=q999,
            processing_max_s=qmx,
            quality_counts={k: int(v) for k, v in zip(names, qc.sum(axis=0), strict=True)},
            command_quality_counts={k: int(v) for k, v in zip(names, qc[1], strict=True)},
        )

    def reset_statistics(self) -> None:
        """Start the statistics afresh at the next cycle."""
        self._reset_stats = True
        deadline = time.monotonic() + 1.0
        while self._reset_stats and time.monotonic() < deadline and self._thread is not None:
            time.sleep(0.001)

    # --- waiting for the controller ----------------------------------------------------------
    def _wait_until(self, stage: str, timeout_s: float, condition) -> ArmState:
        deadline = time.monotonic() + timeout_s
        while True:
            st = self.state()
            if condition(st):
                return st
            if time.monotonic() >= deadline:
                raise ConnectionTimeoutError(
                    stage,
                    timeout_s,
                    f"interface {st.interface.name}, quality {st.quality.name}, "
                    f"KRL status {_name(KrlStatus, st.krl_status)}",
                )
            time.sleep(min(0.002, max(self.period_s, 0.001)))

    def wait_for_monitor(
        self, timeout_s: float = 5.0, min_quality: Quality = Quality.UNACCEPTABLE
    ) -> ArmState:
        """Wait until the controller is in monitor (or command) mode at ``min_quality``."""
        if self._thread is None:
            self.connect(timeout_s)
        return self._wait_until(
            "monitor mode",
            timeout_s,
            lambda s: s.interface >= InterfaceState.MON and s.quality >= min_quality,
        )

    @staticmethod
    def _flags_for(strategy: KrlStrategy) -> CommandFlags:
        """The cmdFlags sent for ``strategy``: every field the mode takes, as the Stanford FRI
        Library's client sends them."""
        if strategy == KrlStrategy.JOINT_IMPEDANCE:
            return (
                CommandFlags.JNTPOS
                | CommandFlags.JNTTRQ
                | CommandFlags.JNTSTIFF
                | CommandFlags.JNTDAMP
            )
        return CommandFlags.JNTPOS

    def start_command_mode(
        self, timeout_s: float = 10.0, *, mode: KrlStrategy = KrlStrategy.JOINT_POSITION
    ) -> ArmState:
        """Enter command mode with control strategy ``mode`` through FRIControl.src's hand-over.

        In command mode with another strategy it leaves it first (friStop, then friStart, as
        the KRL program requires); after a fallback (the program still signals 20 in monitor
        mode) it calls friStop first. Then it sends the strategy and its cmdFlags, calls
        friStart (10) and waits until the program signals 20. Raises
        ``CommandModeRefusedError`` (with the reason the client infers) if the controller
        stayed in monitor mode, ``ConnectionTimeoutError`` naming the quality and KRL status
        seen if the program never signals 20 in time; it then calls friStop, so that the
        program leaves command mode whenever its friStart returns.
        """
        if isinstance(timeout_s, KrlStrategy):
            raise ArmInputError("start_command_mode: pass the strategy as mode=..., not as timeout")
        try:
            mode = KrlStrategy(mode)
        except ValueError:
            raise ArmInputError(f"strategy {mode!r}: FRIControl.src knows 10, 20 and 30") from None
        if mode == KrlStrategy.CARTESIAN_IMPEDANCE:
            raise ArmInputError("Cartesian impedance (strategy 20) is not supported by this client")
        st = self.state()
        if st.interface == InterfaceState.CMD:
            if self._strategy == mode:
                return st
            self.stop_command_mode(timeout_s)
        elif st.krl_status == KrlStatus.STARTED:
            self.stop_command_mode(timeout_s)  # after a fallback the program must friStop first
        self._wait_until(
            "KRL program in monitor mode (status 10)",
            timeout_s,
            lambda s: s.krl_status == KrlStatus.MONITOR,
        )
        self._strategy = mode
        cmd = self._cmd
        cmd.cmd_flags[0] = int(self._flags_for(mode))
        cmd.krl_int[FRM_STRATEGY_INDEX] = int(mode)
        self._impedance_dirty = True
        self._worst_quality = Quality.PERFECT
        self._krl_call = int(KrlCall.START)
        try:
            st = self._wait_until(
                "command mode (KRL status 20)",
                timeout_s,
                lambda s: s.krl_status == KrlStatus.STARTED,
            )
        except BaseException:
            self._krl_call = int(KrlCall.STOP)
            raise
        if st.interface != InterfaceState.CMD:
            reason, detail = self._infer_refusal()
            self._set_fallback(reason, detail)
            self._krl_call = int(KrlCall.STOP)  # back to 10, ready for the next start
            raise CommandModeRefusedError(
                f"{reason.name}: {detail} (KRL status {_name(KrlStatus, st.krl_status)}, "
                f"interface {st.interface.name}, quality {st.quality.name})"
            )
        return st

    def stop_command_mode(self, timeout_s: float = 5.0) -> ArmState:
        """Stop any motion smoothly, call friStop (20) and wait until the program signals 10."""
        st = self.state()
        if st.interface == InterfaceState.CMD:
            self.stop(timeout_s=timeout_s)
        self._krl_call = int(KrlCall.STOP)
        return self._wait_until(
            "monitor mode (KRL status 10)",
            timeout_s,
            lambda s: s.interface != InterfaceState.CMD and s.krl_status == KrlStatus.MONITOR,
        )

    def set_impedance(
        self,
        stiffness_Nm_rad: float | np.ndarray,
        damping: float | np.ndarray = KRL_DEFAULT_DAMPING,
        added_torque_Nm: float | np.ndarray = 0.0,
    ) -> None:
        """Joint impedance values: stiffness per joint (N m/rad), KUKA's normalised damping
        (default 0.7, as FRIControl.src) and an added torque per joint (N m).

        Ranges: ``arm_driver.impedance`` (docs/fri.md). In command mode they take effect at the
        next cycle and need joint impedance (strategy 30): joint position control takes no
        stiffness, damping or torque fields, so this raises. Outside command mode they are kept
        for the next ``start_command_mode(mode=KrlStrategy.JOINT_IMPEDANCE)``.
        """
        n = self.limits.n

        def per_joint(value: float | np.ndarray, what: str) -> np.ndarray:
            a = np.asarray(value, dtype=float)
            if a.shape not in ((), (n,)):
                raise ArmInputError(f"{what} has shape {a.shape}, expected () or ({n},)")
            return np.broadcast_to(a, (n,)).copy()

        k = per_joint(stiffness_Nm_rad, "stiffness")
        d = per_joint(damping, "damping")
        t = per_joint(added_torque_Nm, "added torque")
        assert self.limits.torque_Nm is not None
        bad = impedance_violation(k, d, t, self.limits.torque_Nm)
        if bad is not None:
            raise ArmInputError(f"joint impedance, joint {bad[1] + 1}: {bad[0]}")
        in_command = self._have_snapshot and self.state().interface == InterfaceState.CMD
        if in_command and self._strategy != KrlStrategy.JOINT_IMPEDANCE:
            raise ArmInputError(
                f"joint impedance values in {self._strategy.name} ({int(self._strategy)}): "
                "this mode takes no stiffness, damping or torque fields; "
                "start_command_mode(mode=KrlStrategy.JOINT_IMPEDANCE) first"
            )
        with self._lock:
            self._impedance.copy_from(JointImpedance(k, d, t))
            self._impedance_dirty = True

    def close(self, timeout_s: float = 2.0, end_program: bool = True) -> None:
        """Stop any motion, end the KRL program (its close code, 30 or 40), release the port.

        With ``end_program`` (as the Stanford FRI Library's client does when it exits) and the
        link up, the call is set to ``$FRI_TO_INT[15]``: FRIControl.src then calls friStop if
        needed and friClose, and the packets stop. ``end_program=False`` leaves the program
        running for another client. A running motion ends with ``MotionStoppedError``.
        """
        if self._thread is not None and self._link_up and end_program:
            with contextlib.suppress(ArmRuntimeError):
                st = self.state()
                if st.interface == InterfaceState.CMD:
                    self.stop(timeout_s=timeout_s)
                if st.krl_close_code in CLOSE_CODES:
                    self._krl_call = st.krl_close_code
                    deadline = time.monotonic() + timeout_s
                    while self._link_up and time.monotonic() < deadline:
                        time.sleep(0.005)
        self._release(timeout_s)

    def _set_fallback(self, reason: FallbackReason, detail: str) -> None:
        self._fallback = reason
        self._fallback_detail = detail

    def _command_fault(self) -> tuple[FallbackReason, str] | None:
        """A reason the controller would refuse the client's own last command, or None."""
        flags = int(self._cmd.cmd_flags[0])
        if not flags_fit(self._strategy, flags):
            return FallbackReason.FLAGS, (
                f"cmdFlags 0x{flags:x} do not fit {self._strategy.name} ({int(self._strategy)})"
            )
        if self._strategy == KrlStrategy.JOINT_IMPEDANCE:
            c = self._cmd
            assert self.limits.torque_Nm is not None
            bad = impedance_violation(
                c.jnt_stiffness.astype(float),
                c.jnt_damping.astype(float),
                c.add_jnt_trq.astype(float),
                self.limits.torque_Nm,
            )
            if bad is not None:
                return FallbackReason.IMPEDANCE_LIMIT, f"joint {bad[1] + 1}: {bad[0]}"
        return None

    def _infer_refusal(self) -> tuple[FallbackReason, str]:
        """Why friStart returned without command mode, from what the client saw."""
        fault = self._command_fault()
        if fault is not None:
            return fault
        if self._worst_quality < Quality.PERFECT:
            return FallbackReason.QUALITY, (
                f"link quality fell to {self._worst_quality.name} while friStart waited"
            )
        return FallbackReason.UNKNOWN, (
            "friStart returned without command mode, though the client's commands fit the "
            "strategy and the quality stayed PERFECT"
        )

    def _infer_fallback(self, quality: int) -> None:
        """Why the controller just left command mode (once, on the transition)."""
        if self._krl_call != KrlCall.START:
            self._set_fallback(FallbackReason.REMOTE_STOP, "the client called friStop or friClose")
            return
        fault = self._command_fault()
        own = self._own_last
        lim = self.limits
        c = int(self._counts[0])
        misses = self._miss_ring[c % 4] - self._miss_ring[(c + 1) % 4]  # over 3 packets
        if fault is not None:
            self._set_fallback(*fault)
        elif np.any(own < lim.lower_rad) or np.any(own > lim.upper_rad):
            self._set_fallback(FallbackReason.POSITION_LIMIT, "the last command was beyond a limit")
        elif np.any(np.abs(self._step) > lim.velocity_rad_s * self.period_s + STEP_TOLERANCE_RAD):
            self._set_fallback(FallbackReason.VELOCITY_LIMIT, "the last step was too fast")
        elif misses >= 2:
            self._set_fallback(
                FallbackReason.MISSED_ANSWERS,
                f"the controller counted {misses} missed answers in the last 3 packets",
            )
        elif quality < Quality.OK:
            self._set_fallback(FallbackReason.QUALITY, f"link quality {Quality(quality).name}")
        else:
            self._set_fallback(
                FallbackReason.UNKNOWN,
                f"the client's commands were within limits, quality {Quality(quality).name}, "
                f"{misses} missed answers in the last 3 packets",
            )

    # --- motions ----------------------------------------------------------------------------
    def _submit(self, motion: Motion) -> Motion:
        st = self.state()
        if st.interface != InterfaceState.CMD:
            if self._command_mode_lost:  # between two motions: the link's fault, not the caller's
                raise CommandModeLostError(self._fallback.name, st.quality.name)
            raise ArmInputError(f"motion needs command mode; controller is in {st.interface.name}")
        busy = self._pending or self._motion
        if busy is not None and not busy.done:
            raise ArmInputError("a motion is running: wait for it or call stop() first")
        with self._motion_lock:
            self._pending = motion
        return motion

    def _at_rest_position(self) -> np.ndarray:
        busy = self._pending or self._motion
        if (busy is not None and not busy.done) or not self._at_rest:
            raise ArmInputError("the arm is moving: wait for the motion or call stop() first")
        return self.state().commanded_position_rad

    def follow_trajectory(
        self, trajectory_rad: np.ndarray, wait: bool = True, timeout_s: float | None = None
    ) -> Motion:
        """Stream joint positions sampled at the FRI period, shape (N, 7) in rad.

        The trajectory must start at the commanded position (``state().commanded_position_rad``)
        with the arm at rest, end at rest, and respect the joint limits; otherwise
        ``TrajectoryError`` is raised and nothing moves.
        """
        start = self._at_rest_position()
        traj = validate_trajectory(trajectory_rad, self.limits, self.period_s, start)
        # on the float32 grid the wire carries: the arm then rests exactly on the last sample
        samples = np.ascontiguousarray(traj.astype(np.float32).astype(float))
        motion = self._submit(Motion(_TRAJECTORY, samples=samples))
        if wait:
            motion.wait(timeout_s)
        return motion

    def move_to(
        self,
        goal_rad: np.ndarray,
        speed_fraction: float = 0.5,
        wait: bool = True,
        timeout_s: float | None = None,
    ) -> Motion:
        """Straight joint-space move to ``goal_rad``, all joints arriving together."""
        start = self._at_rest_position()
        traj = synchronized_move(start, goal_rad, self.limits, self.period_s, speed_fraction)
        return self.follow_trajectory(traj, wait=wait, timeout_s=timeout_s)

    def set_target(self, goal_rad: np.ndarray, speed_fraction: float = 1.0) -> Motion:
        """Online target: move toward ``goal_rad``; call again any time to change it.

        Returns the motion, which finishes when the arm rests at the latest goal.
        """
        # on the float32 grid the wire carries, so the arm can land on it exactly
        goal = check_position(goal_rad, self.limits, "target").astype(np.float32).astype(float)
        if not 0.0 < speed_fraction <= 1.0:
            raise ArmInputError(f"speed fraction {speed_fraction} not in (0, 1]")
        current = self._motion if self._motion is not None else self._pending
        if current is not None and not current.done and current.kind == _TARGET:
            current.goal = goal  # picked up by the loop at its next cycle
            return current
        self._tracker_speed = speed_fraction
        return self._submit(Motion(_TARGET, goal=goal))

    def stop(self, wait: bool = True, timeout_s: float = 5.0) -> None:
        """Decelerate to rest within the acceleration limits; a running motion ends.

        With ``wait`` this returns, and the stopped motion raises ``MotionStoppedError``, only
        once the controller reports the commanded position at rest. If the controller leaves
        command mode meanwhile, it brakes the arm itself: this returns once its reported
        commanded position has stood still for ``REST_PACKETS`` packets. Only a lost link
        (nothing left to observe) ends the wait earlier.
        """
        st = self.state()
        if st.interface != InterfaceState.CMD:
            if wait:  # the controller stops the arm itself after a fallback: wait for rest
                self._wait_for_controller_rest(timeout_s)
            return
        brake = Motion(_BRAKE)
        with self._motion_lock:
            pending = self._pending
            if pending is not None:
                brake._stopping(pending, MotionStoppedError())
            self._pending = brake
        if wait:
            # if the controller left command mode meanwhile, it stops the arm itself; the brake
            # ends (CommandModeLostError) once the reported commanded position rests
            with contextlib.suppress(CommandModeLostError, LinkLostError):
                brake.wait(timeout_s)

    def _wait_for_controller_rest(self, timeout_s: float) -> None:
        """Wait until no motion awaits rest and the reported commanded position stands still."""
        deadline = time.monotonic() + timeout_s
        while self._awaiting_rest or self._rest_packets < REST_PACKETS:
            if not self._link_up or self._thread is None:
                return  # nothing to observe: the controller stops the arm on its own
            if time.monotonic() >= deadline:
                raise ConnectionTimeoutError(
                    "arm at rest", timeout_s, "the reported commanded position still moves"
                )
            time.sleep(min(0.002, max(self.period_s, 0.001)))

    # --- the loop ---------------------------------------------------------------------------
    def _raise_loop_error(self) -> None:
        if self._loop_error is not None:
            raise ArmRuntimeError(f"the FRI loop failed: {self._loop_error!r}")

    def _run(self) -> None:
        with switch_interval_at_most(self.settings.switch_interval_s):
            self._run_scheduled()

    def _run_scheduled(self) -> None:
        was_enabled = gc.isenabled()
        if self.settings.realtime_priority is not None:
            self.realtime_active, self.realtime_error = use_realtime_priority(
                self.settings.realtime_priority
            )
        if self.settings.freeze_gc:
            gc.freeze()
        if self.settings.disable_gc:
            gc.disable()
        try:
            self._loop()
        except BaseException as exc:  # the caller must learn about it, never a silent death
            self._loop_error = exc
            err = ArmRuntimeError(f"the FRI loop failed: {exc!r}")
            self._abandon(MotionAbortedError(str(err)))
        finally:
            if self.settings.disable_gc and was_enabled:
                gc.enable()

    def _loop(self) -> None:
        sock = self._sock
        assert sock is not None
        msr, cmd = self._msr, self._cmd
        buf = msr.buffer
        perf_ns = time.perf_counter_ns
        last_rx = time.perf_counter()
        timeout = self.settings.link_timeout_s
        counts = self._counts
        lat = self._lat_ns
        proc = self._proc_ns
        buffers = [buf]
        cap = len(lat)
        connected = False
        snap_src = np.frombuffer(buf, dtype=np.uint8)
        period_ns = 0
        while not self._stop.is_set():
            try:
                if connected:
                    nbytes, ancillary, _, _ = sock.recvmsg_into(buffers, 64)
                else:
                    nbytes, source = sock.recvfrom_into(buf)
            except TimeoutError:
                self._silence(time.perf_counter() - last_rx, timeout)
                continue
            except OSError:
                if self._stop.is_set():
                    return
                time.sleep(0.001)  # ICMP unreachable from a vanished controller
                self._silence(time.perf_counter() - last_rx, timeout)
                continue
            t0 = perf_ns()
            arrival_ns = 0
            if connected:
                for level, kind, data in ancillary:
                    if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS:
                        sec, nsec = _TIMESPEC.unpack_from(data)
                        arrival_ns = sec * 1_000_000_000 + nsec
            if self._reset_stats:
                counts[:] = 0
                self._quality_counts[:] = 0
                self._lat_count = 0
                self._reset_stats = False
            if msr.header_error(nbytes) is not None:
                counts[3] += 1
                continue
            state, quality = _STATE_QUALITY.unpack_from(buf, _STATE_OFFSET)
            np.add(msr.cmd_jnt_pos, msr.cmd_jnt_pos_offset, out=self._reported, dtype=np.float64)
            if state > 2 or quality > 3 or not np.isfinite(self._reported).all():
                counts[3] += 1  # a corrupted packet: left unanswered, the controller bridges it
                continue
            seq = msr.read_header()[0]
            if self._last_seq >= 0 and self._link_up:
                d = sequence_delta(seq, self._last_seq)
                if d <= 0:
                    counts[2] += 1
                    continue
                counts[1] += d - 1
            else:
                d = 0
            if not connected:
                sock.connect(source)
                self.controller = source
                connected = True
            last_rx = time.perf_counter()
            self._last_seq = seq
            np.not_equal(self._reported, self._previous_reported, out=self._changed)
            self._rest_packets = 1 if self._changed.any() else self._rest_packets + 1
            np.copyto(self._previous_reported, self._reported)
            if self._guard is None:
                self._configure(_PERIOD.unpack_from(buf, _PERIOD_OFFSET)[0])
                period_ns = int(self.period_s * 1e9)
            self._miss_ring[counts[0] % 4] = _MISSES.unpack_from(buf, _MISSES_OFFSET)[0]
            if quality < self._worst_quality:
                self._worst_quality = Quality(quality)
            if state == InterfaceState.CMD:
                self._command_mode_lost = False
                self._command_cycle(d, quality)
            else:
                if self._last_state == InterfaceState.CMD:
                    self._infer_fallback(quality)
                    self._command_mode_lost = self._fallback != FallbackReason.REMOTE_STOP
                self._monitor_cycle(state, quality)
            self._last_state = state
            cmd.jnt_pos[:] = self._target
            np.copyto(self._own_last, cmd.jnt_pos)
            cmd.krl_int[FRM_CALL_INDEX] = self._krl_call
            if self._impedance_dirty:
                with self._lock:
                    imp = self._impedance
                    cmd.jnt_stiffness[:] = imp.stiffness_Nm_rad
                    cmd.jnt_damping[:] = imp.damping
                    cmd.add_jnt_trq[:] = imp.added_torque_Nm
                    self._impedance_dirty = False
            self._seq = next_sequence(self._seq)
            cmd.write_header(self._seq, seq)
            try:
                sock.send(cmd.buffer)
            except OSError:
                continue
            self._have_last = True
            t1 = perf_ns()
            sent_ns = time.time_ns()  # the clock of the kernel's arrival stamps
            i = self._lat_count % cap
            answer_ns = sent_ns - arrival_ns if arrival_ns else t1 - t0
            lat[i] = answer_ns
            proc[i] = t1 - t0
            self._lat_count += 1
            counts[0] += 1
            if answer_ns > period_ns:
                counts[4] += 1
            self._quality_counts[int(state == InterfaceState.CMD), quality] += 1
            with self._lock:
                np.copyto(self._snapshot, snap_src)
                self._snapshot_time = last_rx
                self._have_snapshot = True
                self._link_up = True
            if self._finished is not None:
                self._finished._settle()
                self._finished = None
            if self._awaiting_rest and self._rest_packets >= REST_PACKETS:
                waiting, self._awaiting_rest = self._awaiting_rest, []
                for motion, error in waiting:
                    motion._settle(error)
            if not self._first_packet.is_set():
                self._first_packet.set()

    def _configure(self, period_s: float) -> None:
        self.period_s = float(period_s)
        self._guard = StepGuard(self.limits, self.period_s)
        self._brake = Brake(self.limits, self.period_s)
        self._tracker = OnlineTracker(self.limits, self.period_s)

    def _silence(self, silence_s: float, timeout_s: float) -> None:
        if silence_s < timeout_s or not self._link_up:
            return
        with self._lock:
            self._link_up = False
        self._have_last = False
        self._abandon(LinkLostError(silence_s, self._last_seq))
        self._at_rest = True  # as far as we command: the controller stops the arm itself

    def _abandon(self, error: MotionAbortedError) -> None:
        """End every motion now with ``error``: the loop can no longer see the arm rest."""
        with self._motion_lock:
            pending, self._pending = self._pending, None
        motions = [self._motion, pending, *(m for m, _ in self._awaiting_rest)]
        self._motion = None
        self._awaiting_rest = []
        for m in motions:
            if m is not None:
                for stopped, _ in m.stopped:
                    stopped._finish(error)
                m._finish(error)

    def _monitor_cycle(self, state: int, quality: int) -> None:
        np.copyto(self._target, self._reported)  # mirror: commands are not executed in MON
        self._step[:] = 0.0
        self._at_rest = True
        if self._motion is not None or self._pending is not None:
            # the controller left command mode and brakes the arm itself: the motions end with
            # this error once the reported commanded position has come to rest
            err = CommandModeLostError(self._fallback.name, _name(Quality, quality))
            with self._motion_lock:
                pending, self._pending = self._pending, None
            for m in (self._motion, pending):
                if m is not None and not m.done:
                    self._awaiting_rest.append((m, err))
            self._motion = None

    def _command_cycle(self, d: int, quality: int) -> None:
        pending = self._pending
        if pending is not None:
            with self._motion_lock:
                pending, self._pending = self._pending, None
        if pending is not None:
            if self._motion is not None and self._motion is not pending:
                if pending.kind == _BRAKE:  # told when the brake has brought the arm to rest
                    pending._stopping(self._motion, MotionStoppedError())
                else:
                    self._motion._finish(MotionStoppedError())
            self._motion = pending
            if pending.kind == _TARGET:
                self._tracker = OnlineTracker(self.limits, self.period_s, self._tracker_speed)
        own = self._own_last if (d == 1 and self._have_last) else None
        ref = self._ref
        np.copyto(ref, self._own_last if own is not None else self._reported)
        target = self._target
        arrived = False
        motion = self._motion
        kind = motion.kind if motion is not None else 0
        if kind and kind != _BRAKE and quality < self.settings.min_quality:
            self._abort(QualityTooLowError(Quality(quality).name, self.settings.min_quality.name))
            motion = self._motion
            kind = _BRAKE
        if kind == _TRAJECTORY:
            last = len(motion.samples) - 1
            motion.index = 0 if motion.index < 0 else min(motion.index + max(d, 1), last)
            np.copyto(target, motion.samples[motion.index])
        elif kind == _TARGET:
            arrived = self._tracker.next_step(ref, motion.goal, self._step)
            np.add(ref, self._step, out=target)
        elif kind == _BRAKE:
            self._brake.next_step(self._step)
            np.add(ref, self._step, out=target)
        else:
            np.copyto(target, ref)  # hold
        clipped = self._guard.apply(target, self._reported, own)
        np.subtract(target, ref, out=self._step)
        if clipped >= 0 and kind not in (0, _BRAKE):
            self._abort(
                SafetyAbortError("command clipped to the velocity or position limit", clipped)
            )
            motion, kind = self._motion, _BRAKE
        self._at_rest = not self._step.any()
        finished = (
            (kind == _TRAJECTORY and motion.index >= len(motion.samples) - 1 and self._at_rest)
            or (kind == _TARGET and arrived)
            or (kind == _BRAKE and self._at_rest)
        )
        if finished:
            # done once the controller reports the final command (or after a few hold cycles)
            np.subtract(self._reported, target, out=self._ref)
            np.abs(self._ref, out=self._ref)
            motion.settle_cycles += 1
            finished = self._ref.max() <= STEP_TOLERANCE_RAD or (
                kind != _BRAKE and motion.settle_cycles > 10
            )  # a brake ends only once the controller reports the arm at its final command
        if finished:
            self._finished = motion  # reported to the waiter once this cycle's state is published
            self._motion = None

    def _abort(self, error: MotionAbortedError) -> None:
        """Brake smoothly in place of the running motion; it ends with ``error`` at rest."""
        brake = Motion(_BRAKE)
        if self._motion is not None:
            brake._stopping(self._motion, error)
        self._motion = brake
