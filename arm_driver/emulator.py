"""A simulated KUKA controller with its FRI interface, running the KRL program FRIControl.src.

It sends a measurement packet to the remote every period and takes the answers that come back
to its own socket, like the real controller. OFF: nothing is sent. MON: packets flow, the arm
holds (or brakes) and commands are only watched. CMD: every answer drives the arm, after
checks: joint positions (strategy 10) or positions with stiffness, damping and added torque
(strategy 30, joint impedance, handed to the plant). The KRL program is the Stanford FRI
Library's FRIControl.src as ``arm_driver.krl`` plays it; friStart() enters command mode only
once the link quality has stayed high for ``entry_cycles`` packets. The controller falls back
to MON and brakes the arm on bad quality, on too many missing answers, and on a command beyond
the joint limits or one that jumps (FRI's interpolation error); the KRL program is not told.
"""

from __future__ import annotations

import contextlib
import select
import socket
import struct
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from arm_driver.config import ArmConfig, load_arm
from arm_driver.errors import ArmInputError
from arm_driver.impedance import JointImpedance, impedance_violation
from arm_driver.kinematics import ChainKinematics
from arm_driver.krl import KrlRunner, Wait, fricontrol
from arm_driver.plant import ArmPlant, SpringDamperPlant
from arm_driver.quality import QualityThresholds, QualityWindow
from arm_driver.realtime import switch_interval_at_most, use_realtime_priority
from arm_driver.safety import STEP_TOLERANCE_RAD, JointLimits
from arm_driver.states import (
    STRATEGY_CONTROL,
    TO_STATUS_INDEX,
    CommandFlags,
    ControlMode,
    FallbackReason,
    InterfaceState,
    KrlStatus,
    KrlStrategy,
    Quality,
    flags_fit,
)
from arm_driver.wire import CommandPacket, MeasurementPacket, next_sequence

AMBIENT_TEMPERATURE_C = 25.0
# Linux's SO_TIMESTAMPNS (asm-generic value; Python does not export it): the kernel stamps each
# datagram on arrival, so answer latency does not include this process's own wake-up delay.
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_TIMESPEC = struct.Struct("@qq")


@dataclass(frozen=True)
class EmulatorSettings:
    """How the simulated controller behaves; defaults are what docs/fri.md describes."""

    period_s: float = 0.001
    window: int = 100  # packets the statistics cover
    entry_cycles: int = 100  # consecutive packets at ``entry_quality`` before CMD is entered
    entry_quality: Quality = Quality.PERFECT
    min_command_quality: Quality = Quality.OK  # below this in CMD: fall back to MON
    bridged_misses: int = 1  # consecutive missing answers bridged by extrapolation
    interpolation_acceleration_factor: float = 10.0  # x acceleration limit: a jump beyond it
    brake_deceleration_factor: float = 5.0  # x acceleration limit when stopping the arm
    thresholds: QualityThresholds = field(default_factory=QualityThresholds)
    initial_position_rad: tuple[float, ...] | None = None  # default: all zeros (clipped)
    trace_capacity: int = 0  # cycles of applied commands kept for inspection (tests)
    first_sequence: int = 0  # sendSeqCount before the first packet (counters may start anywhere)
    # How long to wait for an answer before it counts as missing. None: one period, like the
    # real controller. Longer: the cycle stretches for a slow remote instead of missing, which
    # a real controller never does; it is for slow plants (a simulated twin) and for tests on
    # a loaded machine. The period stays the step the limits are checked against.
    answer_timeout_s: float | None = None
    realtime_priority: int | None = None  # SCHED_FIFO for the controller thread (see client)
    # the process's interpreter switch interval while the loop runs (s; None: left alone), as
    # ClientSettings.switch_interval_s: another thread (a board emulator) must not hold the
    # interpreter for whole periods while the controller waits to send or to read an answer
    switch_interval_s: float | None = 0.0002
    # FRIControl.src's own waits: WAIT SEC 0.05 per loop, WAIT SEC 0.3 after each screen
    # message. Tests shorten them; the defaults are the program's.
    krl_loop_s: float = 0.05
    krl_message_s: float = 0.3
    # How long the simulated friStart() waits for the entry conditions before it returns MON.
    # (How long a real one blocks is not in the public sources.)
    start_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        if not 0.001 <= self.period_s <= 0.1 + 1e-12:
            raise ArmInputError(f"period {self.period_s * 1e3:g} ms outside 1..100 ms")
        if self.window < 1 or self.entry_cycles < 1 or self.bridged_misses < 0:
            raise ArmInputError("window and entry_cycles must be >= 1, bridged_misses >= 0")
        if min(self.krl_loop_s, self.krl_message_s) < 0 or self.start_timeout_s <= 0:
            raise ArmInputError("KRL waits must be >= 0 s and start_timeout_s > 0 s")


