"""The console script's stdout holds only what the command prints: C libraries' printf output
(Bullet's warnings) goes to stderr, so ``--json`` output and a twin cell's JSON lines parse."""

from __future__ import annotations

import json
import subprocess
import sys

# A command that, like PyBullet, prints from C onto descriptor 1 before and after its JSON line.
CHILD = """
import ctypes, json, sys
import softhand.cli as cli

libc = ctypes.CDLL(None)

def noisy_main(argv=None, **_):
    libc.printf(b"b3Warning: axis of motion not a unit axis\\n")
    libc.fflush(None)
    print(json.dumps({"closure_index": 71.85}))
    libc.printf(b"b3Warning: again\\n")
    libc.fflush(None)
    return 0

cli.main = noisy_main
cli.run()
"""


def test_c_library_output_goes_to_stderr_and_the_json_line_stays_alone_on_stdout():
    done = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == {"closure_index": 71.85}
    assert done.stdout.count("\n") == 1
    assert "axis of motion not a unit axis" in done.stderr and "again" in done.stderr


def test_the_installed_command_prints_parseable_json():
    done = subprocess.run(
        [sys.executable, "-m", "softhand", "sim", "closure", "--duration", "0.05", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["duration_s"] == 0.05
