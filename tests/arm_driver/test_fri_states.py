"""Every interface-state transition and FRIControl.src's hand-over, on loopback.

Ported to FRIControl.src's codes (issue 15): the old KRL states IDLE / STARTING / COMMANDING /
HALTED and the reason slot in the measurement packet no longer exist; the program signals only
10 and 20 in $FRI_TO_INT[16], and the reasons are the controller's own log.
"""

from __future__ import annotations

import time

import fri_faultproxy
import numpy as np
import pytest
from fri_raw_remote import RawRemote
from fri_rig import LINK_TIMEOUT_S, PERIOD_S, settings, wait_for

from arm_driver.client import Arm, ClientSettings
from arm_driver.config import load_arm
from arm_driver.emulator import ControllerEmulator
from arm_driver.errors import (
    ArmInputError,
    CommandModeLostError,
    CommandModeRefusedError,
    ConnectionTimeoutError,
    LinkLostError,
)
from arm_driver.states import FallbackReason, InterfaceState, KrlStatus, KrlStrategy, Quality

VMAX = np.array([j.velocity_rad_s for j in load_arm().joints])
UPPER = np.array([j.upper_rad for j in load_arm().joints])


def max_step_ratio(emu: ControllerEmulator) -> float:
    p = emu.trace.position_rad[: emu.trace.count]
    return float(np.max(np.abs(np.diff(p, axis=0)) / (VMAX * emu.settings.period_s)))


def test_off_until_fri_open_then_monitor(make_rig) -> None:
    rig = make_rig(open_fri=False)
    with pytest.raises(ConnectionTimeoutError, match="first measurement packet"):
        rig.arm.connect(timeout_s=0.2)  # OFF: the controller sends nothing
    rig.emulator.fri_open()
    st = rig.arm.connect(timeout_s=2.0)
    assert st.interface is InterfaceState.MON
    # friOpen comes before the program signals 10 (after its screen message)
    assert st.krl_status in (KrlStatus.NOT_SIGNALLED, KrlStatus.MONITOR)
    assert st.krl_close_code == 30
    wait_for(lambda: rig.arm.state().krl_status is KrlStatus.MONITOR)
    assert [(t.old, t.new) for t in rig.emulator.transitions] == [
        (InterfaceState.OFF, InterfaceState.MON)
    ]


def test_monitor_mode_mirrors_and_never_enters_cmd_without_a_request(make_rig) -> None:
    rig = make_rig()
    rig.arm.connect(2.0)
    st = rig.arm.wait_for_monitor(2.0, min_quality=Quality.PERFECT)
    time.sleep(3 * rig.emulator.settings.entry_cycles * PERIOD_S)  # timing kept long enough
    st = rig.arm.state()
    assert st.interface is InterfaceState.MON and st.quality is Quality.PERFECT
    assert st.krl_status is KrlStatus.MONITOR
    np.testing.assert_array_equal(st.commanded_position_rad, np.zeros(7))


def test_handshake_enters_cmd_after_request_and_entry_cycles(make_rig) -> None:
    rig = make_rig()
    rig.command_mode()
    emu = rig.emulator
    assert rig.arm.state().interface is InterfaceState.CMD
    assert rig.arm.state().krl_status is KrlStatus.STARTED
    called = [e.cycle for e in emu.krl_log if e.what == "friStart(1.0)"]
    returned = [e for e in emu.krl_log if e.what == "friStart returned"]
    assert len(called) == 1 and len(returned) == 1
    assert returned[0].result is InterfaceState.CMD
    entered = emu.transitions[-1]
    assert entered.new is InterfaceState.CMD
    assert entered.cycle - called[0] >= emu.settings.entry_cycles
    assert [e.what for e in emu.krl_log] == [
        "friOpen", "status 10", "strategy 10", "friStart(1.0)", "friStart returned", "status 20"
    ]  # fmt: skip


