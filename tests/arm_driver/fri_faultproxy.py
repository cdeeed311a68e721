"""A UDP proxy between the simulated controller and the client that misbehaves on purpose.

The controller sends to the proxy's controller-side socket; the proxy forwards to the client
from its client-side socket, and the client's answers travel back the same way. A fault plan
decides per datagram: pass, drop, delay, duplicate, hold for reordering, or corrupt. Every
datagram the client sends is also recorded (bytes), so tests can check what the client said.
"""

from __future__ import annotations

import heapq
import itertools
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

TO_CLIENT = "to_client"  # measurement packets
TO_CONTROLLER = "to_controller"  # command packets


@dataclass(frozen=True)
class Fault:
    """What to do with one datagram."""

    action: str = "pass"  # pass | drop | delay | duplicate | hold | corrupt
    delay_s: float = 0.0
    byte_index: int = 0  # for corrupt: which byte to flip


PASS = Fault()
DROP = Fault("drop")
DUPLICATE = Fault("duplicate")
HOLD = Fault("hold")  # keep until the next datagram in the same direction, then send after it

FaultPlan = Callable[[str, int], Fault]  # (direction, index in that direction) -> fault


def no_faults(direction: str, index: int) -> Fault:
    return PASS


class FaultProxy:
    """Loopback proxy; ``controller_port`` is what the controller sends to."""

    def __init__(self, client: tuple[str, int], plan: FaultPlan = no_faults) -> None:
        self.client = client
        self.plan = plan
        self.controller: tuple[str, int] | None = None
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # controller side
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # client side
        self.a.bind(("127.0.0.1", 0))
        self.b.bind(("127.0.0.1", 0))
        self.controller_side = self.a.getsockname()
        self.counts = {TO_CLIENT: 0, TO_CONTROLLER: 0}
        self.faults = {TO_CLIENT: 0, TO_CONTROLLER: 0}
        self.client_datagrams: list[bytes] = []  # everything the client sent, in order
        self._held: dict[str, tuple[bytes, tuple[str, int]] | None] = {
            TO_CLIENT: None,
            TO_CONTROLLER: None,
        }
        self._delayed: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        self._order = itertools.count()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fault-proxy", daemon=True)

    def start(self) -> FaultProxy:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.a.close()
        self.b.close()

    def _forward(self, direction: str, data: bytes) -> None:
        if direction == TO_CLIENT:
            out, dest = self.b, self.client
        else:
            if self.controller is None:
                return
            out, dest = self.a, self.controller
        index = self.counts[direction]
        self.counts[direction] = index + 1
        fault = self.plan(direction, index)
        if fault.action != "pass":
            self.faults[direction] += 1
        held = self._held[direction]
        if fault.action == "drop":
            pass
        elif fault.action == "delay":
            heapq.heappush(
                self._delayed,
                (time.perf_counter() + fault.delay_s, next(self._order), out, data, dest),
            )
        elif fault.action == "duplicate":
            out.sendto(data, dest)
            out.sendto(data, dest)
        elif fault.action == "hold":
            self._held[direction] = (data, dest)
            return  # released after the next datagram of this direction
        elif fault.action == "corrupt":
            b = bytearray(data)
            b[fault.byte_index % len(b)] ^= 0xFF
            out.sendto(bytes(b), dest)
        else:
            out.sendto(data, dest)
        if held is not None:
            self._held[direction] = None
            out.sendto(held[0], held[1])

    def _run(self) -> None:
        while not self._stop.is_set():
            timeout = 0.02
            if self._delayed:
                timeout = max(0.0, min(timeout, self._delayed[0][0] - time.perf_counter()))
            ready, _, _ = select.select([self.a, self.b], [], [], timeout)
            now = time.perf_counter()
            while self._delayed and self._delayed[0][0] <= now:
                _, _, out, data, dest = heapq.heappop(self._delayed)
                out.sendto(data, dest)
            for sock in ready:
                try:
                    data, source = sock.recvfrom(2048)
                except OSError:
                    continue
                if sock is self.a:
                    self.controller = source
                    self._forward(TO_CLIENT, data)
                else:
                    self.client_datagrams.append(data)
                    self._forward(TO_CONTROLLER, data)


class ScriptedFaults:
    """A plan that does nothing until ``arm()``, then applies faults at offsets from there."""

    def __init__(self) -> None:
        self.start: dict[str, int] | None = None
        self.script: dict[tuple[str, int], Fault] = {}
        self.sustained: dict[str, tuple[int, Fault]] = {}
        self.probability: dict[str, tuple[float, Fault]] = {}
        self._rng = None

    def arm(
        self,
        proxy: FaultProxy,
        script: dict[tuple[str, int], Fault] | None = None,
        sustained: dict[str, tuple[int, Fault]] | None = None,
        random_loss: dict[str, float] | None = None,
        seed: int = 0,
    ) -> None:
        import random

        self.script = script or {}
        self.sustained = sustained or {}
        self.probability = {d: (p, DROP) for d, p in (random_loss or {}).items()}
        self._rng = random.Random(seed)
        self.start = dict(proxy.counts)

    def __call__(self, direction: str, index: int) -> Fault:
        if self.start is None:
            return PASS
        offset = index - self.start[direction]
        if (direction, offset) in self.script:
            return self.script[(direction, offset)]
        if direction in self.sustained and offset >= self.sustained[direction][0]:
            return self.sustained[direction][1]
        if direction in self.probability and self._rng.random() < self.probability[direction][0]:
            return self.probability[direction][1]
        return PASS


class RandomFaults:
    """Each datagram independently: drop, duplicate, hold (reorder), delay, or pass; seeded."""

    def __init__(self, seed: int, rates: dict[str, dict[str, float]], delay_s: float) -> None:
        import random

        self._rng = random.Random(seed)
        self.rates = rates  # direction -> {action: probability}
        self.delay_s = delay_s
        self.enabled = False

    def __call__(self, direction: str, index: int) -> Fault:
        if not self.enabled:
            return PASS
        r = self._rng.random()
        for action, p in self.rates.get(direction, {}).items():
            if r < p:
                return Fault(action, delay_s=self.delay_s)
            r -= p
        return PASS
