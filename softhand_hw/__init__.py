"""SoftHand board: qbrobotics serial protocol, serial and CAN transports, client, emulator.

Never imports PyBullet: the twin plugs into the emulator's ``Plant`` interface from
``sim_twin``. Start with ``SoftHandClient.serial(port)`` or ``SoftHandClient.can(channel,
interface)``; the protocol is described in docs/softhand_protocol.md.
"""

from softhand_hw.client import BoardParams, Measurements, SoftHandClient
from softhand_hw.errors import (
    DeviceNotFoundError,
    DeviceReplyError,
    HandDisconnectedError,
    HandError,
    HandInputError,
    HandProtocolError,
    HandTimeoutError,
)
from softhand_hw.profile import ClosureRecord, CurrentProfile
from softhand_hw.protocol import Command, ControlMode, Frame, Param

__all__ = [
    "BoardParams",
    "ClosureRecord",
    "Command",
    "ControlMode",
    "CurrentProfile",
    "DeviceNotFoundError",
    "DeviceReplyError",
    "Frame",
    "HandDisconnectedError",
    "HandError",
    "HandInputError",
    "HandProtocolError",
    "HandTimeoutError",
    "Measurements",
    "Param",
    "SoftHandClient",
]
