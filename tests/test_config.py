"""One config mechanism: to_dict/from_dict by the type hints, and `--config FILE` on every command."""

from __future__ import annotations

import dataclasses
import json

import pytest

from rc_testbed.cli import build_parser, config_file, main
from rc_testbed.collect.dagger import DaggerConfig
from rc_testbed.collect.episode import CollectConfig
from rc_testbed.config import from_dict, read_config_file, to_dict
from rc_testbed.deploy.evaluate import EvalConfig
from rc_testbed.deploy.robustness import RobustnessConfig
from rc_testbed.dqn import DQNConfig
from rc_testbed.errors import ConfigError
from rc_testbed.pipeline.demo import DemoConfig, DemoDagger, DemoEvaluation
from rc_testbed.policy.config import PolicyConfig, TrainConfig, preset

CONFIGS = [
    CollectConfig(randomization=("camera", "appearance"), slower_speed_ratio=(0.6, 0.7), task_kwargs={"a": [1, 2]}),
    TrainConfig(policy=preset("lrcn", "default"), epochs=3),
    preset("cnn2d", "paper"),
    DQNConfig(hidden=(64, 32)),
    EvalConfig(task="lane_keep", latency_ms=60.0),
    RobustnessConfig(),
    DaggerConfig(learner="run/best.pt", round=2),
    DemoConfig(evaluation=DemoEvaluation(tasks=("lane_keep",)), dagger=DemoDagger(rounds=2)),
]


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: type(c).__name__)
def test_every_config_survives_json_and_back_unchanged(config):
    stored = json.loads(json.dumps(to_dict(config)))  # lists where the config had tuples
    assert from_dict(type(config), stored) == config


def test_from_dict_converts_by_the_hints_and_names_the_valid_keys():
    train = from_dict(TrainConfig, {"policy": {"arch": "cnn3d", "widths": [8, 8, 8, 8, 8]}, "lr": 1})
    assert isinstance(train.policy, PolicyConfig) and train.policy.widths == (8, 8, 8, 8, 8)
    assert isinstance(train.lr, float) and train.lr == 1.0
    with pytest.raises(ConfigError, match=r"unknown setting\(s\) \['epoch'\]; valid ones are .*'epochs'"):
        from_dict(TrainConfig, {"epoch": 3})
    with pytest.raises(ConfigError, match="TrainConfig.policy: unknown setting"):
        from_dict(TrainConfig, {"policy": {"arch": "cnn3d", "depth": 3}})


def test_every_leaf_command_takes_a_config_file():
    parser = build_parser()
    leaves = list(config_file._leaf_parsers(parser))
    assert len(leaves) >= 12
    for leaf in leaves:
        assert "--config" in leaf._option_string_actions, leaf.prog


def _args(argv):
    args = build_parser().parse_args(argv)
    return config_file.apply(args, argv)


def test_precedence_is_defaults_then_the_file_then_the_flags(tmp_path):
    toml = tmp_path / "collect.toml"
    toml.write_text('episodes = 3\nepisode-seconds = 1.5\nplan = "laps"\nno_randomize = true\n')
    args = _args(["collect", "--out", "DS", "--config", str(toml), "--episodes", "5"])
    assert (args.episodes, args.episode_seconds, args.plan, args.no_randomize) == (5, 1.5, "laps", True)
    assert args.seed == 0  # neither in the file nor on the line: the default
    # A flag typed with its default value still wins over the file.
    assert _args(["collect", "--out", "DS", "--config", str(toml), "--plan", "paper"]).plan == "paper"
    as_json = tmp_path / "train.json"
    as_json.write_text(json.dumps({"epochs": 2, "lr": 0.01, "arch": "lrcn"}))
    args = _args(["train", "--data", "D", "--out", "R", "--arch", "cnn2d", "--config", str(as_json)])
    assert (args.epochs, args.lr, args.arch) == (2, 0.01, "cnn2d")
    nested = tmp_path / "dqn.toml"
    nested.write_text("frames = 500\nhidden = [32, 16]\n")
    args = _args(["dqn", "train", "--out", "Q", "--config", str(nested)])
    assert (args.frames, args.hidden) == (500, [32, 16])


def test_a_bad_config_file_is_one_line_naming_the_fix(tmp_path, capsys):
    def refused(path, *needles):
        assert main(["collect", "--out", str(tmp_path / "ds"), "--config", str(path)]) == 2
        line = capsys.readouterr().err.strip()
        assert line.startswith("rc-testbed collect: error: ") and "\n" not in line
        for needle in needles:
            assert needle in line, line

    refused(tmp_path / "missing.toml", "does not exist")
    (tmp_path / "typo.toml").write_text("episode_second = 3\n")
    refused(tmp_path / "typo.toml", "unknown setting(s) ['episode_second']", "episode-seconds")
    (tmp_path / "broken.toml").write_text("episodes = \n")
    refused(tmp_path / "broken.toml", "not valid TOML")
    (tmp_path / "choice.toml").write_text('plan = "nope"\n')
    refused(tmp_path / "choice.toml", "plan", "not one of")
    (tmp_path / "switch.toml").write_text('no-randomize = "yes"\n')
    refused(tmp_path / "switch.toml", "switch")
    (tmp_path / "range.toml").write_text("episodes = 0\n")
    refused(tmp_path / "range.toml", "--episodes")  # the command's own validation sees the file's values
    assert not (tmp_path / "ds").exists()


