"""Task kinds: which config, which task class and which scene one kind of task uses.

A scenario in `tasks/*.toml` names its kind. The built-in kinds are registered by
`rc_testbed.suite`; a user adds one without editing the package, either by calling
`register_kind("my_kind", TaskKind(...))` before loading, or by naming an importable
object in the scenario itself (`kind = "my_package.my_module:MY_KIND"`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from rc_testbed.errors import TaskConfigError


@dataclass(frozen=True)
class TaskKind:
    """config_cls: a frozen dataclass with a `common` field; task_cls: an RCTask subclass taking
    (config, random); build_scene: config -> mujoco.MjModel."""

    config_cls: type
    task_cls: type
    build_scene: Callable


KINDS: dict[str, TaskKind] = {}


def register_kind(name: str, kind: TaskKind) -> None:
    """Make `name` usable as a scenario's kind (a second registration of a name must be the same kind)."""
    if not isinstance(kind, TaskKind):
        raise TypeError(f"register_kind({name!r}, ...) needs a TaskKind, got {type(kind).__name__}")
    if name in KINDS and KINDS[name] != kind:
        raise ValueError(f"task kind {name!r} is already registered with another definition")
    KINDS[name] = kind


def resolve_kind(name: str, where: str = "") -> TaskKind:
    """A registered kind, or `module:attribute` imported (the attribute must be a TaskKind)."""
    if name in KINDS:
        return KINDS[name]
    prefix = f"{where}: " if where else ""
    if ":" not in name:
        raise TaskConfigError(
            f"{prefix}unknown task kind {name!r}; registered kinds are {sorted(KINDS)}, "
            f"or name one as 'module:ATTRIBUTE'"
        )
    module_name, _, attribute = name.partition(":")
    try:
        kind = getattr(importlib.import_module(module_name), attribute)
    except (ImportError, AttributeError) as err:
        raise TaskConfigError(f"{prefix}task kind {name!r} cannot be imported ({err})") from None
    if not isinstance(kind, TaskKind):
        raise TaskConfigError(f"{prefix}{name!r} is a {type(kind).__name__}, not a rc_testbed.suite.TaskKind")
    KINDS[name] = kind
    return kind
