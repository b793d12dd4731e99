"""Small validated configs with a YAML/JSON round trip (STYLE.md point 7).

A stage's config is a frozen dataclass that inherits :class:`Config`. Validation lives in
``__post_init__`` and raises :class:`~synmandex.errors.ConfigError`; building a solver from a
config never mutates it. ``to_dict``/``from_dict`` round-trip through plain Python types, and
``from_dict`` rejects unknown keys and values of the wrong type, naming the field::

    @dataclasses.dataclass(frozen=True)
    class EnergyConfig(Config):
        w_collision: float = 100.0
        method: Literal["adam", "lbfgs"] = "adam"

        def __post_init__(self) -> None:
            require_positive("w_collision", self.w_collision)

    cfg = EnergyConfig.from_yaml(EnergyConfig(w_collision=3.0).to_yaml())
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin

import yaml

from synmandex.errors import ConfigError

C = TypeVar("C", bound="Config")


class Config:
    """Mixin for frozen dataclass configs: dict, YAML and JSON round trips with type checks."""

    def to_dict(self) -> dict[str, Any]:
        """Return the config as nested plain Python values (dicts, lists, scalars)."""
        plain = _to_plain(self)
        if not isinstance(plain, dict):
            raise TypeError(f"{type(self).__name__} must be a dataclass to use Config")
        return plain

    @classmethod
    def from_dict(cls: type[C], data: typing.Mapping[str, Any]) -> C:
        """Build the config from a mapping, checking keys and value types.

        Raises:
            ConfigError: for unknown keys, missing required keys or values of the wrong type.
        """
        return typing.cast(C, _from_plain(cls, data, cls.__name__))

    def to_json(self) -> str:
        """Serialise to a JSON string (sorted keys, stable)."""
        return json.dumps(self.to_dict(), sort_keys=True, indent=2)

    @classmethod
    def from_json(cls: type[C], text: str) -> C:
        """Parse a JSON string produced by :meth:`to_json`."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{cls.__name__}: invalid JSON: {exc}") from exc
        return cls.from_dict(_expect_mapping(data, cls.__name__))

    def to_yaml(self) -> str:
        """Serialise to a YAML string."""
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    @classmethod
    def from_yaml(cls: type[C], text: str) -> C:
        """Parse a YAML string produced by :meth:`to_yaml` (or written by hand)."""
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{cls.__name__}: invalid YAML: {exc}") from exc
        return cls.from_dict(_expect_mapping(data if data is not None else {}, cls.__name__))

    def save(self, path: str | Path) -> None:
        """Write to ``path``; the suffix (.json, .yaml/.yml) picks the format."""
        p = Path(path)
        text = self.to_json() if p.suffix == ".json" else self.to_yaml()
        p.write_text(text)

    @classmethod
    def load(cls: type[C], path: str | Path) -> C:
        """Read a config written by :meth:`save` (or by hand: YAML, or JSON for a .json suffix).

        Raises:
            ConfigError: a missing file, a directory, an unreadable or non-UTF-8 (binary)
                file, invalid YAML/JSON, or invalid values.
        """
        p = Path(path)
        if p.is_dir():
            raise ConfigError(f"{cls.__name__}: {p} is a directory, not a config file")
        if not p.is_file():
            raise ConfigError(f"{cls.__name__}: config file not found: {p}")
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(
                f"{cls.__name__}: {p} is not a UTF-8 text file ({exc.reason} at byte {exc.start})"
            ) from None
        except OSError as exc:
            raise ConfigError(f"{cls.__name__}: cannot read {p}: {exc.strerror or exc}") from None
        return cls.from_json(text) if p.suffix == ".json" else cls.from_yaml(text)


def require_positive(name: str, value: float) -> None:
    """Raise :class:`ConfigError` unless ``value`` is a finite number > 0."""
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a finite number > 0, got {name}={value!r}")


def require_non_negative(name: str, value: float) -> None:
    """Raise :class:`ConfigError` unless ``value`` is a finite number >= 0."""
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
        raise ConfigError(f"{name} must be a finite number >= 0, got {name}={value!r}")


def require_in_range(name: str, value: float, low: float, high: float) -> None:
    """Raise :class:`ConfigError` unless ``low <= value <= high``."""
    if not (isinstance(value, int | float) and math.isfinite(value) and low <= value <= high):
        raise ConfigError(f"{name} must lie in [{low}, {high}], got {name}={value!r}")


def _to_plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple | list):
        return [_to_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _to_plain(v) for k, v in value.items()}
    if isinstance(value, Path):
        return str(value)
    return value


def _expect_mapping(data: Any, where: str) -> typing.Mapping[str, Any]:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of field names to values, got {type(data).__name__}")
    return data


def _from_plain(cls: type[Any], data: Any, where: str) -> Any:
    data = _expect_mapping(data, where)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; valid keys: {sorted(fields)}")
    kwargs: dict[str, Any] = {}
    for name, field in fields.items():
        if name not in data:
            if field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{where}: missing required key {name!r}")
            continue
        kwargs[name] = _coerce(hints[name], data[name], f"{where}.{name}")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def _coerce(tp: Any, value: Any, where: str) -> Any:  # noqa: C901 - one branch per type kind
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(f"{where}: expected one of {list(choices)}, got {value!r}")
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(arg, value, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(f"{where}: {value!r} matches none of {args}: {'; '.join(errors)}")
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _from_plain(tp, value, where)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if origin is list:
        (arg,) = get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__}")
        return [_coerce(arg, v, f"{where}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        k_tp, v_tp = get_args(tp)
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {type(value).__name__}")
        return {_coerce(k_tp, k, where): _coerce(v_tp, v, f"{where}[{k!r}]") for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if tp is Path:
        if not isinstance(value, str | Path):
            raise ConfigError(f"{where}: expected a path string, got {value!r}")
        return Path(value)
    raise ConfigError(f"{where}: unsupported field type {tp!r}")
