"""`--config FILE` on every command: settings from a JSON or TOML file, below the flags.

Precedence: the command's defaults, then the file, then the flags given on the
command line, then `--task-kwargs` for task keywords (the commands apply those
last themselves). The file's keys are the command's own long options, with dashes
or underscores (`episode-seconds = 20` or `"episode_seconds": 20`), so the flags are
the one list of settings and no default is written twice; a key that is no option of
the command is one error listing the valid ones. The options come from the parser
itself, so a new flag is a valid key at once.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any, cast

from rc_testbed.config import read_config_file
from rc_testbed.errors import ArgumentError

NOT_IN_FILES = {"help", "config", "func", "command", "_parser", "verbose", "quiet"}


def add_to_every_command(parser: argparse.ArgumentParser) -> None:
    """Give each leaf sub-command `--config FILE` and remember its parser (for the keys)."""
    for sub in _leaf_parsers(parser):
        sub.add_argument(
            "--config",
            metavar="FILE",
            help="settings from a JSON or TOML file (keys: this command's long options); flags given here win",
        )
        sub.set_defaults(_parser=sub)


def _leaf_parsers(parser: argparse.ArgumentParser):
    children = [
        action
        for action in parser._actions
        if isinstance(action, argparse._SubParsersAction)  # noqa: SLF001
    ]
    if not children:
        yield parser
        return
    seen = set()
    for action in children:
        for sub in action.choices.values():
            if id(sub) not in seen:
                seen.add(id(sub))
                yield from _leaf_parsers(sub)


def apply(args: argparse.Namespace, argv: list[str]) -> argparse.Namespace:
    """Fill the settings the command line left at their defaults from `args.config`."""
    path = getattr(args, "config", None)
    if not path:
        return args
    parser: argparse.ArgumentParser = args._parser
    options = {action.dest: action for action in parser._actions if action.dest not in NOT_IN_FILES}
    table = read_config_file(path)
    explicit = _given_on_command_line(parser, argv)
    unknown = sorted(key for key in table if key.replace("-", "_") not in options)
    if unknown:
        valid = sorted(dest.replace("_", "-") for dest in options if options[dest].option_strings)
        raise ArgumentError(f"--config {path}: unknown setting(s) {unknown}; this command's settings are {valid}")
    for key, value in table.items():
        dest = key.replace("-", "_")
        if dest in explicit:
            continue
        setattr(args, dest, _checked(options[dest], value, path, key))
    return args


def _checked(action: argparse.Action, value: Any, path: str, key: str) -> Any:
    where = f"--config {path}: {key}"
    if isinstance(action, argparse._StoreTrueAction | argparse._StoreFalseAction):  # noqa: SLF001
        if not isinstance(value, bool):
            raise ArgumentError(f"{where} is a switch: give true or false, not {value!r}")
        return value if isinstance(action, argparse._StoreTrueAction) else not value  # noqa: SLF001
    if action.nargs in ("*", "+") or isinstance(action.nargs, int):
        items = value if isinstance(value, list) else [value]
        return [_typed(action, item, where) for item in items]
    return _typed(action, value, where)


def _typed(action: argparse.Action, value: Any, where: str) -> Any:
    if action.type is not None and not isinstance(value, bool):
        # The commands register no type names, so a set `type` is the converter itself.
        convert = cast(Callable[[Any], Any], action.type)
        try:
            value = convert(value) if isinstance(value, str) or action.type in (int, float) else value
        except (TypeError, ValueError):
            raise ArgumentError(
                f"{where}: {value!r} is not a valid {getattr(action.type, '__name__', 'value')}"
            ) from None
    if action.choices is not None and value not in action.choices:
        raise ArgumentError(f"{where}: {value!r} is not one of {sorted(action.choices)}")
    return value


def _given_on_command_line(parser: argparse.ArgumentParser, argv: list[str]) -> set[str]:
    """Dests the user typed: parse the command's own arguments again with every default suppressed."""
    saved = {}
    for action in parser._actions:
        saved[action] = action.default
        action.default = argparse.SUPPRESS
    try:
        names = _command_arguments(parser, argv)
        given, _ = parser.parse_known_args(names)
    finally:
        for action, default in saved.items():
            action.default = default
    return set(vars(given))


def _command_arguments(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    # argv holds the sub-command names first (`dqn train ...`); the leaf parser's prog ends with them.
    words = parser.prog.split()[1:]
    return argv[len(words) :] if argv[: len(words)] == words else argv
