"""Typed configuration: YAML files validated into pydantic models at load time.

A bad file fails here, with the file, the field and the reason, never later inside a
simulation or a driver. Every package's config model lives in a module of this package so
that hardware packages can share typed configs without depending on the rest of the stack.
"""

from softhand.config.loading import (
    CONFIG_ROOT,
    ConfigError,
    StrictModel,
    config_path,
    file_sha256,
    load_model,
    read_yaml,
    validate,
)

__all__ = [
    "CONFIG_ROOT",
    "ConfigError",
    "StrictModel",
    "config_path",
    "file_sha256",
    "load_model",
    "read_yaml",
    "validate",
]
