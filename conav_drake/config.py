"""Typed configs: dataclasses loaded from YAML with field-by-field validation.

Every config in conav-drake is a (nested) dataclass. `from_dict` builds one from plain data
(e.g. parsed YAML) and rejects unknown fields, wrong types and values outside a `Literal`'s
choices with a `ConfigError` that names the offending field by its dotted path, so a typo in a
YAML file is a one-line message rather than a traceback from deep inside.

Range checks that a type cannot express live in each dataclass's `__post_init__`, using
`check_range` / `check_positive`, which raise the same `ConfigError`.

This module never imports pydrake: the fast world, perception and policy code use it too. The
Drake diagram config embeds Drake's own configs and is loaded with `yaml_load_typed` instead.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A config field is missing, unknown, of the wrong type or out of range."""


def check_range(name: str, value: float, low: float | None = None, high: float | None = None) -> None:
    """Raises ConfigError unless low <= value <= high (either bound may be None)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{name}: must be finite, got {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        lo = "-inf" if low is None else repr(low)
        hi = "inf" if high is None else repr(high)
        raise ConfigError(f"{name}: must be in [{lo}, {hi}], got {value!r}")


def error_summary(error: BaseException) -> str:
    """`Type: first sentence` of an exception from a library, for a one-line ConfigError
    (torch.load's messages run on with advice that does not apply here, e.g. to load with
    weights_only=False)."""
    lines = str(error).strip().splitlines()
    first = lines[0].strip().split(". ")[0] if lines else ""
    return f"{type(error).__name__}: {first}".rstrip(": ")


def check_seed(name: str, value) -> None:
    """Raises ConfigError unless value is a seed numpy's generators take: an integer >= 0."""
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise ConfigError(f"{name}: must be an integer >= 0, got {value!r}")


def check_positive(name: str, value: float) -> None:
    """Raises ConfigError unless value > 0 and finite."""
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{name}: must be > 0, got {value!r}")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, path: str) -> Any:
    """Converts `value` to type `tp`, or raises ConfigError naming `path`."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        return from_dict(tp, value, _path=path)
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            # YAML 1.1 reads unquoted off/on/yes/no as booleans.
            hint = " (YAML reads an unquoted off, on, yes or no as a boolean: quote it)" if isinstance(value, bool) else ""
            raise ConfigError(f"{path}: must be one of {list(choices)}, got {value!r}{hint}")
        return value
    if origin in (typing.Union, types.UnionType):
        options = get_args(tp)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _convert(option, value, path)
            except ConfigError as error:
                errors.append(str(error))
        raise ConfigError(f"{path}: {value!r} matches none of {[_type_name(o) for o in options]} ({'; '.join(errors)})")
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: must be a list, got {value!r}")
        args = get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{path}: must have {len(args)} entries, got {len(value)}")
            return tuple(_convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        item_type = args[0] if args else Any
        items = [_convert(item_type, v, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: must be a mapping, got {value!r}")
        key_type, value_type = get_args(tp) or (Any, Any)
        return {_convert(key_type, k, f"{path}.{k}"): _convert(value_type, v, f"{path}.{k}") for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: must be a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: must be a string, got {value!r}")
        return value
    if isinstance(tp, type) and isinstance(value, tp):
        return value
    raise ConfigError(f"{path}: unsupported value {value!r} for type {_type_name(tp)}")


def from_dict(cls: type[T], data: Any, *, _path: str = "") -> T:
    """Builds dataclass `cls` from a mapping, validating every field (see module docstring)."""
    where = _path or cls.__name__
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: must be a mapping of fields, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {unknown}; allowed fields are {sorted(fields)}")
    hints = get_type_hints(cls)
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(hints[name], value, f"{_path}.{name}" if _path else name)
    missing = [
        name
        for name, f in fields.items()
        if name not in kwargs and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ConfigError(f"{where}: missing required field(s) {missing}")
    try:
        return cls(**kwargs)
    except ConfigError as error:
        # Prefix range errors from __post_init__ with where they sit in the nesting.
        if _path and not str(error).startswith(f"{_path}."):  # "stop_distance_m" is not yet under "stop"
            raise ConfigError(f"{_path}.{error}") from None
        raise


def to_dict(config: Any) -> dict:
    """The plain-data (YAML-ready) form of a config dataclass; tuples become lists."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        return value

    return plain(config)


def yaml_problem(error: yaml.YAMLError) -> str:
    """A YAML syntax error in one line: where it is and what (PyYAML's own text runs over several,
    quoting the file)."""
    mark = getattr(error, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    what = getattr(error, "problem", None) or str(error).splitlines()[0]  # e.g. a ReaderError has no mark
    return f"not valid YAML{where}: {what}"


def load_yaml(cls: type[T], path: str | Path) -> T:
    """Loads dataclass `cls` from a YAML file; errors name the file and the field."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: {yaml_problem(error)}") from None
    if data is None:  # as the diagram's loader: an empty file is more likely a mistake than a wish for defaults
        raise ConfigError(f"{path}: is empty: give at least one {cls.__name__} field, or leave the file out")
    try:
        return from_dict(cls, data)
    except ConfigError as error:
        raise ConfigError(f"{path}: {error}") from None


def dump_yaml(config: Any, path: str | Path) -> None:
    """Writes a config dataclass as YAML that `load_yaml` reads back to an equal config."""
    Path(path).write_text(yaml.safe_dump(to_dict(config), sort_keys=False))


def first_difference(saved, given, path: str = ""):
    """(dotted path, saved value, given value) of the first leaf where two settings trees differ, or None.

    A setting the saved run did not record is not compared: the state predates the setting, which
    then did not exist, so the run had what is now its default."""
    if isinstance(saved, dict) and isinstance(given, dict):
        for key in sorted(saved, key=str):
            found = first_difference(saved.get(key), given.get(key), f"{path}.{key}" if path else str(key))
            if found:
                return found
        return None
    if isinstance(saved, (list, tuple)) and isinstance(given, (list, tuple)) and len(saved) == len(given):
        for index, (a, b) in enumerate(zip(saved, given)):
            found = first_difference(a, b, f"{path}[{index}]")
            if found:
                return found
        return None
    return None if saved == given else (path, saved, given)
