"""The README's main command on a tiny configuration: every stage runs, the report has every row, it resumes."""

import json

import pytest

from rc_testbed.data.episodes import dagger_episode_index
from rc_testbed.deploy.evaluate import EvalConfig, evaluate
from rc_testbed.paths import SHIPPED_POLICY
from rc_testbed.pipeline.demo import DemoConfig, DemoDagger, DemoEvaluation, run_demo
from rc_testbed.policy.checkpoint import load_checkpoint
from rc_testbed.policy.config import PolicyConfig, TrainConfig

TINY = DemoConfig(
    episodes=3,
    episode_seconds=2.0,
    workers=1,
    epochs=1,
    dagger=DemoDagger(rounds=1, episodes=2, episode_seconds=2.0, epochs=1),
    evaluation=DemoEvaluation(trials=1, tasks=("overtake_straight",)),
)


@pytest.mark.render
@pytest.mark.slow
def test_demo_collects_trains_runs_dagger_evaluates_and_resumes(tmp_path):
    report = run_demo(tmp_path, TINY, log=lambda *a: None)
    text = report.read_text()
    for row in (
        "| cnn3d |",
        "| cnn3d_dagger1, collected episodes |",
        "| cnn3d_dagger1, dagger_round_1 episodes |",
        "cnn3d:cnn3d/best.pt",
        "cnn3d:cnn3d_dagger1/best.pt",
        "cnn3d:policies/cnn3d_dagger.pt",
        "| overtake_straight | expert |",
    ):
        assert row in text, row
    assert json.loads((tmp_path / "demo_config.json").read_text()) == json.loads(json.dumps(TINY.to_dict()))
    episodes = sorted(p.name for p in (tmp_path / "dataset" / "episodes").glob("*.h5"))
    round_1 = [f"episode_{dagger_episode_index(1, k):06d}.h5" for k in range(2)]
    assert episodes[-2:] == round_1 and len(episodes) == 5
    tuned = json.loads((tmp_path / "cnn3d_dagger1" / "config.json").read_text())["train"]
    assert tuned["init_from"] == str(tmp_path / "cnn3d" / "best.pt")
    assert list((tmp_path / "eval_overtake_straight_cnn3d_dagger1").glob("*.mp4"))  # the final policy's video

    # Run again: every stage finds its results and the tables are the same.
    before = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("results.json")}
    again = run_demo(tmp_path, TINY, log=lambda *a: None).read_text()
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("results.json")} == before
    table = lambda t: t[t.index("## Closed loop") :]  # noqa: E731
    assert table(again) == table(text)


def test_shipped_policy_is_a_default_3d_cnn_made_by_this_projects_training():
    ckpt = load_checkpoint(SHIPPED_POLICY)  # weights_only=True
    assert PolicyConfig.from_dict(ckpt["config"]) == PolicyConfig()  # the default preset the demo trains
    made = TrainConfig.from_dict({**ckpt["train_config"], "policy": ckpt["train_config"]["policy"]})
    assert made.init_from is not None and made.init_from.endswith("dagger4/best.pt")  # the fifth round


@pytest.mark.render
@pytest.mark.slow
@pytest.mark.parametrize("task", ["overtake_straight", "overtake_corner"])
def test_shipped_policy_still_overtakes_from_its_own_fisheye(task, tmp_path):
    """Guards the rendering and physics the shipped network was trained on (a sky change once cost it trials)."""
    results = evaluate(str(SHIPPED_POLICY), EvalConfig(task=task, trials=2, video_trial=None), tmp_path, progress=False)
    assert results["successful_overtakes"] == 2 and results["collisions"] == 0


def test_a_demo_folder_made_with_other_settings_is_refused_naming_the_keys(tmp_path):
    import dataclasses

    from rc_testbed.errors import ConfigError

    made = dataclasses.replace(TINY, evaluation=dataclasses.replace(TINY.evaluation, trials=7))
    (tmp_path / "demo_config.json").write_text(json.dumps(made.to_dict()))
    with pytest.raises(ConfigError, match=r"other settings \(evaluation.trials: 7 there, 1 asked\)"):
        run_demo(tmp_path, TINY)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo_config.json"]  # nothing started
