"""Loading YAML into strict pydantic models with one-line, culprit-naming errors."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from softhand.errors import InputError

CONFIG_ROOT = Path(__file__).resolve().parents[2] / "configs"
"""The project's ``configs/`` folder (hand/, arm/, objects/, campaigns/, cells/)."""

M = TypeVar("M", bound=BaseModel)


class ConfigError(InputError):
    """A config file that cannot be used: carries the file, the field path and the reason."""

    def __init__(self, source: str | Path, field: str, reason: str) -> None:
        self.source = str(source)
        self.field = field
        self.reason = reason
        where = f"{self.source}: {field}" if field else self.source
        super().__init__(f"{where}: {reason}")


class StrictModel(BaseModel):
    """Base of every config model: unknown keys and silent type coercion are refused."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def config_path(kind: str, name_or_path: str | Path) -> Path:
    """Resolve a config by preset name (``configs/<kind>/<name>.yaml``) or by file path."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or len(candidate.parts) > 1:
        return candidate
    return CONFIG_ROOT / kind / f"{name_or_path}.yaml"


def _field_path(loc: tuple[Any, ...]) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts)


def read_yaml(path: Path) -> Any:
    """Parse a YAML file, turning every way it can fail into a ``ConfigError``."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(path, "", "file not found") from None
    except OSError as exc:
        raise ConfigError(path, "", f"cannot read: {exc.strerror or exc}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(path, where, f"not valid YAML: {problem}") from None


def validate(model: type[M], data: Any, source: str | Path) -> M:
    """Validate parsed data into ``model``; the first problem becomes a one-line error."""
    if not isinstance(data, dict):
        raise ConfigError(source, "", "expected a mapping of keys at the top level")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        reason = first["msg"].removeprefix("Value error, ")
        if first["type"] == "extra_forbidden":
            reason = "unknown key (misspelt?)"
        elif first["type"] == "missing":
            reason = "missing required key"
        count = exc.error_count()
        if count > 1:
            reason += f" (and {count - 1} more problem{'s' if count > 2 else ''})"
        raise ConfigError(source, _field_path(first["loc"]), reason) from None


def load_model(model: type[M], path: str | Path) -> M:
    """Read and validate one YAML config file into ``model``."""
    path = Path(path)
    return validate(model, read_yaml(path), path)


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes: the identity of a hand model, mesh or campaign file."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
