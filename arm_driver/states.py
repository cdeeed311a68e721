"""FRI 1.x enumerations and the KRL hand-over codes this project defines (docs/fri.md)."""

from __future__ import annotations

from enum import IntEnum, IntFlag


class InterfaceState(IntEnum):
    """FRI interface state, as the controller reports it."""

    OFF = 0  # no FRI connection open: the controller sends nothing
    MON = 1  # monitor mode: packets flow, commands are mirrored, not executed
    CMD = 2  # command mode: the remote's joint positions drive the arm


class Quality(IntEnum):
    """FRI link quality, computed by the controller over the last 100 packets."""

    UNACCEPTABLE = 0  # commanding not allowed
    BAD = 1
    OK = 2
    PERFECT = 3


class ControlMode(IntEnum):
    """Controller the KRL program selects (``robot.control``)."""

    POSITION = 1
    CART_IMP = 2
    JNT_IMP = 3


class CommandFlags(IntFlag):
    """``cmdFlags`` of the command packet: which command fields the controller should use."""

    NONE = 0
    JNTPOS = 0x1
    JNTTRQ = 0x4
    JNTSTIFF = 0x10
    JNTDAMP = 0x20
    CARTPOS = 0x100
    TCPFT = 0x400
    CARTSTIFF = 0x1000
    CARTDAMP = 0x2000


# --- KRL hand-over (this project's convention, documented in docs/fri.md) -------------------
# Remote -> KRL: command packet krl.intData[KRL_REQUEST_INDEX] and krl.intData[KRL_MODE_INDEX].
# KRL -> remote: measurement packet krl.intData[KRL_STATE_INDEX] and krl.intData[KRL_REASON_INDEX].
KRL_REQUEST_INDEX = 0
KRL_MODE_INDEX = 1
KRL_STATE_INDEX = 0
KRL_REASON_INDEX = 1
KRL_READY_BIT = 0x1  # measurement krl.boolData bit 0: the KRL program listens for requests


class KrlRequest(IntEnum):
    """What the remote asks the KRL program for."""

    NONE = 0  # nothing: also acknowledges a refusal or a fallback
    START = 1  # friStart(): enter command mode
    STOP = 2  # friStop(): leave command mode


class KrlState(IntEnum):
    """Where the KRL program is in the hand-over."""

    IDLE = 0  # monitor mode, waiting for a START request
    STARTING = 1  # START seen: waiting until the remote has kept the timing long enough
    COMMANDING = 2  # friStart() done: command mode
    HALTED = 3  # refused or fell back: waiting for the remote to send NONE before a new START


class FallbackReason(IntEnum):
    """Why the controller refused command mode or fell back to monitor mode."""

    NONE = 0
    QUALITY = 1  # link quality below the minimum for commanding
    POSITION_LIMIT = 2  # a commanded joint position beyond its limit
    VELOCITY_LIMIT = 3  # a commanded step beyond the joint velocity limit
    INTERPOLATION = 4  # a command that does not continue from the commanded position
    UNSUPPORTED = 5  # cmdFlags or control mode the KRL program does not run
    MISSED_ANSWERS = 6  # more consecutive missing answers than extrapolation bridges
    REMOTE_STOP = 7  # the remote asked to leave command mode (not a fault)
