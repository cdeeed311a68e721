"""Fixtures: a client and a simulated controller on loopback, optionally through a fault proxy.

Nothing here asserts a timing. The machine is shared and loaded, and client, controller and
proxy share one interpreter, so the test controller waits up to ``ANSWER_TIMEOUT_S`` for an
answer (the cycle stretches instead of counting a miss) and grades latency leniently: a miss
in these tests is a datagram the proxy really dropped or delayed, not a scheduling stall.
The quality arithmetic itself is tested exactly in test_fri_quality.py.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from fri_faultproxy import FaultPlan, FaultProxy

from arm_driver.client import Arm, ClientSettings
from arm_driver.emulator import ControllerEmulator, EmulatorSettings
from arm_driver.quality import QualityThresholds

PERIOD_S = 0.004
ENTRY_CYCLES = 20
ANSWER_TIMEOUT_S = 0.05
LENIENT = QualityThresholds(perfect_latency=20.0, perfect_jitter=40.0, ok_latency=40.0)


@pytest.fixture(autouse=True, scope="session")
def _short_switch_interval() -> Iterator[None]:
    """Hand the GIL over every 0.5 ms so the loops in this process keep their cycles."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    yield
    sys.setswitchinterval(old)


@dataclass
class Rig:
    arm: Arm
    emulator: ControllerEmulator
    proxy: FaultProxy | None = None

    def command_mode(self, timeout_s: float = 10.0) -> None:
        self.arm.connect(5.0)
        self.arm.wait_for_monitor(5.0)
        self.arm.start_command_mode(timeout_s)

    def close(self) -> None:
        self.arm.close()
        self.emulator.stop()
        if self.proxy is not None:
            self.proxy.stop()


@pytest.fixture
def make_rig() -> Iterator:
    """``make_rig(plan=None, emulator=EmulatorSettings(...), client=ClientSettings(...))``."""
    rigs: list[Rig] = []

    def make(
        plan: FaultPlan | None = None,
        emulator: EmulatorSettings | None = None,
        client: ClientSettings | None = None,
        open_fri: bool = True,
    ) -> Rig:
        arm = Arm(port=0, settings=client or ClientSettings(link_timeout_s=0.1))
        address = arm.bind()
        proxy = None
        remote = address
        if plan is not None:
            proxy = FaultProxy(address, plan).start()
            remote = proxy.controller_side
        settings_ = emulator or settings()
        emu = ControllerEmulator(remote, settings_).start(open_fri=open_fri)
        rig = Rig(arm, emu, proxy)
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        rig.close()


def settings(**kw) -> EmulatorSettings:
    """Test emulator settings: short period, short entry, trace on; override any field."""
    base = {
        "period_s": PERIOD_S,
        "entry_cycles": ENTRY_CYCLES,
        "trace_capacity": 30000,
        "answer_timeout_s": ANSWER_TIMEOUT_S,
        "thresholds": LENIENT,
    }
    base.update(kw)
    return EmulatorSettings(**base)
