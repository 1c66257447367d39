"""One way to turn a config into JSON and back, and to read a config file.

Every config in the project is a frozen dataclass saved beside the artefact it made
(dataset.json, a run's config.json, results.json, demo_config.json). `to_dict` and
`from_dict` are the shared (de)serialisation: they recurse into nested dataclasses
and convert from the type hints (a JSON list becomes the tuple a field declares, an
int becomes the float it declares), so no config patches its lists by hand, and an
unknown key is one error that lists the valid ones. `read_config_file` reads the
JSON or TOML file every command accepts as `--config FILE`.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from rc_testbed.errors import ConfigError

T = TypeVar("T")


def to_dict(config: Any) -> Any:
    """A JSON-ready copy: dataclasses become dicts (recursively), tuples become lists."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return {field.name: to_dict(getattr(config, field.name)) for field in dataclasses.fields(config)}
    if isinstance(config, dict):
        return {key: to_dict(value) for key, value in config.items()}
    if isinstance(config, list | tuple):
        return [to_dict(value) for value in config]
    return config


def from_dict(cls: type[T], data: dict[str, Any], where: str = "") -> T:
    """Build `cls` from `to_dict`'s output (or a config file's table), converting by the type hints.

    Missing keys take the dataclass defaults; unknown keys raise ConfigError naming
    the valid ones.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{where or cls.__name__}: expected a table of settings, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {field.name: field for field in dataclasses.fields(cls) if field.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where or cls.__name__}: unknown setting(s) {unknown}; valid ones are {sorted(fields)}")
    values = {name: _convert(hints[name], value, f"{where or cls.__name__}.{name}") for name, value in data.items()}
    try:
        return cls(**values)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{where or cls.__name__}: {err}") from None


def _convert(hint: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    if value is None:
        return None
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return value if isinstance(value, hint) else from_dict(hint, value, where)
    if origin in (typing.Union, types.UnionType):
        options = [option for option in typing.get_args(hint) if option is not type(None)]
        # A value that already is one of the plain types stays as it is (True for `bool | str | tuple`) ...
        if any(isinstance(option, type) and isinstance(value, option) for option in options):
            return value
        # ... else the first option that converts it wins (a JSON list for the tuple).
        for option in options:
            converted = _convert(option, value, where)
            if converted is not value or _matches(option, value):
                return converted
        return value
    if origin is tuple and isinstance(value, list | tuple):
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], item, where) for item in value)
        if args and len(args) == len(value):
            return tuple(_convert(arg, item, where) for arg, item in zip(args, value))
        return tuple(value)
    if origin is list and isinstance(value, list | tuple):
        (arg,) = typing.get_args(hint) or (Any,)
        return [_convert(arg, item, where) for item in value]
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _matches(hint: Any, value: Any) -> bool:
    origin = typing.get_origin(hint) or hint
    return isinstance(origin, type) and isinstance(value, origin)


def read_config_file(path: str | Path) -> dict[str, Any]:
    """The table of a `--config` file: JSON (`.json`) or TOML (anything else, usually `.toml`)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file {path} does not exist")
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(path.read_text())
        else:
            data = tomllib.loads(path.read_text())
    except (ValueError, tomllib.TOMLDecodeError) as err:
        kind = "JSON" if path.suffix.lower() == ".json" else "TOML"
        raise ConfigError(f"config file {path} is not valid {kind}: {err}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a table of settings, not {type(data).__name__}")
    return data
