"""benchmarks/canonical_grasps.py as a module, for the tests that run its pieces."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType


def canonical_benchmark() -> ModuleType:
    """The benchmark loaded once (benchmarks/ is not a package)."""
    name = "canonical_grasps_benchmark"
    if name not in sys.modules:  # its dataclasses look their module up there
        path = Path(__file__).resolve().parents[2] / "benchmarks" / "canonical_grasps.py"
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]
