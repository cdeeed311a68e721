"""PyBullet digital twin: the SoftHand with its adaptive synergy, the arm, scenes, grasp trials.

Importing this package loads PyBullet with its start-up banner silenced, so that command
output (``--json`` above all) holds only what the command says.
"""

import ctypes
import os
import sys


def _import_pybullet_quietly() -> None:
    if "pybullet" in sys.modules:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    try:
        with open(os.devnull, "wb") as null:
            for fd in saved:
                os.dup2(null.fileno(), fd)
            import pybullet  # noqa: F401

            ctypes.CDLL(None).fflush(None)  # the banner may sit in C's stdio buffers
    finally:
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)


_import_pybullet_quietly()