def test_remote_stop_returns_to_monitor_and_idle(make_rig) -> None:
    rig = make_rig()
    rig.command_mode()
    rig.arm.move_to(np.full(7, 0.05), speed_fraction=1.0)
    st = rig.arm.stop_command_mode()
    assert st.interface is InterfaceState.MON and st.krl_status is KrlStatus.MONITOR
    assert st.fallback_reason is FallbackReason.REMOTE_STOP
    assert rig.emulator.transitions[-1].reason is FallbackReason.REMOTE_STOP
    assert rig.emulator.fallbacks == 0
    rig.arm.start_command_mode()  # and back again
    assert rig.arm.state().interface is InterfaceState.CMD


def test_fri_close_goes_off_and_a_running_motion_raises(make_rig) -> None:
    rig = make_rig()
    rig.command_mode()
    motion = rig.arm.move_to(np.full(7, 0.5), speed_fraction=0.3, wait=False)
    time.sleep(0.1)
    rig.emulator.fri_close()
    with pytest.raises(LinkLostError):
        motion.wait(5.0)
    assert rig.arm.state().interface is InterfaceState.OFF
    assert rig.emulator.transitions[-1].new is InterfaceState.OFF
    wait_for(lambda: not rig.emulator.status().braking)  # the controller stopped the arm
    assert max_step_ratio(rig.emulator) <= 1.0 + 1e-3


def test_entry_waits_for_perfect_quality_and_times_out_saying_why(make_rig) -> None:
    # every 60th answer lost: the window never reaches PERFECT, so no command mode
    def plan(direction: str, index: int) -> fri_faultproxy.Fault:
        lost = direction == fri_faultproxy.TO_CONTROLLER and index % 60 == 0
        return fri_faultproxy.DROP if lost else fri_faultproxy.PASS

    rig = make_rig(plan=plan)
    rig.arm.connect(2.0)
    rig.arm.wait_for_monitor(2.0)
    with pytest.raises(ConnectionTimeoutError, match=r"quality (OK|BAD)") as info:
        rig.arm.start_command_mode(timeout_s=1.0)
    assert "KRL status MONITOR" in str(info.value)  # friStart still waiting: 20 not signalled
    assert rig.emulator.status().state is InterfaceState.MON


def test_16_bit_counters_wrap_without_a_hitch(make_rig) -> None:
    rig = make_rig(
        plan=fri_faultproxy.no_faults,
        emulator=settings(first_sequence=65500),
        client=ClientSettings(first_sequence=65530),
    )
    rig.command_mode()
    rig.arm.move_to(np.full(7, 0.1), speed_fraction=1.0)
    stats = rig.arm.statistics()
    assert stats.missing_packets == 0 and stats.stale_packets == 0
    emu = rig.emulator.status()
    assert emu.late_answers == 0 and rig.emulator.fallbacks == 0
    assert emu.cycle > 100  # both counters went through 65535 -> 0
    headers = [np.frombuffer(d[:4], "<u2") for d in rig.proxy.client_datagrams]
    send = np.array([h[0] for h in headers], dtype=np.int64)
    refl = np.array([h[1] for h in headers], dtype=np.int64)
    assert send[0] == 65531 and 0 in send and 0 in refl
    np.testing.assert_array_equal(np.diff(send) % 65536, 1)  # own counter + 1 each answer
    np.testing.assert_array_equal(np.diff(refl) % 65536, 1)  # every packet reflected
    assert refl[0] == 65501  # the controller's first packet
    np.testing.assert_allclose(rig.arm.state().commanded_position_rad, 0.1, atol=1e-6)


@pytest.fixture
def raw():
    remote = RawRemote().start()
    emu = ControllerEmulator(remote.address, settings()).start()
    yield remote, emu
    emu.stop()
    remote.stop()


