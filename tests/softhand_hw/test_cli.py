"""``softhand hand ...`` and ``softhand hand-emulator`` from the command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from softhand.cli import main
from softhand_hw.emulator.can_runner import CanEmulator
from softhand_hw.emulator.faults import FaultSettings
from softhand_hw.emulator.pty_runner import PtyEmulator

SOFTHAND = Path(sys.executable).with_name("softhand")


@pytest.fixture
def pty_board():
    emu = PtyEmulator().start()
    yield emu
    emu.stop()


def run_json(capsys, *argv: str) -> dict:
    code = main([*argv, "--json"])
    out = capsys.readouterr().out
    assert code == 0, out
    return json.loads(out.strip().splitlines()[-1])


def test_ping_info_status(capsys, pty_board):
    port = ["--port", pty_board.device_path, "--timeout-ms", "100"]
    ping = run_json(capsys, "hand", "ping", *port)
    assert ping["ok"] is True
    assert ping["serial_number"] == "5af70001"
    info = run_json(capsys, "hand", "info", *port)
    assert info["params"]["position_limits_ticks"] == [0, 19000]
    assert info["info"].startswith("SoftHand emulator")
    status = run_json(capsys, "hand", "status", *port)
    assert status["active"] is False
    assert status["position_ticks"] == 0


def test_close_then_open(capsys, pty_board):
    port = ["--port", pty_board.device_path]
    closed = run_json(capsys, "hand", "close", *port, "--closure", "0.5", "--wait-s", "1.0")
    assert closed["active"] is True
    assert abs(closed["position_ticks"] - 9500) < 100
    opened = run_json(capsys, "hand", "open", *port, "--wait-s", "1.0")
    assert opened["position_ticks"] < 100


def test_close_with_current_and_with_a_profile(capsys, pty_board):
    port = ["--port", pty_board.device_path]
    s = run_json(capsys, "hand", "close", *port, "--current-ma", "250", "--wait-s", "0.3")
    assert s["control_mode"] == "current"
    assert s["current_mA"] == 250
    s = run_json(
        capsys,
        "hand",
        "close",
        *port,
        "--profile-peak-ma",
        "400",
        "--ramp-s",
        "0.2",
        "--hold-s",
        "0.1",
    )
    record = s["record"]
    assert record["commanded_mA"][-1] == 400
    assert len(record["t_s"]) == len(record["position_ticks"]) > 10


def test_watch_streams_samples(capsys, pty_board):
    code = main(
        [
            "hand",
            "watch",
            "--port",
            pty_board.device_path,
            "--rate-hz",
            "50",
            "--duration-s",
            "0.2",
            "--json",
        ]
    )
    lines = capsys.readouterr().out.strip().splitlines()
    assert code == 0
    rows = [json.loads(line) for line in lines]
    assert 3 <= len(rows) <= 12
    assert all(set(r) == {"t_s", "position_ticks", "current_mA"} for r in rows)


def test_over_virtual_can(capsys):
    channel = f"softhand-cli-{uuid.uuid4().hex}"
    emu = CanEmulator(channel, "virtual").start()
    try:
        ping = run_json(capsys, "hand", "ping", "--can", channel, "--interface", "virtual")
        assert ping["where"] == f"CAN virtual:{channel}"
        status = run_json(capsys, "hand", "status", "--can", channel, "--interface", "virtual")
        assert status["control_mode"] == "position"
    finally:
        emu.stop()


def test_exit_codes(capsys, pty_board):
    port = ["--port", pty_board.device_path]
    assert main(["hand", "close", *port, "--closure", "1.5"]) == 2
    assert "closure" in capsys.readouterr().err
    assert main(["hand", "ping", *port, "--can", "x", "--interface", "virtual"]) == 2
    assert main(["hand", "ping", "--port", "/dev/softhand-no-such-port"]) == 1
    assert "cannot open serial port" in capsys.readouterr().err


def test_a_silent_board_fails_with_exit_1(capsys):
    emu = PtyEmulator(faults=FaultSettings(silent=True)).start()
    try:
        code = main(["hand", "ping", "--port", emu.device_path, "--timeout-ms", "20"])
    finally:
        emu.stop()
    assert code == 1
    assert "no reply to PING" in capsys.readouterr().err


def test_hand_emulator_prints_its_port_first_and_answers(capsys):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [str(SOFTHAND), "hand-emulator", "--id", "5", "--duration-s", "20"],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        path = proc.stdout.readline().strip()
        assert Path(path).exists()
        ping = run_json(capsys, "hand", "ping", "--port", path, "--id", "5")
        assert ping["device_id"] == 5
    finally:
        proc.terminate()
        proc.wait(10)
    assert proc.returncode == 0


def test_help_has_examples():
    out = subprocess.run(
        [str(SOFTHAND), "hand", "close", "--help"], capture_output=True, text=True, timeout=60
    )
    assert "Example: softhand hand close" in out.stdout
    out = subprocess.run(
        [str(SOFTHAND), "hand-emulator", "--help"], capture_output=True, text=True, timeout=60
    )
    assert "Example: softhand hand-emulator" in out.stdout


def test_hand_emulator_on_a_missing_can_interface_fails_with_exit_1(capsys):
    assert main(["hand-emulator", "--can", "x", "--interface", "no-such-interface"]) == 1
    assert "cannot open CAN channel" in capsys.readouterr().err
    assert main(["hand-emulator", "--watchdog-action", "explode"]) == 2


def test_without_a_port_the_candidates_are_pinged(capsys, monkeypatch):
    import softhand_hw.discovery as discovery

    monkeypatch.setattr(discovery, "candidate_ports", lambda ports=None: [])
    assert main(["hand", "ping"]) == 1
    assert "did not answer on any port (tried: none found)" in capsys.readouterr().err