def test_read_config_file_reads_json_and_toml(tmp_path):
    (tmp_path / "a.json").write_text('{"x": [1, 2]}')
    (tmp_path / "b.toml").write_text("x = [1, 2]\n")
    assert read_config_file(tmp_path / "a.json") == read_config_file(tmp_path / "b.toml") == {"x": [1, 2]}
    (tmp_path / "c.json").write_text("[1, 2]")
    with pytest.raises(ConfigError, match="table"):
        read_config_file(tmp_path / "c.json")


def test_the_collect_flags_defaults_are_collectconfigs():
    # The command line writes no default twice: each flag that sets a CollectConfig field defaults to it.
    args = build_parser().parse_args(["collect", "--out", "DS"])
    defaults = CollectConfig()
    pairs = {
        "episodes": "episodes",
        "episode_seconds": "episode_seconds",
        "seed": "seed",
        "plan": "plan",
        "image_size": "image_size",
        "demo_noise": "demo_noise_std",
    }
    for dest, field in pairs.items():
        assert getattr(args, dest) == getattr(defaults, field), dest
    assert args.profile == defaults.interface and (not args.no_randomize) == defaults.randomization
    assert {f.name for f in dataclasses.fields(CollectConfig)} >= set(pairs.values())


def test_quiet_and_verbose_set_one_logging_level_for_every_command(tmp_path, capsys):
    import logging

    from rc_testbed.data.synthetic import make_synthetic_dataset

    data = make_synthetic_dataset(tmp_path / "ds", episodes=3, frames=20, image_size=16, seed=3)
    base = ["train", "--data", str(data), "--arch", "cnn2d", "--device", "cpu", "--epochs", "1", "--no-augment"]
    assert main([*base, "--out", str(tmp_path / "a")]) == 0
    assert "cnn2d epoch 1/1: train" in capsys.readouterr().err  # INFO by default
    assert main([*base, "--out", str(tmp_path / "b"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "epoch 1/1" not in err and "it/s" not in err  # neither the message nor the progress bar
    assert logging.getLogger("rc_testbed").level == logging.WARNING
    assert main(["tasks", "--verbose"]) == 0
    assert logging.getLogger("rc_testbed").level == logging.DEBUG
    with pytest.raises(SystemExit):
        main(["tasks", "-q", "-v"])  # argparse refuses both at once


@pytest.mark.parametrize(
    ("argv", "config", "pairs"),
    [
        (
            ["train", "--data", "D", "--arch", "cnn3d", "--out", "R"],
            TrainConfig(),
            {"epochs": "epochs", "seed": "seed", "batch_size": "batch_size", "label_lead_frames": "label_lead_frames"},
        ),
        (
            ["evaluate", "--policy", "expert", "--out", "E"],
            EvalConfig(task="overtake_straight"),
            {
                "task": "task",
                "seed": "seed",
                "trial_seconds": "trial_seconds",
                "workers": "workers",
                "device": "device",
                "profile": "interface",
            },
        ),
        (
            ["dagger", "--data", "D", "--policy", "P", "--round", "1"],
            DaggerConfig(learner="P"),
            {
                "episodes": "episodes",
                "beta": "beta",
                "plan": "plan",
                "episode_seconds": "episode_seconds",
                "profile": "interface",
                "latency_ms": "latency_ms",
            },
        ),
        (
            ["dqn", "train", "--out", "Q"],
            DQNConfig(),
            {"frames": "frames", "seed": "seed", "envs": "n_envs"},
        ),
    ],
    ids=["train", "evaluate", "dagger", "dqn-train"],
)
def test_each_commands_flag_defaults_are_its_configs(argv, config, pairs):
    args = build_parser().parse_args(argv)
    for dest, field in pairs.items():
        assert getattr(args, dest) == getattr(config, field), (argv[0], dest)
    assert args.trials is None if argv[0] == "evaluate" else True  # None: the config's 20 (10 for --quick)
    if argv[0] == "dqn":
        assert tuple(args.hidden) == config.hidden


def test_the_demos_flag_defaults_are_democonfigs():
    args = build_parser().parse_args(["demo"])
    d = DemoConfig()
    assert (args.episodes, args.episode_seconds, args.workers, args.epochs, args.seed, args.device) == (
        d.episodes,
        d.episode_seconds,
        d.workers,
        d.epochs,
        d.seed,
        d.device,
    )
    assert (args.dagger_rounds, args.dagger_episodes, args.dagger_epochs, args.trials) == (
        d.dagger.rounds,
        d.dagger.episodes,
        d.dagger.epochs,
        d.evaluation.trials,
    )