def test_a_strategy_the_controller_cannot_run_is_refused_and_needs_a_stop(raw) -> None:
    remote, emu = raw
    remote.strategy = 20  # Cartesian impedance: the simulated arm does not run it
    remote.flags = 0x100
    wait_for(lambda: remote.status == KrlStatus.MONITOR)
    remote.call = 10
    # FRIControl.src signals 20 whatever friStart returned
    wait_for(lambda: remote.status == KrlStatus.STARTED)
    assert remote.states[-1] == InterfaceState.MON
    assert emu.status().reason is FallbackReason.UNSUPPORTED
    refused = [e for e in emu.krl_log if e.what == "friStart returned"]
    assert refused[-1].result is InterfaceState.MON
    remote.strategy, remote.flags = 10, 0x1
    time.sleep(0.2)  # still 10 with 20 signalled: the program does not start again
    assert remote.states[-1] == InterfaceState.MON and remote.status == KrlStatus.STARTED
    remote.call = 20  # friStop: back to 10
    wait_for(lambda: remote.status == KrlStatus.MONITOR)
    remote.call = 10
    wait_for(lambda: emu.status().state is InterfaceState.CMD)


def test_flags_that_do_not_fit_the_strategy_are_refused(raw) -> None:
    remote, emu = raw
    remote.flags = 0x1 | 0x10  # joint stiffness in joint position control
    remote.call = 10
    wait_for(lambda: remote.status == KrlStatus.STARTED)
    assert remote.states[-1] == InterfaceState.MON
    assert emu.status().reason is FallbackReason.FLAGS


class WrongFlagsArm(Arm):
    """A client that sends joint stiffness in joint position control."""

    @staticmethod
    def _flags_for(strategy: KrlStrategy):
        return 0x1 | 0x10


def test_refusal_reaches_the_client_as_an_error_with_the_inferred_reason() -> None:
    arm = WrongFlagsArm(port=0, settings=ClientSettings(link_timeout_s=LINK_TIMEOUT_S))
    emu = ControllerEmulator(arm.bind(), settings()).start()
    try:
        arm.connect(2.0)
        arm.wait_for_monitor(2.0)
        with pytest.raises(CommandModeRefusedError, match="FLAGS"):
            arm.start_command_mode(3.0)
        st = arm.state()
        assert st.fallback_reason is FallbackReason.FLAGS
        assert "0x11" in st.fallback_detail
        assert emu.status().reason is FallbackReason.FLAGS  # the controller agrees
    finally:
        arm.close()
        emu.stop()


def _enter(remote: RawRemote, emu: ControllerEmulator) -> None:
    """Call friStart and wait until command mode was entered (it may last only one cycle)."""
    remote.call = 10
    wait_for(lambda: any(t.new is InterfaceState.CMD for t in emu.transitions))


def ramp_then(extra: float):
    """Accelerate joint 1 at the limit to full speed, then step ``extra`` x the limit."""
    acc = load_arm().joints[0].acceleration_rad_s2 * PERIOD_S**2
    vstep = VMAX[0] * PERIOD_S
    state = {"step": 0.0}

    def command(cycle: int, reported: np.ndarray) -> np.ndarray:
        q = reported.copy()
        s = min(state["step"] + acc, vstep)
        if s >= vstep:
            s = extra * vstep
        state["step"] = s
        q[0] += s
        return q

    return command


