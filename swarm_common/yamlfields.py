"""Hand-edited YAML files read into pydantic models; errors as ``FILE: dotted.key: reason``.

Every error names the file, the dotted key and the reason, because the person reading it is
editing that file by hand next to an aircraft. The models (``Section`` subclasses, in
``swarm_common.scenario`` and ``planner_service.config``) hold the rules; this module holds what
they share: the strict scalar types, the error translation and the JSON Schema generator.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, ClassVar, TypeVar

import yaml
from pydantic import (
    AllowInfNan,
    BaseModel,
    ConfigDict,
    Strict,
    StringConstraints,
    ValidationError,
    ValidatorFunctionWrapHandler,
    WrapValidator,
    model_validator,
)
from pydantic.json_schema import GenerateJsonSchema, JsonSchemaValue
from pydantic_core import ErrorDetails, PydanticCustomError, core_schema

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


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
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ConfigError(p, "", f"cannot read file: {reason}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise ConfigError(p, "", f"not valid YAML{at}: {getattr(exc, 'problem', exc)}") from exc
    except RecursionError:
        raise ConfigError(p, "", "not usable YAML: nested too deeply") from None
    if not isinstance(data, Mapping):
        raise ConfigError(p, "", "the top level must be a mapping of keys to values")
    return data


# Strict scalars: YAML's 1 is a number, "1" is not; true is not 1; 2.0 is not a whole number.
Number = Annotated[float, Strict(), AllowInfNan(False)]
Whole = Annotated[int, Strict()]
Flag = Annotated[bool, Strict()]
Text = Annotated[str, Strict(), StringConstraints(min_length=1)]


class Section(BaseModel):
    """One mapping of a file: unknown keys are errors (a typo must not fall back to a default).

    A key left empty (``key:``, YAML null) is as if absent, so its default applies (``rules:``
    with its lines commented out is the default rules); except the keys in ``null_is_error``,
    whose mere presence means something (``web:`` turns the live map on): there it is an error.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)
    null_is_error: ClassVar[frozenset[str]] = frozenset()

    @model_validator(mode="before")
    @classmethod
    def _null_is_absent(cls, data: Any) -> Any:
        if not isinstance(data, Mapping):
            return data  # pydantic says "must be a mapping"
        out = {}
        for key, value in data.items():
            name = str(key)
            if value is None:
                if name in cls.null_is_error:
                    raise invalid(name, "is required (give it a value or leave the key out)")
                continue
            out[name] = value
        return out


def invalid(key: str, reason: str) -> PydanticCustomError:
    """An error for a model validator to raise at ``key`` below the model's own place."""
    return PydanticCustomError("config", "{reason}", {"key": key, "reason": reason})


def reason_for_any_error(reason: str) -> WrapValidator:
    """Annotation: whatever is wrong with this value, say ``reason`` (e.g. a four-item list)."""

    def wrap(value: Any, handler: ValidatorFunctionWrapHandler) -> Any:
        try:
            return handler(value)
        except ValidationError:
            raise invalid("", f"{reason}, got {_shown(value)}") from None

    return WrapValidator(wrap)


M = TypeVar("M", bound=BaseModel)


def validate(model: type[M], data: Mapping[str, Any], path: str | Path) -> M:
    """``data`` (one file's) as ``model``; the first error as ConfigError."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise ConfigError(path, _key(first), _reason(first)) from None


def _key(error: ErrorDetails) -> str:
    parts = [*error["loc"]]
    extra = (error.get("ctx") or {}).get("key", "") if error["type"] == "config" else ""
    key = ""
    for part in parts:
        key += f"[{part}]" if isinstance(part, int) else (f".{part}" if key else str(part))
    if extra:
        key = f"{key}{'' if extra.startswith('[') or not key else '.'}{extra}"
    return key


def _number(x: Any) -> str:
    return f"{x:g}" if isinstance(x, float) else _shown(x)


def _shown(value: Any, limit: int = 60) -> str:
    """``repr`` of a value from the file, cut short (a whole list pasted in the wrong place)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 3]}..."


def _reason(error: ErrorDetails) -> str:
    kind, ctx, got = error["type"], error.get("ctx") or {}, error.get("input")
    bounds = {
        "greater_than": (">", "gt"),
        "greater_than_equal": (">=", "ge"),
        "less_than": ("<", "lt"),
        "less_than_equal": ("<=", "le"),
    }
    if kind in bounds:
        op, name = bounds[kind]
        return f"must be {op} {_number(ctx[name])}, got {_number(got)}"
    if kind == "config":
        return str(ctx["reason"])
    if kind == "value_error":  # a validator's ValueError (parse_endpoint's): its words
        return str(ctx["error"])
    if kind == "missing":
        return "is required"
    if kind == "extra_forbidden":
        return "unknown key (check the spelling)"
    if kind == "finite_number":
        return f"must be finite, got {_shown(got)}"
    if kind.startswith("float"):
        return f"must be a number, got {_shown(got)}"
    if kind.startswith("int"):
        return f"must be a whole number, got {_shown(got)}"
    if kind.startswith("bool"):
        return f"must be true or false, got {_shown(got)}"
    if kind in ("string_type", "string_too_short"):
        return f"must be a non-empty string, got {_shown(got)}"
    if kind == "string_too_long":
        return f"must be at most {ctx['max_length']} characters, got {_shown(got)}"
    if kind == "literal_error":
        choices = str(ctx["expected"]).replace(" or ", ", ").replace("'", "")
        return f"must be one of {choices}; got {_shown(got)}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return f"must be a mapping, got {_shown(got)}"
    if kind in ("list_type", "tuple_type", "too_short"):
        return "must be a non-empty list"
    return str(error["msg"])  # pydantic's own words, for a kind no file here produces today


class _EditorSchema(GenerateJsonSchema):
    """A key that may be left out is not offered as null: null means absent (``Section``)."""

    def nullable_schema(self, schema: core_schema.NullableSchema) -> JsonSchemaValue:
        return self.generate_inner(schema["schema"])

    def default_schema(self, schema: core_schema.WithDefaultSchema) -> JsonSchemaValue:
        out = super().default_schema(schema)
        if out.get("default", 0) is None:
            del out["default"]
        return out


def json_schema(model: type[BaseModel], title: str, description: str) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of one file, for editors and for checking files."""
    body = model.model_json_schema(schema_generator=_EditorSchema)
    return {"$schema": JSON_SCHEMA_DIALECT, **body, "title": title, "description": description}
