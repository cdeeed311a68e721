"""KUKA LWR4+ over FRI 1.x: wire format, remote-side control loop, simulated controller.

Never imports PyBullet: the twin plugs into the simulated controller's plant interface
(``arm_driver.plant.ArmPlant``).
"""

from arm_driver.client import Arm, ArmState, ClientSettings, LoopStatistics, Motion
from arm_driver.emulator import ControllerEmulator, EmulatorSettings, EmulatorStatus
from arm_driver.plant import ArmPlant, LimitedPositionPlant
from arm_driver.states import FallbackReason, InterfaceState, KrlRequest, KrlState, Quality

__all__ = [
    "Arm",
    "ArmPlant",
    "ArmState",
    "ClientSettings",
    "ControllerEmulator",
    "EmulatorSettings",
    "EmulatorStatus",
    "FallbackReason",
    "InterfaceState",
    "KrlRequest",
    "KrlState",
    "LimitedPositionPlant",
    "LoopStatistics",
    "Motion",
    "Quality",
]
