"""The rig's own promises: a process that ends before the awaited line says why it ended."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from exec_rig import run_until

ABORT = {
    "outcome": "aborted",
    "phase": "transfer",
    "reason": "CommandModeLostError: controller left command mode (reason: MISSED_ANSWERS)",
    "rrd": "x" * 500,  # a long field after the reason: the end of stdout alone would miss it
}


def _child(stdout: str, code: int) -> subprocess.Popen:
    script = (
        "import sys; sys.stderr.write('execute: phase transfer: start\\n'); "
        f"sys.stdout.write({stdout!r}); sys.exit({code})"
    )
    return subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )


def test_an_early_exit_names_the_code_the_phase_and_the_reason():
    proc = _child(json.dumps(ABORT, sort_keys=True), 1)
    with pytest.raises(RuntimeError) as caught:
        run_until(proc, "phase approach: start", 30)
    text = str(caught.value)
    assert "phase transfer: start" in text  # the last stderr lines
    assert "exit code 1" in text
    assert f"aborted in phase transfer: {ABORT['reason']}" in text


def test_an_early_exit_without_json_shows_the_end_of_stdout():
    proc = _child("Traceback ... boom", 3)
    with pytest.raises(RuntimeError) as caught:
        run_until(proc, "phase approach: start", 30)
    assert "exit code 3" in str(caught.value) and "boom" in str(caught.value)
