"""Shared test settings: nothing leaves the machine, nothing waits forever."""

import os

os.environ.setdefault("RERUN_ANALYTICS", "false")