@dataclass(frozen=True)
class Transition:
    """One change of interface state."""

    cycle: int
    time_s: float
    old: InterfaceState
    new: InterfaceState
    reason: FallbackReason


@dataclass(frozen=True)
class KrlEvent:
    """One step of the KRL program worth a log line (for tests; never on the wire)."""

    cycle: int
    time_s: float
    what: str  # "friOpen", "friStart", "friStop", "friClose", "status 10", ...
    result: InterfaceState | None = None
    reason: FallbackReason = FallbackReason.NONE


@dataclass(frozen=True)
class EmulatorStatus:
    """A snapshot of the controller, taken between cycles."""

    state: InterfaceState
    quality: Quality
    krl_status: KrlStatus | int  # $FRI_TO_INT[16]
    strategy: KrlStrategy | int  # $stiffness.strategy last committed
    program_running: bool
    reason: FallbackReason  # the controller's own reason of the last refusal or fallback
    cycle: int
    miss_counter: int
    bridged_misses: int
    late_answers: int
    invalid_datagrams: int
    overruns: int
    answer_rate: float
    latency_s: float
    jitter_s: float
    commanded_rad: np.ndarray
    measured_rad: np.ndarray
    braking: bool


class CommandTrace:
    """Preallocated record of every cycle's applied commanded position and state (for tests)."""

    def __init__(self, capacity: int, n: int) -> None:
        self.position_rad = np.zeros((capacity, n))
        self.state = np.zeros(capacity, dtype=np.int8)
        self.count = 0
        self.overflowed = False

    def add(self, position_rad: np.ndarray, state: int) -> None:
        i = self.count
        if i >= len(self.state):
            self.overflowed = True
            return
        self.position_rad[i] = position_rad
        self.state[i] = state
        self.count = i + 1


_IMPEDANCE_FIELDS = int(CommandFlags.JNTSTIFF | CommandFlags.JNTDAMP | CommandFlags.JNTTRQ)


def _member(enum: type, value: int):
    try:
        return enum(value)
    except ValueError:
        return value


def _resolve(host: str, port: int) -> tuple[str, int]:
    try:
        info = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except socket.gaierror as exc:
        raise ArmInputError(f"address {host}:{port}: {exc.strerror}") from None
    return info[0][4][0], port


