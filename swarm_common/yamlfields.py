"""Typed, validated reads from parsed YAML.

Every error names the file, the dotted key and the reason, because the person reading it is
editing that file by hand next to an aircraft.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """A configuration or scenario file that cannot be used, with where and why."""

    def __init__(self, path: str | Path, key: str, reason: str) -> None:
        self.path = str(path)
        self.key = key
        self.reason = reason
        where = f"{self.path}: {key}" if key else self.path
        super().__init__(f"{where}: {reason}")


def load_yaml_mapping(path: str | Path) -> Mapping[str, Any]:
    """Parse a YAML file whose top level must be a mapping."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(p, "", f"cannot read file: {exc.strerror or exc}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise ConfigError(p, "", f"not valid YAML{at}: {getattr(exc, 'problem', exc)}") from exc
    if not isinstance(data, Mapping):
        raise ConfigError(p, "", "the top level must be a mapping of keys to values")
    return data


class Fields:
    """A view of one YAML mapping that reads typed values and remembers where it is."""

    def __init__(self, data: Mapping[str, Any], path: str | Path, prefix: str = "") -> None:
        self._data = data
        self._path = path
        self._prefix = prefix
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self._prefix}{name}"

    def error(self, name: str, reason: str) -> ConfigError:
        return ConfigError(self._path, self.key(name), reason)

    def has(self, name: str) -> bool:
        return name in self._data

    def _raw(self, name: str, default: Any) -> Any:
        self._used.add(name)
        if name in self._data and self._data[name] is not None:
            return self._data[name]
        if default is _REQUIRED:
            raise self.error(name, "is required")
        return default

    def number(
        self,
        name: str,
        default: Any = None,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
    ) -> float:
        value = self._raw(name, _REQUIRED if default is None else default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"must be a number, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise self.error(name, f"must be finite, got {value!r}")
        if lo is not None and (x <= lo if lo_open else x < lo):
            raise self.error(name, f"must be {'>' if lo_open else '>='} {lo:g}, got {x:g}")
        if hi is not None and x > hi:
            raise self.error(name, f"must be <= {hi:g}, got {x:g}")
        return x

    def integer(
        self, name: str, default: Any = None, *, lo: int | None = None, hi: int | None = None
    ) -> int:
        value = self._raw(name, _REQUIRED if default is None else default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be a whole number, got {value!r}")
        if lo is not None and value < lo:
            raise self.error(name, f"must be >= {lo}, got {value}")
        if hi is not None and value > hi:
            raise self.error(name, f"must be <= {hi}, got {value}")
        return int(value)

    def string(self, name: str, default: Any = None, *, choices: tuple[str, ...] = ()) -> str:
        value = self._raw(name, _REQUIRED if default is None else default)
        if not isinstance(value, str) or not value:
            raise self.error(name, f"must be a non-empty string, got {value!r}")
        if choices and value not in choices:
            raise self.error(name, f"must be one of {', '.join(choices)}; got {value!r}")
        return value

    def boolean(self, name: str, default: Any = None) -> bool:
        value = self._raw(name, _REQUIRED if default is None else default)
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def section(self, name: str, *, required: bool = True) -> Fields:
        value = self._raw(name, _REQUIRED if required else {})
        if not isinstance(value, Mapping):
            raise self.error(name, "must be a mapping")
        return Fields(value, self._path, f"{self.key(name)}.")

    def sections(self, name: str) -> list[Fields]:
        value = self._raw(name, _REQUIRED)
        if not isinstance(value, list) or not value:
            raise self.error(name, "must be a non-empty list")
        out = []
        for i, item in enumerate(value):
            if not isinstance(item, Mapping):
                raise ConfigError(self._path, f"{self.key(name)}[{i}]", "must be a mapping")
            out.append(Fields(item, self._path, f"{self.key(name)}[{i}]."))
        return out

    def reject_unknown(self) -> None:
        """Typos in a hand-edited file must not silently fall back to defaults."""
        unknown = sorted(set(map(str, self._data)) - self._used)
        if unknown:
            raise self.error(unknown[0], "unknown key (check the spelling)")


_REQUIRED = object()
