"""The emulated firmware and its default plant, driven with explicit time (no transport)."""

from __future__ import annotations

import math
import os
import select
import time

import pytest

from softhand_hw.emulator.firmware import BoardFirmware, BoardSettings
from softhand_hw.emulator.plant import (
    TICKS_PER_RAD,
    MotorCommand,
    MotorTendonPlant,
    Plant,
    PlantReading,
)
from softhand_hw.emulator.pty_runner import PtyEmulator
from softhand_hw.protocol import (
    ACK_ERROR,
    ACK_OK,
    Command,
    ControlMode,
    Frame,
    Param,
    pack_param_values,
    param_set_data,
    set_inputs_data,
    watchdog_byte,
)


def run(fw: BoardFirmware, t0: float, t1: float) -> None:
    """Advance the firmware from t0 to t1 in 1 ms steps, the host silent."""
    for k in range(round((t1 - t0) * 1000)):
        fw.advance(t0 + (k + 1) * 1e-3)


def req(fw: BoardFirmware, t: float, command: int, data: bytes = b"", device_id: int = 1):
    return [r.frame for r in fw.handle(Frame(device_id, command, data), t)]


def test_inputs_are_clamped_to_the_position_limits():
    fw = BoardFirmware()
    req(fw, 0, Command.ACTIVATE, b"\x03")
    req(fw, 0, Command.SET_INPUTS, set_inputs_data(25000))
    assert fw.command.position_ticks == 19000
    req(fw, 0, Command.SET_INPUTS, set_inputs_data(-300))
    assert fw.command.position_ticks == 0
    # new limits take effect at once
    assert req(
        fw,
        0,
        Command.GET_PARAM_LIST,
        param_set_data(
            Param.POS_LIMIT, pack_param_values(Param.POS_LIMIT, (100, 15000, 100, 15000))
        ),
    ) == [Frame(1, ACK_OK)]
    req(fw, 0, Command.SET_INPUTS, set_inputs_data(18000))
    assert fw.command.position_ticks == 15000


def test_currents_are_clamped_to_the_current_limit():
    fw = BoardFirmware(BoardSettings(current_limit_mA=800))
    req(fw, 0, Command.GET_PARAM_LIST, param_set_data(Param.CONTROL_MODE, b"\x02"))
    req(fw, 0, Command.ACTIVATE, b"\x03")
    req(fw, 0, Command.SET_INPUTS, set_inputs_data(3000))
    assert fw.command.current_mA == 800
    req(fw, 0, Command.SET_INPUTS, set_inputs_data(-3000))
    assert fw.command.current_mA == -800


def test_position_control_never_exceeds_the_current_limit():
    fw = BoardFirmware(BoardSettings(current_limit_mA=700))
    req(fw, 0, Command.ACTIVATE, b"\x03")
    req(fw, 0, Command.SET_INPUTS, set_inputs_data(19000))
    peak = 0.0
    for k in range(3000):
        fw.advance((k + 1) * 1e-3)
        peak = max(peak, abs(fw.reading.current_mA))
    assert peak == pytest.approx(700)  # it needed all of it, and no more
    assert fw.positions()[0] > 15000


@pytest.mark.parametrize(("action", "expect_open"), [("open", True), ("hold", False)])
def test_watchdog_acts_when_the_host_goes_silent(action, expect_open):
    fw = BoardFirmware(BoardSettings(watchdog_action=action))
    req(fw, 0, Command.ACTIVATE, b"\x03")
    req(fw, 0, Command.SET_INPUTS, set_inputs_data(12000))
    run(fw, 0, 2.0)
    assert abs(fw.positions()[0] - 12000) < 50
    assert req(fw, 2.0, Command.SET_WATCHDOG, bytes((watchdog_byte(0.2),))) == [Frame(1, ACK_OK)]
    run(fw, 2.0, 2.15)
    assert not fw.state.watchdog_tripped  # 150 ms of silence: not yet
    run(fw, 2.15, 4.5)
    assert fw.state.watchdog_tripped
    if expect_open:
        assert fw.positions()[0] < 200
    else:
        assert abs(fw.positions()[0] - 12000) < 100
    # new inputs from the host take over again
    req(fw, 4.5, Command.SET_INPUTS, set_inputs_data(5000))
    assert not fw.state.watchdog_tripped
    assert fw.command.position_ticks == 5000


def test_a_talking_host_keeps_the_watchdog_quiet():
    fw = BoardFirmware()
    req(fw, 0, Command.ACTIVATE, b"\x03")
    req(fw, 0, Command.SET_WATCHDOG, bytes((watchdog_byte(0.1),)))
    for k in range(1, 40):
        run(fw, (k - 1) * 0.05, k * 0.05)
        req(fw, k * 0.05, Command.GET_MEASUREMENTS)
    assert not fw.state.watchdog_tripped


def test_requests_for_another_device_are_ignored_and_broadcast_is_answered():
    fw = BoardFirmware(BoardSettings(device_id=3))
    assert req(fw, 0, Command.PING, device_id=4) == []
    assert req(fw, 0, Command.PING, device_id=0)[0].device_id == 3
    assert req(fw, 0, 0x77) == []  # unknown command: no answer
    assert req(
        fw, 0, Command.GET_PARAM_LIST, param_set_data(Param.CONTROL_MODE, b"\x09"), device_id=3
    ) == [Frame(3, ACK_ERROR)]


