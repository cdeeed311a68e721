"""The board's firmware as the host sees it: commands, parameters, limits and the watchdog.

Transport-free: a runner hands it request frames and the time, and sends back what it
returns. Time is passed in (seconds, monotonic), so tests can drive it without waiting.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from softhand_hw.decoder import INFO_QUERY_FRAME
from softhand_hw.emulator.plant import MotorCommand, MotorTendonPlant, Plant, PlantReading
from softhand_hw.protocol import (
    ACK_ERROR,
    ACK_OK,
    ACTIVATE_ON,
    BROADCAST_ID,
    Command,
    ControlMode,
    Frame,
    Param,
    ParamEntry,
    encode_param_list,
    pack_int16,
    watchdog_timeout_s,
)

MAX_CATCH_UP_STEPS = 200
"""Plant steps run at most per ``advance``; a starved emulator lets simulated time slip."""

SUPPORTED_MODES = (ControlMode.POSITION, ControlMode.CURRENT, ControlMode.CURRENT_AND_POSITION)


@dataclass
class BoardSettings:
    """Factory settings of the emulated board."""

    device_id: int = 1
    serial_number: int | None = 0x5AF7_0001
    """Sent in the PING reply (7.1+ firmware); None models older firmware (empty reply)."""
    firmware: str = "SoftHand emulator 7.x"
    encoders: int = 3
    position_limits_ticks: tuple[int, int] = (0, 19000)
    current_limit_mA: int = 1500
    position_resolution: int = 3
    watchdog_action: str = "open"
    """What the board does when the host goes silent: 'open' the hand or 'hold' position."""
    control_mode: ControlMode = ControlMode.POSITION


@dataclass
class Reply:
    """Bytes to send: a frame (``long`` for the 7.x long length form) or raw text."""

    frame: Frame | None = None
    long: bool = False
    raw: bytes = b""


@dataclass
class FirmwareState:
    active: bool = False
    mode: ControlMode = ControlMode.POSITION
    inputs: tuple[int, int] = (0, 0)
    watchdog_s: float = 0.0
    watchdog_tripped: bool = False
    last_heard_s: float = 0.0
    zero_offset_ticks: float = 0.0
    position_limits: list[int] = field(default_factory=lambda: [0, 19000, 0, 19000])
    current_limit_mA: int = 1500
    device_id: int = 1


class BoardFirmware:
    """Answers requests like the board and runs the plant at 1 kHz."""

    def __init__(
        self,
        settings: BoardSettings | None = None,
        plant: Plant | None = None,
        start_s: float = 0.0,
    ) -> None:
        self.settings = settings or BoardSettings()
        self.plant = plant or MotorTendonPlant()
        self.command = MotorCommand()
        self.reading = PlantReading()
        self.steps = 0
        self.state = FirmwareState()
        self._sim_s = start_s
        self._accel = 0.0
        self.restore_defaults(start_s)

    @property
    def device_id(self) -> int:
        return self.state.device_id

    def restore_defaults(self, now_s: float | None = None) -> None:
        s = self.settings
        lo, hi = s.position_limits_ticks
        self.state = FirmwareState(
            mode=s.control_mode,
            position_limits=[lo, hi, lo, hi],
            current_limit_mA=s.current_limit_mA,
            device_id=s.device_id,
            last_heard_s=self._sim_s if now_s is None else now_s,
        )
        self.plant.reset(lo)
        self.reading = PlantReading(float(lo), 0.0, 0.0)
        self._sync_command()

    # -- time ---------------------------------------------------------------------------------

    def advance(self, now_s: float) -> None:
        """Run the plant up to ``now_s`` and check the watchdog."""
        st = self.state
        if (
            st.watchdog_s > 0
            and st.active
            and not st.watchdog_tripped
            and now_s - st.last_heard_s > st.watchdog_s
        ):
            self._trip_watchdog()
        dt = self.plant.dt_s
        due = int((now_s - self._sim_s) / dt)
        if due <= 0:
            return
        if due > MAX_CATCH_UP_STEPS:
            self._sim_s = now_s - MAX_CATCH_UP_STEPS * dt
            due = MAX_CATCH_UP_STEPS
        step = self.plant.step
        command = self.command
        for _ in range(due):
            old_v = self.reading.velocity_ticks_s
            self.reading = step(command)
            self._accel = (self.reading.velocity_ticks_s - old_v) / dt
        self._sim_s += due * dt
        self.steps += due

    def _trip_watchdog(self) -> None:
        st = self.state
        st.watchdog_tripped = True
        cmd = self.command
        cmd.mode = ControlMode.POSITION
        if self.settings.watchdog_action == "hold":
            cmd.position_ticks = self.reading.position_ticks
        else:
            cmd.position_ticks = float(st.position_limits[0]) + st.zero_offset_ticks

    def _sync_command(self) -> None:
        """Derive the motor command from the host's inputs, mode and limits."""
        st, cmd = self.state, self.command
        cmd.active = st.active
        cmd.current_limit_mA = float(st.current_limit_mA)
        if st.watchdog_tripped:
            return  # the watchdog's command stands until the host sends new inputs
        value = st.inputs[0]
        if st.mode == ControlMode.CURRENT:
            cmd.mode = ControlMode.CURRENT
            cmd.current_mA = float(max(-st.current_limit_mA, min(st.current_limit_mA, value)))
        else:
            cmd.mode = ControlMode.POSITION
            lo, hi = st.position_limits[0], st.position_limits[1]
            cmd.position_ticks = float(max(lo, min(hi, value))) + st.zero_offset_ticks

    # -- measurements ---------------------------------------------------------------------------

    def positions(self) -> list[int]:
        pos = round(self.reading.position_ticks - self.state.zero_offset_ticks)
        pos = max(-32768, min(32767, pos))
        return [pos] + [0] * (self.settings.encoders - 1)

    def currents(self) -> list[int]:
        return [max(-32768, min(32767, round(self.reading.current_mA))), 0]

    # -- requests -------------------------------------------------------------------------------

    def handle(self, frame: Frame, now_s: float) -> list[Reply]:
        """Process one request; return what to send back (often nothing)."""
        if frame is INFO_QUERY_FRAME:
            return [Reply(raw=self.info_text().encode("ascii"))]
        st = self.state
        if frame.device_id not in (st.device_id, BROADCAST_ID):
            return []
        st.last_heard_s = now_s
        cmd, data = frame.command, frame.data
        me = st.device_id

        def reply(command: int, payload: bytes = b"", long: bool = False) -> list[Reply]:
            return [Reply(Frame(me, command, payload), long)]

        def ack(ok: bool = True) -> list[Reply]:
            return reply(ACK_OK if ok else ACK_ERROR)

        if cmd == Command.PING:
            sn = self.settings.serial_number
            return reply(Command.PING, b"" if sn is None else sn.to_bytes(4, "big"))
        if cmd == Command.GET_INFO:
            return reply(Command.GET_INFO, self.info_text().encode("ascii"), long=True)
        if cmd == Command.ACTIVATE:
            if len(data) == 1:
                self._set_active(bool(data[0] & ACTIVATE_ON))
            return []
        if cmd == Command.GET_ACTIVATE:
            return reply(cmd, bytes((ACTIVATE_ON if st.active else 0,)))
        if cmd in (Command.SET_INPUTS, Command.SET_INPUTS_ACK):
            if len(data) != 4:
                return ack(False) if cmd == Command.SET_INPUTS_ACK else []
            st.inputs = struct.unpack(">2h", data)
            st.watchdog_tripped = False
            self._sync_command()
            return ack() if cmd == Command.SET_INPUTS_ACK else []
        if cmd == Command.GET_INPUTS:
            return reply(cmd, pack_int16(st.inputs))
        if cmd == Command.GET_MEASUREMENTS:
            return reply(cmd, pack_int16(self.positions()))
        if cmd == Command.GET_CURRENTS:
            return reply(cmd, pack_int16(self.currents()))
        if cmd == Command.GET_CURR_AND_MEAS:
            return reply(cmd, pack_int16(self.currents() + self.positions()))
        if cmd == Command.GET_VELOCITIES:
            v = max(-32768, min(32767, round(self.reading.velocity_ticks_s)))
            return reply(cmd, pack_int16([v] + [0] * (self.settings.encoders - 1)))
        if cmd == Command.GET_ACCEL:
            a = max(-32768, min(32767, round(self._accel)))
            return reply(cmd, pack_int16([a] + [0] * (self.settings.encoders - 1)))
        if cmd == Command.SET_WATCHDOG:
            if len(data) != 1:
                return ack(False)
            st.watchdog_s = watchdog_timeout_s(data[0])
            st.watchdog_tripped = False
            return ack()
        if cmd == Command.GET_PARAM_LIST:
            return self._param_request(data, reply, ack)
        if cmd == Command.SET_ZEROS:
            st.zero_offset_ticks = self.reading.position_ticks
            self._sync_command()
            return ack()
        if cmd == Command.RESTORE_PARAMS or cmd == Command.STORE_DEFAULT_PARAMS:
            if cmd == Command.RESTORE_PARAMS:
                self.restore_defaults(now_s)
            return ack()
        if cmd in (
            Command.STORE_PARAMS,
            Command.INIT_MEM,
            Command.CALIBRATE,
            Command.HAND_CALIBRATE,
            Command.SET_BAUDRATE,
        ):
            return ack()
        if cmd == Command.GET_CYCLE_TIME:
            return reply(cmd, pack_int16([round(self.plant.dt_s * 1e6)]))
        return []  # unknown commands (and BOOTLOADER) get no answer, like the firmware

    def _set_active(self, on: bool) -> None:
        st = self.state
        if on and not st.active and st.mode != ControlMode.CURRENT:
            # Start from where the motor is: activation never makes the hand jump.
            here = round(self.reading.position_ticks - st.zero_offset_ticks)
            st.inputs = (max(st.position_limits[0], min(st.position_limits[1], here)), 0)
        st.active = on
        st.watchdog_tripped = False
        self._sync_command()

    def _param_request(self, data: bytes, reply, ack) -> list[Reply]:
        if len(data) < 2:
            return ack(False)
        index = int.from_bytes(data[:2], "big")
        if index == 0:
            return reply(Command.GET_PARAM_LIST, encode_param_list(self.param_entries()), True)
        st, value = self.state, data[2:]
        try:
            code = Param(index - 1)
        except ValueError:
            return ack(False)
        try:
            if code == Param.CONTROL_MODE and len(value) == 1:
                mode = ControlMode(value[0])
                if mode not in SUPPORTED_MODES:
                    return ack(False)
                st.mode = mode
                st.watchdog_tripped = False
            elif code == Param.POS_LIMIT and len(value) == 16:
                limits = list(struct.unpack(">4i", value))
                if limits[0] >= limits[1] or limits[0] < -32768 or limits[1] > 32767:
                    return ack(False)
                st.position_limits = limits
            elif code == Param.CURRENT_LIMIT and len(value) == 2:
                limit = struct.unpack(">h", value)[0]
                if limit <= 0:
                    return ack(False)
                st.current_limit_mA = limit
            elif code == Param.ID and len(value) == 1 and 1 <= value[0] <= 254:
                st.device_id = value[0]
            else:
                return ack(False)  # resolution is fixed in the emulator; bad sizes refused
        except ValueError:
            return ack(False)
        self._sync_command()
        return ack()

    def param_entries(self) -> list[ParamEntry]:
        st = self.state
        return [
            ParamEntry(Param.ID, "id", (st.device_id,)),
            ParamEntry(Param.CONTROL_MODE, "control mode", (int(st.mode),)),
            ParamEntry(Param.POS_LIMIT, "position limits", tuple(st.position_limits)),
            ParamEntry(
                Param.POS_RESOLUTION,
                "resolution",
                (self.settings.position_resolution,) * self.settings.encoders,
            ),
            ParamEntry(Param.CURRENT_LIMIT, "current limit", (st.current_limit_mA,)),
        ]

    def info_text(self) -> str:
        st = self.state
        return (
            f"{self.settings.firmware}\r\n"
            f"id: {st.device_id}\r\n"
            f"serial: {self.settings.serial_number or 0:08x}\r\n"
            f"active: {int(st.active)}\r\n"
            f"control mode: {ControlMode(st.mode).name.lower()}\r\n"
            f"position limits: {st.position_limits[0]} {st.position_limits[1]}\r\n"
            f"current limit: {st.current_limit_mA} mA\r\n"
            f"watchdog: {st.watchdog_s:.2f} s ({self.settings.watchdog_action})\r\n"
            f"encoders: {self.settings.encoders}\r\n"
        )
