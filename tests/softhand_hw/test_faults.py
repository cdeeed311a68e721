"""The driver under faults injected by the emulator: it recovers by retrying, and fails with
the right error (never a hang) when it cannot."""

from __future__ import annotations

import threading
import time

import pytest

from softhand_hw.discovery import find_board
from softhand_hw.emulator.faults import FaultSettings
from softhand_hw.errors import (
    DeviceNotFoundError,
    HandDisconnectedError,
    HandProtocolError,
    HandTimeoutError,
)


@pytest.mark.parametrize("link", ["pty", "virtual"])
def test_ten_percent_of_replies_dropped_still_completes_1000_commands(board_factory, link):
    b = board_factory(link, faults=FaultSettings(drop_reply_probability=0.1, seed=5))
    with b.connect(timeout_s=0.02, attempts=6) as client:
        readings = [client.get_positions() for _ in range(1000)]
        assert len(readings) == 1000
        assert all(len(r) == 3 for r in readings)
        dropped = b.emulator.faults.counters.dropped
        assert 50 < dropped < 150  # about 10 % of ~1,100 replies were dropped...
        # ...and each drop cost one retry (a few more if a reply came late on a busy machine)
        assert dropped <= client.retries <= dropped + 10


def test_corrupted_replies_are_refused_and_retried(board_factory):
    b = board_factory("pty", faults=FaultSettings(corrupt_probability=0.3, seed=1))
    with b.connect(timeout_s=0.02, attempts=8) as client:
        first = client.get_currents_and_positions()
        for _ in range(300):  # the hand is at rest: any wrong value came from corruption
            assert client.get_currents_and_positions() == first
        counters = client.backend.decoder.counters
    assert b.emulator.faults.counters.corrupted > 50
    assert client.retries > 0
    assert counters.bad_checksum + counters.garbage_bytes + counters.wrong_id > 0


def test_every_reply_corrupted_is_a_protocol_error_with_the_bytes(board_factory):
    b = board_factory("pty", faults=FaultSettings(corrupt_probability=1.0, seed=2))
    with b.connect(timeout_s=0.02, attempts=3) as client, pytest.raises(HandProtocolError) as info:
        client.get_positions()
    err = info.value
    assert err.command == "GET_MEASUREMENTS"
    assert err.attempts == 3
    assert err.bytes_seen  # the bytes that came back
    assert sum(v for k, v in err.counters.items() if k != "frames") > 0


@pytest.mark.parametrize("link", ["pty", "virtual"])
def test_a_silent_board_times_out_after_every_attempt(board_factory, link):
    b = board_factory(link, faults=FaultSettings(silent=True))
    with b.connect(timeout_s=0.05, attempts=3) as client:
        t0 = time.monotonic()
        with pytest.raises(HandTimeoutError) as info:
            client.get_currents()
        elapsed = time.monotonic() - t0
    assert info.value.command == "GET_CURRENTS"
    assert info.value.attempts == 3
    assert 0.15 <= elapsed < 2.0  # three attempts of 50 ms, and no hang


def test_a_slow_board_still_answers_through_retries(board_factory):
    b = board_factory("pty", faults=FaultSettings(delay_s=0.03))
    with b.connect(timeout_s=0.02, attempts=3) as client:
        assert client.get_positions() == (0, 0, 0)
        assert client.retries >= 1
    time.sleep(0.1)  # let the late replies of the retried attempts arrive and be discarded
    b.emulator.faults.settings.delay_s = 0.2  # slower than all attempts together
    with b.connect(timeout_s=0.02, attempts=3) as client, pytest.raises(HandTimeoutError):
        client.get_positions()


def test_closing_the_pty_mid_command_raises_disconnected_within_the_timeout(board_factory):
    b = board_factory("pty", faults=FaultSettings(silent=True))
    with b.connect(timeout_s=2.0, attempts=3) as client:
        timer = threading.Timer(0.1, b.emulator.unplug)
        timer.start()
        t0 = time.monotonic()
        with pytest.raises(HandDisconnectedError) as info:
            client.get_position()
        elapsed = time.monotonic() - t0
        timer.join()
        assert info.value.command == "GET_MEASUREMENTS"
        assert elapsed < 2.0  # within one attempt's timeout, not after all the retries
        with pytest.raises(HandDisconnectedError):  # and every later call fails the same way
            client.ping()


def test_find_board_names_every_port_it_tried(board_factory):
    live = board_factory("pty")
    dead = board_factory("pty", faults=FaultSettings(silent=True))
    missing = "/dev/softhand-no-such-port"
    assert (
        find_board(1, [dead.emulator.device_path, live.emulator.device_path])
        == live.emulator.device_path
    )
    with pytest.raises(DeviceNotFoundError) as info:
        find_board(1, [dead.emulator.device_path, missing], timeout_s=0.02)
    assert info.value.ports_tried == [dead.emulator.device_path, missing]
    assert missing in str(info.value)


def test_a_bus_shut_down_mid_command_raises_disconnected(board_factory):
    b = board_factory("virtual", faults=FaultSettings(silent=True))
    with b.connect(timeout_s=0.3, attempts=3) as client:
        timer = threading.Timer(0.05, client.backend.bus.shutdown)
        timer.start()
        t0 = time.monotonic()
        with pytest.raises(HandDisconnectedError) as info:
            client.get_position()
        elapsed = time.monotonic() - t0
        timer.join()
    assert info.value.command == "GET_MEASUREMENTS"
    assert elapsed < 0.6  # at the latest when the attempt in flight ends, not after all three
