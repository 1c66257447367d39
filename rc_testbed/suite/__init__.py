"""The rc_testbed task suite, in the manner of dm_control's.

    from rc_testbed import suite
    env = suite.load("track", "overtake_straight", task_kwargs={"random": 0, "pixels": True})
    timestep = env.reset()

Scenarios are data: `tasks/*.toml` names each task, its kind (which config,
task class and scene: `registry.TaskKind`), its tags and its default keywords.
`task_kwargs` override those defaults; `random` seeds the episode sequence as in
dm_control. New scenarios and kinds come without editing the package:
`add_scenarios("my_tasks.toml")`, `add_scenario(...)`, `register_kind(...)`, or a
kind named as `"my_module:MY_KIND"` in the scenario.

Task keywords are the fields of the kind's config dataclass (for example
`OvertakeConfig`), plus the fields of `CommonConfig` (agents, pixels,
image_size, fov_deg, render_quality, time_limit_s, reward, randomization,
interface, latency_s) given flat. `track` may be a dict of `TrackConfig` fields
(the rectangle), a shipped layout's name ("oval", "s_bend", "hairpin";
assets/tracks/), a path to a layout file, or {"layout": name or path, ...field
overrides} (world/track.py `make_track`);
`randomization=True` turns on domain randomisation with default ranges, a group
name or a list of groups turns on those groups (`suite.randomization.GROUPS`), a
dict sets ranges. `interface` names the vehicle-interface profile of every car
("paper", the default, or "ideal"; see world/interface.py) and `latency_s` sets its
mean camera-to-wheel delay.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import cast

import rc_testbed  # noqa: F401  (selects the EGL back end before dm_control loads)
from rc_testbed import paths
from rc_testbed.errors import TaskConfigError
from rc_testbed.suite import arena, race, track_tasks
from rc_testbed.suite.base import CONTROL_TIMESTEP_S, CommonConfig, RCEnvironment
from rc_testbed.suite.physics import RCPhysics
from rc_testbed.suite.randomization import GROUPS, RandomizationConfig
from rc_testbed.suite.registry import KINDS, TaskKind, register_kind, resolve_kind
from rc_testbed.suite.rewards import RewardConfig
from rc_testbed.world.track import make_track

for _name, _kind in (
    ("lane_keep", track_tasks.LANE_KEEP),
    ("overtake", track_tasks.OVERTAKE),
    ("obstacle_avoid", arena.OBSTACLE_AVOID),
    ("race", race.RACE),
):
    register_kind(_name, _kind)

SCENARIOS: OrderedDict = OrderedDict()
ALL_TASKS: tuple = ()
TAGS: tuple = ()


def add_scenario(
    domain: str, task: str, kind: str, description: str = "", tags=(), kwargs: dict | None = None, where: str = ""
) -> None:
    """Register one scenario (what a table of `tasks/<domain>.toml` does); `kind` may be 'module:ATTRIBUTE'."""
    global ALL_TASKS, TAGS
    resolve_kind(kind, where or f"{domain}/{task}")
    SCENARIOS[(domain, task)] = {
        "kind": kind,
        "description": description,
        "tags": list(tags),
        "kwargs": dict(kwargs or {}),
    }
    ALL_TASKS = tuple(SCENARIOS)
    TAGS = tuple(sorted({tag for entry in SCENARIOS.values() for tag in entry["tags"]}))


def add_scenarios(path) -> list[tuple[str, str]]:
    """Register every table of a scenario file (`tasks/*.toml` format; the file's stem is the domain)."""
    path = Path(path)
    with open(path, "rb") as handle:
        tables = tomllib.load(handle)
    added = []
    for task, entry in tables.items():
        add_scenario(
            path.stem,
            task,
            entry["kind"],
            entry.get("description", ""),
            entry.get("tags", []),
            entry.get("kwargs", {}),
            where=f"{path.name}: task {task!r}",
        )
        added.append((path.stem, task))
    return added


for _path in sorted(paths.TASKS_DIR.glob("*.toml")):
    add_scenarios(_path)


def tasks_with_tag(tag: str) -> tuple[tuple[str, str], ...]:
    """(domain, task) pairs carrying `tag` (see TAGS)."""
    if tag not in TAGS:
        raise ValueError(f"unknown tag {tag!r}; tags are {list(TAGS)}")
    return tuple(key for key, entry in SCENARIOS.items() if tag in entry.get("tags", []))


def describe(domain_name: str, task_name: str) -> str:
    return SCENARIOS[_check_name(domain_name, task_name)]["description"]


def _check_name(domain_name: str, task_name: str) -> tuple[str, str]:
    domains = sorted({d for d, _ in ALL_TASKS})
    if domain_name not in domains:
        raise ValueError(f"unknown domain {domain_name!r}; domains are {domains}")
    if (domain_name, task_name) not in SCENARIOS:
        valid = [t for d, t in ALL_TASKS if d == domain_name]
        raise ValueError(f"unknown task {task_name!r} in domain {domain_name!r}; valid tasks are {valid}")
    return domain_name, task_name


def make_config(domain_name: str, task_name: str, task_kwargs: dict | None = None):
    """The task's frozen config: scenario defaults, then `task_kwargs` (without `random`)."""
    entry = SCENARIOS[_check_name(domain_name, task_name)]
    config_cls = resolve_kind(entry["kind"]).config_cls
    kwargs = {**entry.get("kwargs", {}), **dict(task_kwargs or {})}
    kwargs.pop("random", None)
    return build_config(config_cls, kwargs, f"{domain_name}/{task_name}")


def build_config(config_cls, kwargs: dict, where: str):
    """A config instance from flat keywords, with errors that list the valid ones."""
    kwargs = dict(kwargs)
    common_fields = {f.name for f in dataclasses.fields(CommonConfig)}
    own_fields = {f.name for f in dataclasses.fields(config_cls)} - {"common"}
    unknown = sorted(set(kwargs) - common_fields - own_fields)
    if unknown:
        raise TaskConfigError(
            f"{where}: unknown task keyword(s) {unknown}; valid: {sorted(own_fields | common_fields)}"
        )
    # Every task config's `common` field has a default_factory (dataclasses types it as maybe MISSING).
    common_field = next(f for f in dataclasses.fields(config_cls) if f.name == "common")
    default_common = cast(Callable[[], CommonConfig], common_field.default_factory)()
    common_kwargs = {k: kwargs.pop(k) for k in list(kwargs) if k in common_fields}
    try:
        if "randomization" in common_kwargs:
            common_kwargs["randomization"] = _randomization(common_kwargs["randomization"])
        if isinstance(common_kwargs.get("reward"), dict):
            common_kwargs["reward"] = RewardConfig(**common_kwargs["reward"])
        if "track" in kwargs:
            kwargs["track"] = make_track(kwargs["track"])
        return config_cls(**kwargs, common=dataclasses.replace(default_common, **common_kwargs))
    except TaskConfigError as err:
        raise TaskConfigError(f"{where}: {err}") from None
    except (TypeError, ValueError) as err:
        # A wrong value (a bad lane, profile or range): one line naming the task.
        raise TaskConfigError(f"{where}: {err}") from err


def _randomization(value):
    if value is None or value is False:
        return None
    if value is True:
        return RandomizationConfig()
    if isinstance(value, (str, list, tuple)):
        return RandomizationConfig.for_groups(value)
    if isinstance(value, dict):
        known = {f.name for f in dataclasses.fields(RandomizationConfig)}
        unknown = sorted(set(value) - known)
        if unknown:
            raise TaskConfigError(f"unknown randomization range(s) {unknown}; valid: {sorted(known)}")
        return RandomizationConfig(**value)
    if isinstance(value, RandomizationConfig):
        return value
    raise TaskConfigError(
        f"randomization must be true/false, a group name {list(GROUPS)}, a list of groups, a dict of "
        f"ranges or a RandomizationConfig, got {value!r}"
    )


def load(domain_name: str, task_name: str, task_kwargs: dict | None = None, environment_kwargs: dict | None = None):
    """A `dm_control.rl.control.Environment` for one task (see module docstring)."""
    config = make_config(domain_name, task_name, task_kwargs)
    random = (task_kwargs or {}).get("random")
    kind = resolve_kind(SCENARIOS[(domain_name, task_name)]["kind"])
    physics = RCPhysics.from_scene(kind.build_scene(config), config.track)
    task = kind.task_cls(config, random=random)
    env_kwargs = dict(environment_kwargs or {})
    env_kwargs.setdefault("time_limit", config.common.time_limit_s)
    if "n_sub_steps" not in env_kwargs:
        env_kwargs.setdefault("control_timestep", CONTROL_TIMESTEP_S)
    if env_kwargs["time_limit"] != config.common.time_limit_s:
        # One time limit: the task reports time_up at the same moment the environment stops.
        task.common = dataclasses.replace(task.common, time_limit_s=env_kwargs["time_limit"])
    return RCEnvironment(physics, task, **env_kwargs)


__all__ = [
    "ALL_TASKS",
    "KINDS",
    "TAGS",
    "TaskKind",
    "add_scenario",
    "add_scenarios",
    "describe",
    "load",
    "make_config",
    "register_kind",
    "tasks_with_tag",
]
