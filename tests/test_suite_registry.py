"""New task kinds and scenarios come without editing the package."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from rc_testbed import suite
from rc_testbed.errors import TaskConfigError

USER_MODULE = '''
from dataclasses import dataclass
from rc_testbed.suite import TaskKind
from rc_testbed.suite.track_tasks import LaneKeep, LaneKeepConfig, build_lane_keep_scene


class ReverseLaneKeep(LaneKeep):
    """A user's task: lane keeping that also rewards slow driving (a new reward hook only)."""

    def domain_reward_terms(self, physics, states, agent, delta_m, contacts):
        terms = dict(super().domain_reward_terms(physics, states, agent, delta_m, contacts))
        terms["slow"] = -0.01 * abs(states[agent].speed_mps)
        return terms


KIND = TaskKind(LaneKeepConfig, ReverseLaneKeep, build_lane_keep_scene)
'''


@pytest.fixture
def user_tasks(tmp_path, monkeypatch):
    (tmp_path / "my_rc_tasks.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    scenarios = dict(suite.SCENARIOS)
    yield tmp_path
    suite.SCENARIOS.clear()
    suite.SCENARIOS.update(scenarios)
    suite.ALL_TASKS = tuple(scenarios)


def test_a_toml_entry_can_name_a_kind_in_a_users_module(user_tasks):
    path = user_tasks / "mine.toml"
    path.write_text(
        textwrap.dedent("""
        [slow_lap]
        kind = "my_rc_tasks:KIND"
        tags = ["lane_keep"]
        description = "lane keeping that penalises speed"
        kwargs = { lane = "outer" }
    """)
    )
    assert suite.add_scenarios(path) == [("mine", "slow_lap")]
    assert ("mine", "slow_lap") in suite.ALL_TASKS
    env = suite.load("mine", "slow_lap", task_kwargs={"random": 0})
    env.reset()
    env.step(np.array([0.0, 0.5]))
    # The base task still owns commands and stepping: the user's car drives through the interface.
    assert env.task.common.interface.name == "paper" and len(env.physics.interfaces) == 1
    assert set(env.task.reward_terms[0]) == {"progress", "off_lane", "contact", "off_track", "slow"}
    assert env.task.config.lane == "outer"


def test_unknown_and_unimportable_kinds_are_clear_errors(user_tasks):
    with pytest.raises(TaskConfigError, match="registered kinds are"):
        suite.add_scenario("mine", "x", "no_such_kind")
    with pytest.raises(TaskConfigError, match="cannot be imported"):
        suite.add_scenario("mine", "x", "no_such_module_here:KIND")
    with pytest.raises(TaskConfigError, match="not a rc_testbed.suite.TaskKind"):
        suite.add_scenario("mine", "x", "my_rc_tasks:ReverseLaneKeep")