@pytest.mark.parametrize(
    ("command", "reason"),
    [
        (ramp_then(1.1), FallbackReason.VELOCITY_LIMIT),
        (lambda c, r: r + np.where(np.arange(7) == 2, 0.5 * VMAX * PERIOD_S, 0.0),
         FallbackReason.INTERPOLATION),
        (lambda c, r: np.where(np.arange(7) == 1, UPPER + 1e-4, r) if c > 3 else r,
         FallbackReason.POSITION_LIMIT),
    ],
    ids=["velocity", "interpolation", "position"],
)  # fmt: skip
def test_bad_commands_fall_back_to_monitor_and_stop_the_arm(raw, command, reason) -> None:
    remote, emu = raw
    if reason is FallbackReason.POSITION_LIMIT:
        with emu._lock:  # between two cycles: the trace starts at the placement
            emu._commanded[1] = UPPER[1] - 1e-4  # start right at the limit (test-only placement)
            emu.plant.reset(emu._commanded)
            emu.trace.count = 0  # the placement is not a step the controller commanded
    remote.command = command
    _enter(remote, emu)
    wait_for(lambda: emu.transitions[-1].new is InterfaceState.MON)
    st = emu.status()
    assert st.reason is reason
    assert emu.transitions[-1].reason is reason
    wait_for(lambda: not emu.status().braking)
    assert max_step_ratio(emu) <= 1.0 + 1e-3  # the bad command itself was never applied
    assert np.all(emu.trace.position_rad[: emu.trace.count] <= UPPER)
    rest = emu.status().commanded_rad
    time.sleep(0.05)
    np.testing.assert_array_equal(emu.status().commanded_rad, rest)  # stopped
    # the remote sees MON, and the program still signals 20: it was not told
    assert remote.states[-1] == 1 and remote.status == KrlStatus.STARTED


def test_flags_cannot_change_in_command_mode(raw) -> None:
    remote, emu = raw
    _enter(remote, emu)
    remote.flags = 0x1 | 0x4  # add a joint torque while commanding
    wait_for(lambda: emu.status().state is InterfaceState.MON)
    assert emu.status().reason is FallbackReason.FLAGS


def test_client_connect_timeout_names_the_port() -> None:
    with Arm(port=0) as arm, pytest.raises(ConnectionTimeoutError, match="listening on"):
        arm.connect(timeout_s=0.1)


def test_after_a_fallback_the_client_calls_friStop_before_friStart(make_rig) -> None:
    rig = make_rig()
    rig.command_mode()
    emu = rig.emulator
    with emu._lock:  # a fault the client did not cause and could not see coming
        emu._fall_back(FallbackReason.QUALITY)
    wait_for(lambda: rig.arm.state().interface is InterfaceState.MON)
    st = rig.arm.state()
    assert st.krl_status is KrlStatus.STARTED  # FRIControl.src was not told
    assert st.fallback_reason is FallbackReason.UNKNOWN  # quality was fine as far as it saw
    before = len(emu.krl_log)
    rig.arm.start_command_mode()
    assert [e.what for e in emu.krl_log[before:]] == [
        "friStop", "status 10", "strategy 10", "friStart(1.0)", "friStart returned", "status 20"
    ]  # fmt: skip
    assert rig.arm.state().interface is InterfaceState.CMD


def test_a_motion_after_a_fallback_between_motions_names_the_lost_command_mode(make_rig) -> None:
    rig = make_rig()
    rig.command_mode()
    emu = rig.emulator
    with emu._lock:  # the link fails while the arm rests between two motions
        emu._fall_back(FallbackReason.QUALITY)
    wait_for(lambda: rig.arm.state().interface is InterfaceState.MON)
    target = rig.arm.state().measured_position_rad + 0.01
    # a runtime failure of the link (exit 1 in the CLI), not bad input from the caller
    with pytest.raises(CommandModeLostError, match="left command mode"):
        rig.arm.move_to(target)
    rig.arm.start_command_mode()
    rig.arm.stop_command_mode()  # the caller's own friStop: a motion now is its mistake
    with pytest.raises(ArmInputError, match="motion needs command mode"):
        rig.arm.move_to(target)


def test_close_ends_the_krl_program_and_can_leave_it_running(make_rig) -> None:
    rig = make_rig()
    rig.command_mode()
    rig.arm.close(end_program=False)  # another client may take over
    assert rig.emulator.status().program_running
    rig = make_rig()
    rig.command_mode()
    rig.arm.close()
    wait_for(lambda: not rig.emulator.status().program_running)
    assert rig.emulator.status().state is InterfaceState.OFF
    assert [e.what for e in rig.emulator.krl_log][-5:] == [
        "status 20", "friStop", "status 10", "friClose", "status 30"
    ]  # fmt: skip
