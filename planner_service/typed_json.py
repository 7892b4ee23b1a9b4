"""Typed dataclasses to JSON values and back, by their type hints (for the planner log).

Floats go out as Python's shortest repr, which reads back to the same double: a snapshot or a
configuration read back from the log is bit for bit the one the daemon used. Handles
dataclasses, ``tuple[X, ...]``, fixed tuples, ``X | None``, dicts of str keys, ``Path``, numpy
scalars and arrays (out only), and the JSON scalars. Fields a newer version added (with
defaults) are left at their defaults when reading an older record; unknown keys are an error.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any

import numpy as np


class DecodeError(ValueError):
    """A JSON value that does not fit the type asked for."""


def to_json(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: to_json(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if not callable(getattr(value, f.name))
        }
    if isinstance(value, (tuple, list)):
        return [to_json(v) for v in value]
    if isinstance(value, dict):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.ndarray):
        return to_json(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, bytes):
        raise TypeError("bytes are not written to the planner log")  # keys stay out of it
    return value


def from_json(cls: Any, data: Any, where: str = "$") -> Any:
    """``data`` (from ``json.loads``) as a value of type ``cls``."""
    origin = typing.get_origin(cls)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(cls)
        if data is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return from_json(option, data, where)
            except DecodeError as exc:
                errors.append(str(exc))
        raise DecodeError("; ".join(errors))
    if origin is tuple:
        args = typing.get_args(cls)
        _expect(isinstance(data, list), where, "a list", data)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(from_json(args[0], v, f"{where}[{i}]") for i, v in enumerate(data))
        _expect(len(args) == len(data), where, f"{len(args)} items", data)
        return tuple(
            from_json(a, v, f"{where}[{i}]")
            for i, (a, v) in enumerate(zip(args, data, strict=True))
        )
    if origin is dict:
        key, val = typing.get_args(cls)
        _expect(isinstance(data, dict), where, "an object", data)
        return {from_json(key, k): from_json(val, v, f"{where}.{k}") for k, v in data.items()}
    if dataclasses.is_dataclass(cls) and isinstance(cls, type):
        return _dataclass(cls, data, where)
    if cls is float:
        _expect(isinstance(data, (int, float)) and not isinstance(data, bool), where, "a number",
                data)  # fmt: skip
        return float(data)
    if cls is int or cls is bool or cls is str:
        _expect(type(data) is cls, where, cls.__name__, data)
        return data
    if cls is Path:
        _expect(isinstance(data, str), where, "a path", data)
        return Path(data)
    if cls is Any:
        return data
    raise DecodeError(f"{where}: cannot read a {cls!r}")


def _dataclass(cls: type, data: Any, where: str) -> Any:
    _expect(isinstance(data, dict), where, f"a {cls.__name__} object", data)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = set(data) - set(fields)
    if unknown:
        raise DecodeError(f"{where}: unknown field {sorted(unknown)[0]!r} of {cls.__name__}")
    kwargs = {
        name: from_json(hints[name], data[name], f"{where}.{name}")
        for name in fields
        if name in data
    }
    try:
        return cls(**kwargs)
    except TypeError as exc:  # a required field missing
        raise DecodeError(f"{where}: {exc}") from None


def _expect(ok: bool, where: str, what: str, data: Any) -> None:
    if not ok:
        raise DecodeError(f"{where}: expected {what}, got {str(data)[:60]!r}")