def test_activation_starts_from_where_the_motor_is():
    fw = BoardFirmware()
    req(fw, 0, Command.GET_PARAM_LIST, param_set_data(Param.CONTROL_MODE, b"\x02"))
    req(fw, 0, Command.SET_INPUTS, set_inputs_data(400))
    req(fw, 0, Command.ACTIVATE, b"\x03")
    run(fw, 0, 1.0)
    here = fw.positions()[0]
    assert here > 3000
    req(fw, 1.0, Command.GET_PARAM_LIST, param_set_data(Param.CONTROL_MODE, b"\x00"))
    req(fw, 1.0, Command.ACTIVATE, b"\x00")
    req(fw, 1.0, Command.ACTIVATE, b"\x03")
    assert fw.state.inputs[0] == here  # no jump to a stale target


def test_info_query_over_the_pty_answers_with_text():
    emu = PtyEmulator().start()
    try:
        fd = os.open(emu.device_path, os.O_RDWR | os.O_NOCTTY)
        try:
            os.write(fd, b"?\r\n")
            got = b""
            deadline = time.monotonic() + 2.0
            while b"encoders" not in got and time.monotonic() < deadline:
                if select.select([fd], [], [], 0.1)[0]:
                    got += os.read(fd, 1024)
        finally:
            os.close(fd)
    finally:
        emu.stop()
    assert got.startswith(b"SoftHand emulator")
    assert b"position limits: 0 19000" in got


# -- the default plant ---------------------------------------------------------------------


def settle(plant: Plant, command: MotorCommand, seconds: float) -> PlantReading:
    reading = PlantReading()
    for _ in range(round(seconds / plant.dt_s)):
        reading = plant.step(command)
    return reading


def test_current_mode_settles_where_motor_torque_meets_the_bands():
    plant = MotorTendonPlant()
    reading = settle(
        plant, MotorCommand(active=True, mode=ControlMode.CURRENT, current_mA=300), 5.0
    )
    # kt i = preload + k theta  ->  theta = (1.0 * 0.3 - 0.05) / 0.03
    expect = (0.3 - 0.05) / 0.03 * TICKS_PER_RAD
    assert reading.position_ticks == pytest.approx(expect, rel=0.01)
    assert reading.current_mA == 300


def test_an_object_stops_the_fingers():
    plant = MotorTendonPlant(contact_ticks=6000, contact_stiffness_Nm_per_rad=1.0)
    reading = settle(
        plant, MotorCommand(active=True, mode=ControlMode.CURRENT, current_mA=1000), 5.0
    )
    theta_c = 6000 / TICKS_PER_RAD
    # kt i = preload + k theta + kc (theta - theta_c)
    theta = (1.0 - 0.05 + 1.0 * theta_c) / (0.03 + 1.0)
    assert reading.position_ticks == pytest.approx(theta * TICKS_PER_RAD, rel=0.01)


def test_position_mode_reaches_the_target_without_overshoot():
    plant = MotorTendonPlant()
    command = MotorCommand(active=True, mode=ControlMode.POSITION, position_ticks=10000)
    peak = 0.0
    for _ in range(3000):
        r = plant.step(command)
        peak = max(peak, r.position_ticks)
    assert r.position_ticks == pytest.approx(10000, abs=10)
    assert peak < 10050


def test_an_inactive_motor_lets_the_bands_open_the_hand():
    plant = MotorTendonPlant()
    plant.reset(15000)
    reading = settle(plant, MotorCommand(active=False), 5.0)
    assert reading.position_ticks == 0
    assert reading.current_mA == 0


def test_travel_ends_at_the_mechanical_stop():
    plant = MotorTendonPlant(travel_ticks=16000)
    reading = settle(
        plant, MotorCommand(active=True, mode=ControlMode.CURRENT, current_mA=1500), 3.0
    )
    assert reading.position_ticks == pytest.approx(16000)
    assert math.isfinite(reading.velocity_ticks_s)


class ScriptedPlant(Plant):
    """A stand-in for the twin: reports what it is told and remembers its commands."""

    def __init__(self) -> None:
        self.commands: list[tuple[bool, int, float, float]] = []

    def reset(self, position_ticks: float = 0.0) -> None:
        self.commands.clear()

    def step(self, command: MotorCommand) -> PlantReading:
        self.commands.append(
            (command.active, command.mode, command.position_ticks, command.current_mA)
        )
        return PlantReading(1234.0, 56.0, 0.0)


def test_a_plugged_in_plant_drives_the_measurements():
    from softhand_hw.client import SoftHandClient

    plant = ScriptedPlant()
    emu = PtyEmulator(plant=plant).start()
    try:
        with SoftHandClient.serial(emu.device_path, timeout_s=0.1) as client:
            client.set_control_mode(ControlMode.CURRENT)
            client.set_current(222)
            client.activate()
            deadline = time.monotonic() + 2.0
            while (
                time.monotonic() < deadline
                and (True, ControlMode.CURRENT, 0.0, 222.0) not in plant.commands
            ):
                time.sleep(0.01)
            m = client.get_currents_and_positions()
    finally:
        emu.stop()
    assert (True, ControlMode.CURRENT, 0.0, 222.0) in plant.commands
    assert m.currents_mA == (56, 0)
    assert m.positions_ticks == (1234, 0, 0)
