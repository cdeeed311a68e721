"""``softhand arm-emulator`` as a user runs it: a separate process the client talks to."""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from arm_driver.client import Arm
from arm_driver.states import InterfaceState
from softhand.cli import main

SOFTHAND = Path(sys.executable).with_name("softhand")


def test_emulator_process_serves_the_client_and_reports_on_sigterm() -> None:
    with Arm(port=0) as arm:
        host, port = arm.bind()
        proc = subprocess.Popen(
            [str(SOFTHAND), "arm-emulator", "--remote", f"{host}:{port}", "--period-ms", "10",
             "--entry-cycles", "20", "--answer-timeout-ms", "50", "--json"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        try:
            arm.connect(10.0)
            arm.wait_for_monitor(5.0)
            arm.start_command_mode(10.0)
            goal = np.full(7, 0.1)
            arm.move_to(goal, speed_fraction=1.0)
            np.testing.assert_allclose(arm.state().commanded_position_rad, goal, atol=1e-6)
            np.testing.assert_allclose(arm.state().measured_position_rad, goal, atol=1e-6)
            assert arm.state().period_s == pytest.approx(0.010)
            arm.stop_command_mode()
        finally:
            proc.send_signal(signal.SIGTERM)
            out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    summary = json.loads(out)
    assert summary["period_ms"] == pytest.approx(10.0)
    assert summary["state"] == "MON" and summary["fallbacks"] == 0
    assert [t["to"] for t in summary["transitions"]] == ["MON", "CMD", "MON"]
    assert summary["transitions"][-1]["reason"] == "REMOTE_STOP"
    assert summary["commanded_rad"] == pytest.approx([0.1] * 7, abs=1e-6)


def test_emulator_runs_for_a_duration_and_counts_the_unanswered(capsys) -> None:
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # receives, never answers
    silent.bind(("127.0.0.1", 0))
    silent.settimeout(0.0)
    try:
        code = main(["arm-emulator", "--remote", f"127.0.0.1:{silent.getsockname()[1]}",
                     "--period-ms", "5", "--duration-s", "0.3", "--json"])  # fmt: skip
        received = []
        with contextlib.suppress(BlockingIOError):
            while True:
                received.append(silent.recv(2048))
    finally:
        silent.close()
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["cycles"] > 10
    assert summary["miss_counter"] == summary["cycles"]  # every packet went unanswered
    assert summary["quality"] == "UNACCEPTABLE" and summary["state"] == "MON"
    assert len(received) == summary["cycles"]
    assert all(len(d) == 916 and d[6:8] == b"\x06\x20" for d in received)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--remote", "no-port"], "--remote 'no-port': expected HOST:PORT"),
        (["--remote", "127.0.0.1:70000"], "port 70000 outside"),
        (["--remote", "127.0.0.1:5", "--bind", "127.0.0.1:x"], "--bind '127.0.0.1:x'"),
        (["--remote", "127.0.0.1:5", "--arm", "missing-arm"], "file not found"),
    ],
)
def test_bad_input_exits_2_naming_the_option(args, message, capsys) -> None:
    assert main(["arm-emulator", *args, "--duration-s", "0.1"]) == 2
    assert message in capsys.readouterr().err


def test_period_outside_1_to_100_ms_is_refused() -> None:
    for period in ("0", "101"):
        result = subprocess.run(
            [str(SOFTHAND), "arm-emulator", "--remote", "127.0.0.1:5", "--period-ms", period],
            capture_output=True, text=True, timeout=30,
        )  # fmt: skip
        assert result.returncode == 2
        assert "--period-ms" in result.stderr


def test_client_state_reports_monitor_from_the_process() -> None:
    with Arm(port=0) as arm:
        host, port = arm.bind()
        proc = subprocess.Popen(
            [str(SOFTHAND), "arm-emulator", "--remote", f"{host}:{port}", "--period-ms", "10",
             "--duration-s", "3"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            st = arm.connect(10.0)
            assert st.interface is InterfaceState.MON
            np.testing.assert_allclose(st.measured_pose[2, 3], 1.1785, atol=1e-6)
        finally:
            proc.terminate()
            proc.communicate(timeout=10)
