"""Board emulator: the firmware model, its pluggable plant, fault injection and runners.

``PtyEmulator`` serves on a pseudo-terminal, ``CanEmulator`` on a python-can channel; both run
in a thread (``start()``) or in place (``run()``).
"""

from softhand_hw.emulator.faults import FaultSettings
from softhand_hw.emulator.firmware import BoardFirmware, BoardSettings
from softhand_hw.emulator.plant import (
    MotorCommand,
    MotorTendonPlant,
    Plant,
    PlantReading,
    PositionLoop,
)

__all__ = [
    "BoardFirmware",
    "BoardSettings",
    "FaultSettings",
    "MotorCommand",
    "MotorTendonPlant",
    "Plant",
    "PlantReading",
    "PositionLoop",
]