class ControllerEmulator:
    """The controller side of FRI on a UDP socket; run it with ``start()`` or ``run()``."""

    def __init__(
        self,
        remote: tuple[str, int],
        settings: EmulatorSettings | None = None,
        arm: ArmConfig | None = None,
        plant: ArmPlant | None = None,
        bind: tuple[str, int] = ("127.0.0.1", 0),
    ) -> None:
        self.settings = s = settings or EmulatorSettings()
        self.arm = arm or load_arm()
        self.limits = JointLimits.from_arm(self.arm)
        n = self.limits.n
        self.kinematics = ChainKinematics(self.arm)
        self.plant = plant or SpringDamperPlant(self.limits)
        self.remote = _resolve(*remote)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise ArmInputError(f"cannot bind {bind[0]}:{bind[1]}: {exc.strerror}") from None
        self.sock.setblocking(False)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
            self._kernel_stamps = True
        except OSError:
            self._kernel_stamps = False
        self.address: tuple[str, int] = self.sock.getsockname()

        self.msr = MeasurementPacket()
        self.cmd = CommandPacket()
        self.window = QualityWindow(s.window)
        self.trace = CommandTrace(s.trace_capacity, n) if s.trace_capacity else None
        self.transitions: list[Transition] = []
        self.krl_log: list[KrlEvent] = []
        # the KRL block as the program sees it: last received $FRI_FRM_*, next sent $FRI_TO_*
        self.frm_int = np.zeros(16, dtype=np.int32)
        self.to_int = np.zeros(16, dtype=np.int32)
        self.to_real = np.zeros(16, dtype=np.float32)

        period = s.period_s
        self._max_step = self.limits.velocity_rad_s * period + STEP_TOLERANCE_RAD
        self._max_jump = (
            self.limits.acceleration_rad_s2 * period**2 * s.interpolation_acceleration_factor
            + STEP_TOLERANCE_RAD
        )
        self._brake = self.limits.acceleration_rad_s2 * period**2 * s.brake_deceleration_factor

        q0 = np.zeros(n) if s.initial_position_rad is None else np.array(s.initial_position_rad)
        self._commanded = np.clip(q0, self.limits.lower_rad, self.limits.upper_rad)
        self._step = np.zeros(n)  # last change of commanded position per cycle
        self._base = self._commanded.copy()  # KRL's commanded position (cmdJntPos)
        self._candidate = np.zeros(n)
        self._cand_stiffness = np.zeros(n)
        self._cand_damping = np.zeros(n)
        self._cand_torque = np.zeros(n)
        self._tmp = np.zeros(n)
        self.plant.reset(self._commanded)
        # $stiffness as FRIControl.src sets it before friStart(), and what the plant runs with
        self.krl_impedance = JointImpedance.krl_default(n)
        self.impedance = JointImpedance.krl_default(n)
        self.strategy: int = int(KrlStrategy.JOINT_POSITION)
        self._control = int(ControlMode.POSITION)
        self.safety_limits = 1.0  # friStart's argument

        self.state = InterfaceState.OFF
        self.quality = Quality.UNACCEPTABLE
        self.reason = FallbackReason.NONE
        self.krl = KrlRunner()
        self.cycle = 0
        self._seq = s.first_sequence & 0xFFFF
        self._refl = 0
        self._open_time = 0.0
        self._good_cycles = 0
        self._misses_in_row = 0
        self._starting = False  # friStart() waits for the entry conditions
        self._start_deadline = 0.0
        self._flags = 0
        self._entry_flags = 0
        self._braking = False
        self.bridged = 0
        self.late_answers = 0
        self.invalid = 0
        self.overruns = 0
        self.late_sends = 0  # packets this controller sent more than a quarter period late
        self.missed_cycles: list[int] = []  # cycles without an answer in command mode
        self.late_send_cycles: list[int] = []
        self.fallbacks = 0

        self.realtime_active = False
        self.realtime_error = ""
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._program_request: bool | None = None

    # --- control from outside the loop ------------------------------------------------------
    def start(self, open_fri: bool = True) -> ControllerEmulator:
        """Run the controller on a thread; with ``open_fri`` FRIControl.src starts at once."""
        if open_fri:
            self._program_request = True
        self._thread = threading.Thread(target=self.run, name="fri-controller", daemon=True)
        self._thread.start()
        return self

    def fri_open(self) -> None:
        """Start FRIControl.src (as an operator does on the pendant): it calls friOpen()."""
        self._program_request = True

    def fri_close(self) -> None:
        """Abort FRIControl.src with friClose(): packets stop (OFF); the arm brakes to rest."""
        self._program_request = False

    def stop(self, timeout_s: float = 2.0) -> None:
        """End the loop and close the socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None
        self.sock.close()

    def __enter__(self) -> ControllerEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def status(self) -> EmulatorStatus:
        with self._lock:
            w = self.window
            return EmulatorStatus(
                state=self.state,
                quality=self.quality,
                krl_status=_member(KrlStatus, int(self.to_int[TO_STATUS_INDEX])),
                strategy=_member(KrlStrategy, self.strategy),
                program_running=self.krl.running,
                reason=self.reason,
                cycle=self.cycle,
                miss_counter=w.miss_counter,
                bridged_misses=self.bridged,
                late_answers=self.late_answers,
                invalid_datagrams=self.invalid,
                overruns=self.overruns,
                answer_rate=w.answer_rate,
                latency_s=w.latency_s,
                jitter_s=w.jitter_s,
                commanded_rad=self._commanded.copy(),
                measured_rad=self.plant.position_rad.copy(),
                braking=self._braking,
            )

    # --- the loop ---------------------------------------------------------------------------
    def run(self, duration_s: float | None = None) -> None:
        """Run cycles until ``stop()`` (or for ``duration_s``); blocking."""
        if self.settings.realtime_priority is not None:
            self.realtime_active, self.realtime_error = use_realtime_priority(
                self.settings.realtime_priority
            )
        with switch_interval_at_most(self.settings.switch_interval_s):
            self._cycles(duration_s)

    def _cycles(self, duration_s: float | None) -> None:
        period = self.settings.period_s
        grace = max(0.0, (self.settings.answer_timeout_s or period) - period)
        start = time.perf_counter()
        due = start  # when this cycle's packet is due
        end = None if duration_s is None else start + duration_s
        while not self._stop.is_set():
            if end is not None and due + period > end:
                break
            self._apply_program_request()
            now = time.perf_counter()
            if now > due + 0.25 * period:
                # we sent late (our own scheduling or a slow plant step, not the remote's
                # fault): the remote still gets a whole period, and the cycles resynchronise
                self.late_sends += 1
                if len(self.late_send_cycles) < 10000:
                    self.late_send_cycles.append(self.cycle)
                due = now
            sent_at = self._send_measurement() if self.state != InterfaceState.OFF else None
            deadline = due + period  # the remote's answer is due before the next packet
            answered, latency = self._collect_answers(deadline, deadline + grace, sent_at)
            # the plant steps as soon as the answer is in, inside the cycle: a real KRC computes
            # its control beside the remote's window, so the plant's cost never shortens it
            with self._lock:
                self._end_cycle(answered, latency, sent_at is not None)
            now = time.perf_counter()
            if now < deadline:
                self._collect_answers(deadline, deadline, None)  # wait: anything now is stale
                due = deadline
            else:
                if now > deadline + period:  # a whole cycle lost: resynchronise, never burst
                    self.overruns += 1
                # a slow remote waited for (answer_timeout_s) stretches the cycle; a slow plant
                # step makes the next packet late, which the check above counts
                waited = grace > 0 and (not answered or latency > period)
                due = now if waited else deadline

    def _apply_program_request(self) -> None:
        req = self._program_request
        if req is None:
            return
        self._program_request = None
        with self._lock:
            if req and not self.krl.running:
                self.krl.start(fricontrol(self), time.perf_counter())
                self._run_krl()
            elif not req and self.krl.running:
                self.krl.stop()
                self.fri_close_call()
                self.log("friClose (program aborted)", self.state)

    # --- what the KRL program calls (arm_driver.krl), always under the lock --------------------
    def log(self, what: str, result: InterfaceState | None = None) -> None:
        """Add a line to ``krl_log``."""
        self.krl_log.append(
            KrlEvent(self.cycle, time.perf_counter() - self._open_time, what, result, self.reason)
        )

    def commit_strategy(self, strategy: int) -> None:
        """$stiffness defaults, ``$stiffness.strategy = strategy``, ``$stiffness.commit``."""
        self.krl_impedance.copy_from(JointImpedance.krl_default(self.limits.n))
        self.strategy = strategy
        # an unknown strategy: FRIControl.src only prints "unknown control scheme"; the
        # controller keeps its controller
        with contextlib.suppress(ValueError):
            self._control = int(STRATEGY_CONTROL[KrlStrategy(strategy)])
        self._use_krl_impedance()

    def fri_open_call(self) -> InterfaceState:
        """friOpen(): packets start (MON)."""
        if self.state == InterfaceState.OFF:
            self.window.reset()
            self._open_time = time.perf_counter()
            self.reason = FallbackReason.NONE
            self._transition(InterfaceState.MON, FallbackReason.NONE)
        return self.state

    def fri_start_call(self, safety_limits: float) -> Wait:
        """friStart(): returns the condition the program waits on; result in ``self.state``.

        Only the strategies the simulated arm runs (10, 30) can start; otherwise, and when the
        entry conditions are not met within ``start_timeout_s``, it returns MON.
        """
        self.safety_limits = safety_limits
        self.reason = FallbackReason.NONE
        if self.state == InterfaceState.MON:
            if self.strategy in (KrlStrategy.JOINT_POSITION, KrlStrategy.JOINT_IMPEDANCE):
                self._starting = True
                self._good_cycles = 0
                self._start_deadline = time.perf_counter() + self.settings.start_timeout_s
            else:
                self.reason = FallbackReason.UNSUPPORTED
        return Wait(until=lambda: not self._starting)

    def fri_stop_call(self) -> InterfaceState:
        """friStop(): command mode ends (MON); a moving arm is braked."""
        self._starting = False
        if self.state == InterfaceState.CMD:
            self._fall_back(FallbackReason.REMOTE_STOP)
        return self.state

    def fri_close_call(self) -> InterfaceState:
        """friClose(): packets stop (OFF); a moving arm is braked."""
        self._starting = False
        if self.state != InterfaceState.OFF:
            self._start_braking()
            self._use_krl_impedance()
            self._transition(InterfaceState.OFF, FallbackReason.NONE)
        return self.state

    def _run_krl(self) -> None:
        self.krl.advance(time.perf_counter())

    def _send_measurement(self) -> int:
        m = self.msr
        self._seq = next_sequence(self._seq)
        m.write_header(self._seq, self._refl)
        m.krl_int[:] = self.to_int
        m.krl_real[:] = self.to_real
        w = self.window
        intf = m.intf
        now = time.perf_counter()
        intf["timestamp"] = int((now - self._open_time) * 1000.0) & 0xFFFFFFFF
        intf["state"] = int(self.state)
        intf["quality"] = int(self.quality)
        intf["desiredMsrSampleTime"] = self.settings.period_s
        intf["desiredCmdSampleTime"] = self.settings.period_s
        intf["safetyLimits"] = self.safety_limits
        intf["answerRate"] = w.answer_rate
        intf["latency"] = w.latency_s
        intf["jitter"] = w.jitter_s
        intf["missRate"] = w.miss_rate
        intf["missCounter"] = w.miss_counter
        robot = m.robot
        robot["power"] = (1 << self.limits.n) - 1
        robot["control"] = self._control
        m.temperature[:] = AMBIENT_TEMPERATURE_C
        plant = self.plant
        m.msr_jnt_pos[:] = plant.position_rad
        pose, jac = self.kinematics.pose_and_jacobian(plant.position_rad)
        m.msr_cart_pos[:] = pose.ravel()
        m.jacobian[:] = jac.ravel()
        m.cmd_jnt_pos[:] = self._base
        np.subtract(self._commanded, self._base, out=self._tmp)
        m.cmd_jnt_pos_offset[:] = self._tmp
        m.cmd_cart_pos[:] = self.kinematics.flange_pose(self._commanded)[:3].ravel()
        m.msr_jnt_trq[:] = plant.torque_Nm
        m.est_ext_jnt_trq[:] = plant.external_torque_Nm
        m.est_ext_tcp_ft[:] = plant.external_wrench
        # an unreachable remote only means a missing answer, which the statistics count
        sent_ns = time.time_ns()  # the clock the kernel's arrival stamps use
        with contextlib.suppress(OSError):
            self.sock.sendto(m.buffer, self.remote)
        return sent_ns

    def _collect_answers(
        self, deadline: float, answer_deadline: float, sent_at: int | None
    ) -> tuple[bool, float]:
        """Read datagrams until this cycle's first valid answer, or until the deadline.

        Without an answer, waiting goes on until ``answer_deadline`` (``answer_timeout_s``).
        With ``sent_at`` None (no packet out) every datagram is stale: this waits out a cycle.
        """
        answered = False
        latency = 0.0
        c = self.cmd
        while True:
            # read whatever has arrived first: an answer waiting in the socket when a late
            # wake-up brings us here after the deadline still counts as in time
            while True:
                try:
                    nbytes, ancillary, _, source = self.sock.recvmsg_into([c.buffer], 64)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                now = time.time_ns()
                for level, kind, data in ancillary:
                    if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS:
                        sec, nsec = _TIMESPEC.unpack_from(data)
                        now = sec * 1_000_000_000 + nsec
                if source != self.remote or c.header_error(nbytes) is not None:
                    self.invalid += 1
                    continue
                remote_seq, refl, _, _ = c.read_header()
                if sent_at is None or answered or refl != self._seq:
                    self.late_answers += 1  # stale, duplicated or reordered answer
                    continue
                answered = True
                latency = max(now - sent_at, 0) * 1e-9
                self._refl = remote_seq
                np.copyto(self._candidate, c.jnt_pos)
                np.copyto(self.frm_int, c.krl_int)
                self._flags = int(c.cmd_flags[0])
                if self._flags & _IMPEDANCE_FIELDS:
                    np.copyto(self._cand_stiffness, c.jnt_stiffness)
                    np.copyto(self._cand_damping, c.jnt_damping)
                    np.copyto(self._cand_torque, c.add_jnt_trq)
            if answered:
                break
            remaining = answer_deadline - time.perf_counter()
            if remaining <= 0:
                break
            select.select([self.sock], [], [], remaining)
        return answered, latency

    # --- one cycle's decisions --------------------------------------------------------------
    def _end_cycle(self, answered: bool, latency_s: float, sent: bool) -> None:
        s = self.settings
        if sent:
            self.cycle += 1
            self.window.record(answered, latency_s)
            self.quality = self.window.quality(s.period_s, s.thresholds)
        if self.state == InterfaceState.CMD:
            self._command_cycle(answered)
        else:
            self._monitor_cycle(answered)
        self.plant.step(self._commanded, s.period_s)
        if self.trace is not None:
            self.trace.add(self._commanded, int(self.state))
        if self.krl.running:
            self._run_krl()

    def _monitor_cycle(self, answered: bool) -> None:
        if self._braking:
            self._brake_step()
        np.copyto(self._base, self._commanded)
        if self.state != InterfaceState.MON or not self._starting:
            return
        # friStart() is waiting: the remote's answers must fit the strategy, then keep the timing
        s = self.settings
        if answered:
            if not flags_fit(self.strategy, self._flags):
                self._refuse(FallbackReason.FLAGS)
                return
            if self._impedance_violation() is not None:
                self._refuse(FallbackReason.IMPEDANCE_LIMIT)
                return
        good = answered and self.quality >= s.entry_quality
        self._good_cycles = self._good_cycles + 1 if good else 0
        if self._good_cycles >= s.entry_cycles and not self._braking:
            self._starting = False
            self._misses_in_row = 0
            self._step[:] = 0.0
            self._entry_flags = self._flags
            self._take_impedance()
            self._transition(InterfaceState.CMD, FallbackReason.NONE)
        elif time.perf_counter() > self._start_deadline:
            self._refuse(
                FallbackReason.QUALITY
                if self.quality < s.entry_quality
                else FallbackReason.START_TIMEOUT
            )

    def _refuse(self, reason: FallbackReason) -> None:
        """friStart() gives up: it returns MON; the KRL program goes on as if it had started."""
        self._starting = False
        self.reason = reason

    def _impedance_violation(self) -> tuple[str, int] | None:
        if self.strategy != KrlStrategy.JOINT_IMPEDANCE or not self._flags & _IMPEDANCE_FIELDS:
            return None
        f = self._flags
        imp = self.krl_impedance
        return impedance_violation(
            self._cand_stiffness if f & CommandFlags.JNTSTIFF else imp.stiffness_Nm_rad,
            self._cand_damping if f & CommandFlags.JNTDAMP else imp.damping,
            self._cand_torque if f & CommandFlags.JNTTRQ else imp.added_torque_Nm,
            self.limits.torque_Nm,
        )

    def _take_impedance(self) -> None:
        """In joint impedance, the answer's values (where its flags carry them) drive the plant."""
        if self.strategy != KrlStrategy.JOINT_IMPEDANCE:
            return
        f = self._flags
        imp = self.impedance
        if f & CommandFlags.JNTSTIFF:
            np.copyto(imp.stiffness_Nm_rad, self._cand_stiffness)
        if f & CommandFlags.JNTDAMP:
            np.copyto(imp.damping, self._cand_damping)
        if f & CommandFlags.JNTTRQ:
            np.copyto(imp.added_torque_Nm, self._cand_torque)

    def _use_krl_impedance(self) -> None:
        """Outside command mode the arm holds with the KRL program's $stiffness (strategy 30)."""
        if self.strategy == KrlStrategy.JOINT_IMPEDANCE:
            self.impedance.copy_from(self.krl_impedance)
            self.plant.set_impedance(self.impedance)
        else:
            self.plant.set_impedance(None)

    def _command_cycle(self, answered: bool) -> None:
        s = self.settings
        if answered:
            self._misses_in_row = 0
            reason = self._check_command()
            if reason is not FallbackReason.NONE:
                self._fall_back(reason)
                return
            np.subtract(self._candidate, self._commanded, out=self._step)
            np.copyto(self._commanded, self._candidate)
            self._take_impedance()
        else:
            if len(self.missed_cycles) < 10000:
                self.missed_cycles.append(self.cycle)
            self._misses_in_row += 1
            if self._misses_in_row > s.bridged_misses:
                self._fall_back(FallbackReason.MISSED_ANSWERS)
                return
            self.bridged += 1  # extrapolate: keep the last step
            self._commanded += self._step
            np.clip(
                self._commanded, self.limits.lower_rad, self.limits.upper_rad, out=self._commanded
            )
        if self.quality < s.min_command_quality:
            self._fall_back(FallbackReason.QUALITY)

    def _check_command(self) -> FallbackReason:
        c = self._candidate
        lim = self.limits
        if not np.all(np.isfinite(c)):
            return FallbackReason.POSITION_LIMIT
        if np.any(c < lim.lower_rad) or np.any(c > lim.upper_rad):
            return FallbackReason.POSITION_LIMIT
        if self._flags != self._entry_flags:
            return FallbackReason.FLAGS  # flags change only in monitor mode
        if self._impedance_violation() is not None:
            return FallbackReason.IMPEDANCE_LIMIT
        step = self._tmp
        np.subtract(c, self._commanded, out=step)
        if np.any(np.abs(step) > self._max_step):
            return FallbackReason.VELOCITY_LIMIT
        step -= self._step
        if np.any(np.abs(step) > self._max_jump):
            return FallbackReason.INTERPOLATION
        return FallbackReason.NONE

    def _fall_back(self, reason: FallbackReason) -> None:
        """Leave command mode (a fault, or friStop): MON, brake the arm to rest.

        The KRL program is not told: ``$FRI_TO_INT[16]`` stays 20 until the remote calls
        friStop through the program.
        """
        if reason is not FallbackReason.REMOTE_STOP:
            self.fallbacks += 1
        self.reason = reason
        self._start_braking()
        self._brake_step()
        np.copyto(self._base, self._commanded)
        self._use_krl_impedance()
        self._transition(InterfaceState.MON, reason)

    def _start_braking(self) -> None:
        self._braking = bool(np.any(self._step))

    def _brake_step(self) -> None:
        """Shrink the step by the brake deceleration; stop when every joint is at rest."""
        step = self._step
        mag = self._tmp
        np.abs(step, out=mag)
        mag -= self._brake
        np.maximum(mag, 0.0, out=mag)
        np.copysign(mag, step, out=step)
        self._commanded += step
        np.clip(self._commanded, self.limits.lower_rad, self.limits.upper_rad, out=self._commanded)
        if not step.any():
            self._braking = False

    def _transition(self, new: InterfaceState, reason: FallbackReason) -> None:
        old = self.state
        self.state = new
        self.transitions.append(
            Transition(self.cycle, time.perf_counter() - self._open_time, old, new, reason)
        )
