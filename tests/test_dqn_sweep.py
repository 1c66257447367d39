"""The multi-seed sweep on a tiny run: output files, resume without retraining, checkpoint choice, bad inputs."""

from __future__ import annotations

import dataclasses
import json

import pytest

from rc_testbed.cli import main
from rc_testbed.dqn import DQNConfig
from rc_testbed.dqn import sweep as sweep_module
from rc_testbed.dqn.sweep import SweepConfig, SweepMismatch, run_sweep

TASK = {"n_obstacles": 0, "other_car": False}


def tiny_sweep(**overrides) -> SweepConfig:
    dqn = DQNConfig(
        frames=200,
        observe_frames=50,
        n_envs=2,
        demo_frames=100,  # the rule's demonstrations, as by default, on a tiny scale
        pretrain_updates=5,
        hidden=(8,),
        eval_every=100,
        eval_episodes=2,
        eval_time_limit_s=1.0,
        checkpoint_every=100,
        loss_window=20,
        task_kwargs=TASK,
    )
    settings = {
        "seeds": 2,
        "workers": 1,
        "episodes": 3,
        "validation_episodes": 2,
        "time_limit_s": 1.0,
        "bootstrap_reps": 50,
        "dqn": dqn,
    }
    return SweepConfig(**{**settings, **overrides})


def test_sweep_writes_every_seed_run_and_the_scored_results(tmp_path):
    results = run_sweep(tiny_sweep(), tmp_path, log=lambda line: None)
    for name in ("sweep.json", "results.json", "results.md", "curve.json", "curve.png"):
        assert (tmp_path / name).exists(), name
    for seed in (0, 1):
        run = tmp_path / f"seed_{seed}"
        for name in ("config.json", "summary.json", "final.pt", "eval_episodes.csv", "heldout.json"):
            assert (run / name).exists(), (seed, name)
        assert json.loads((run / "config.json").read_text())["seed"] == seed
    assert set(results) >= {"dqn", "rule", "random", "dqn_vs_rule", "settings"}
    assert results["dqn"]["distance_m"]["runs"] == 2 and results["dqn"]["distance_m"]["episodes"] == 3
    assert results["rule"]["distance_m"]["runs"] == 1
    assert results["settings"]["checkpoint"] == "final.pt"
    assert results["settings"]["heldout_seeds"] == [20_000, 20_002]
    curve = json.loads((tmp_path / "curve.json").read_text())
    assert [p["frame"] for p in curve["points"]] == [100, 200]
    assert "IQM distance" in (tmp_path / "results.md").read_text()


def test_a_finished_seed_is_neither_trained_nor_scored_again(tmp_path, monkeypatch):
    run_sweep(tiny_sweep(seeds=1), tmp_path, log=lambda line: None)
    calls = []
    monkeypatch.setattr(sweep_module, "train", lambda *a, **k: calls.append(a))
    monkeypatch.setattr(sweep_module, "choose_checkpoint", lambda *a: pytest.fail("rescored a scored seed"))
    first = json.loads((tmp_path / "results.json").read_text())
    again = run_sweep(tiny_sweep(seeds=1), tmp_path, log=lambda line: None)
    assert calls == []
    assert again["dqn"]["episodes"] == first["dqn"]["episodes"]


def test_a_ctrl_c_in_one_seeds_training_stops_the_sweep_unscored(tmp_path, monkeypatch):
    trained = []

    def interrupted_training(config, run_dir, log=print):
        trained.append(config.seed)
        return {"interrupted": True}  # what train() returns after it caught a Ctrl-C

    monkeypatch.setattr(sweep_module, "train", interrupted_training)
    monkeypatch.setattr(sweep_module, "choose_checkpoint", lambda *a: pytest.fail("scored a half-trained seed"))
    with pytest.raises(KeyboardInterrupt):
        run_sweep(tiny_sweep(seeds=3), tmp_path, log=lambda line: None)
    assert trained == [0], "the seeds after the interrupted one were trained"
    assert not (tmp_path / "results.json").exists()


def test_an_unfinished_seed_is_trained_afresh(tmp_path):
    run = tmp_path / "seed_0"
    run.mkdir()
    (run / "config.json").write_text("{}")
    (run / "loss.csv").write_text("half a run\n")
    run_sweep(tiny_sweep(seeds=1), tmp_path, log=lambda line: None)
    assert json.loads((run / "summary.json").read_text())["frames"] == 200
    assert (run / "loss.csv").read_text().startswith("frame,")


def test_best_checkpoint_is_chosen_on_validation_episodes_and_stated(tmp_path):
    final = run_sweep(tiny_sweep(seeds=1), tmp_path, log=lambda line: None)
    results = run_sweep(tiny_sweep(seeds=1, checkpoint="best"), tmp_path, log=lambda line: None)
    # Both tables are kept; results.json is the latest.
    assert json.loads((tmp_path / "results_final.json").read_text())["settings"] == final["settings"]
    assert json.loads((tmp_path / "results.json").read_text())["settings"] == results["settings"]
    assert (tmp_path / "results_best.md").read_text() == (tmp_path / "results.md").read_text()
    record = json.loads((tmp_path / "seed_0" / "heldout.json").read_text())
    means = record["chosen"]["validation_mean_m"]
    assert set(means) == {"ckpt_000100.pt", "ckpt_000200.pt", "final.pt"}
    assert record["checkpoint"] == max(means, key=lambda k: means[k])
    assert "validation seeds 30000..30001" in results["settings"]["checkpoint"]


def test_a_sweep_folder_of_other_settings_is_refused(tmp_path):
    run_sweep(tiny_sweep(seeds=1), tmp_path, log=lambda line: None)
    other = tiny_sweep(seeds=1, dqn=DQNConfig(**{**tiny_sweep().dqn.to_dict(), "lr": 1e-2}))
    with pytest.raises(SweepMismatch, match="other training settings"):
        run_sweep(other, tmp_path, log=lambda line: None)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"checkpoint": "last"}, "checkpoint must be one of"),
        ({"seeds": 0}, ">= 1"),
        ({"validation_seed": 20_001}, "overlap the held-out seeds"),
    ],
)
def test_bad_sweep_settings_are_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        tiny_sweep(**overrides)


def _refused(capsys, argv, *needles):
    assert main(argv) == 2, argv
    err = capsys.readouterr().err
    assert err.startswith("rc-testbed dqn: error:") and len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, (needle, err)


def test_sweep_command_refuses_bad_inputs_in_one_line(tmp_path, capsys):
    out = str(tmp_path / "sweep")
    _refused(capsys, ["dqn", "sweep", "--out", out, "--seeds", "0"], "--seeds")
    _refused(capsys, ["dqn", "sweep", "--out", out, "--workers", "0"], "--workers")
    _refused(capsys, ["dqn", "sweep", "--out", out, "--frames", "0"], "--frames")
    _refused(capsys, ["dqn", "sweep", "--out", out, "--episodes", "0"], "--episodes")
    _refused(capsys, ["dqn", "sweep", "--out", out, "--validation-seed", "20010"], "overlap")
    _refused(capsys, ["dqn", "sweep", "--out", out, "--set", "frames=10"], "--frames")
    _refused(capsys, ["dqn", "sweep", "--out", out, "--set", "bogus=1"], "no field 'bogus'")
    _refused(capsys, ["dqn", "sweep", "--out", out, "--set", "task_kwargs=5"], "JSON object")
    _refused(capsys, ["dqn", "train", "--out", out, "--set", "task_kwargs=[1]"], "JSON object")
    (tmp_path / "file").write_text("x")
    _refused(capsys, ["dqn", "sweep", "--out", str(tmp_path / "file")], "--out")


def test_compare_takes_several_checkpoints_and_reports_iqm(tmp_path, capsys):
    run_sweep(tiny_sweep(), tmp_path, log=lambda line: None)
    policies = [str(tmp_path / f"seed_{k}" / "final.pt") for k in (0, 1)]
    out_json, out_md = tmp_path / "c.json", tmp_path / "c.md"
    argv = ["dqn", "compare", "--policy", *policies, "--episodes", "2", "--time-limit", "1"]
    assert main([*argv, "--json", str(out_json), "--markdown", str(out_md)]) == 0
    results = json.loads(out_json.read_text())
    assert results["dqn"]["distance_m"]["runs"] == 2
    assert results["dqn"]["runs"] == policies
    assert "IQM distance" in out_md.read_text() and "IQM" in capsys.readouterr().out


def test_the_curve_matches_evaluations_that_land_past_their_frame(tmp_path):
    # Held actions: each step adds up to 2 copies x 3 frames, so evaluations run at 102, 204 or so.
    dqn = dataclasses.replace(tiny_sweep().dqn, action_repeat=3)
    run_sweep(tiny_sweep(dqn=dqn), tmp_path, log=lambda line: None)
    frames = [int(line.split(",")[0]) for line in (tmp_path / "seed_0" / "eval.csv").read_text().splitlines()[1:]]
    assert frames and all(f % 100 for f in frames)  # not on the multiples themselves
    curve = json.loads((tmp_path / "curve.json").read_text())
    assert [p["frame"] for p in curve["points"]] == [100, 200]


def _untrained_checkpoint(path, task_kwargs):
    from rc_testbed.dqn import DQNAgent

    DQNAgent(DQNConfig(hidden=(8,), task_kwargs=task_kwargs)).save(path, 0)
    return str(path)


def test_compare_drives_every_policy_in_the_arena_its_checkpoints_were_trained_in(tmp_path, capsys):
    from rc_testbed.dqn.baselines import rule_action
    from rc_testbed.dqn.report import score_runs

    beams = {"survival_bonus": 0.0, "rangefinder_beam_deg": 30.0}
    policy = _untrained_checkpoint(tmp_path / "beams.pt", beams)
    out = tmp_path / "c.json"
    argv = ["dqn", "compare", "--policy", policy, "--episodes", "2", "--time-limit", "2", "--json", str(out)]
    assert main(argv) == 0
    results = json.loads(out.read_text())
    assert results["settings"]["task_kwargs"] == beams and "rangefinder_beam_deg" in capsys.readouterr().out
    # The rule was scored on the same beams: what it drives there, not on the thin rays.
    on_beams = score_runs({"rule": [rule_action]}, range(20_000, 20_002), beams, 2.0)["rule"][0]
    assert results["rule"]["episodes"][0]["distance_m"] == on_beams["distance_m"]
    thin = score_runs({"rule": [rule_action]}, range(20_000, 20_002), {"survival_bonus": 0.0}, 2.0)["rule"][0]
    assert thin["distance_m"] != on_beams["distance_m"]  # so the check above tells the arenas apart
    # --arena drives them all somewhere else (a policy trained on thin rays, tried on beams, and back).
    assert main([*argv, "--arena", '{"rangefinder_beam_deg": 0.0}']) == 0
    assert json.loads(out.read_text())["settings"]["task_kwargs"] == {"rangefinder_beam_deg": 0.0}


def test_compare_refuses_checkpoints_of_different_arenas_and_bad_arena_json(tmp_path, capsys):
    thin = _untrained_checkpoint(tmp_path / "thin.pt", {"survival_bonus": 0.0})
    beams = _untrained_checkpoint(tmp_path / "beams.pt", {"survival_bonus": 0.0, "rangefinder_beam_deg": 30.0})
    _refused(capsys, ["dqn", "compare", "--policy", thin, beams, "--episodes", "1"], "different arenas")
    # Keywords scoring sets itself (time limit, crash rule) or that only weigh the reward do not count.
    other = _untrained_checkpoint(tmp_path / "other.pt", {"survival_bonus": 0.05, "time_limit_s": 20.0})
    assert main(["dqn", "compare", "--policy", thin, other, "--episodes", "1", "--time-limit", "1"]) == 0
    _refused(capsys, ["dqn", "compare", "--arena", "[1]", "--episodes", "1"], "--arena", "JSON object")
    _refused(capsys, ["dqn", "compare", "--arena", '{"bogus": 1}', "--episodes", "1"], "--arena")
    _refused(capsys, ["dqn", "play", "--policy", "rule", "--arena", '{"rangefinder_beam_deg": 120}'], "--arena")


def test_play_drives_in_the_arena_it_is_given(capsys):
    from rc_testbed.dqn.baselines import rule_action
    from rc_testbed.dqn.report import score_runs

    beams = {"rangefinder_beam_deg": 30.0}
    argv = ["dqn", "play", "--policy", "rule", "--episodes", "1", "--time-limit", "3", "--arena", json.dumps(beams)]
    assert main(argv) == 0
    printed = float(capsys.readouterr().out.split(":")[1].split("m")[0])
    expected = score_runs({"rule": [rule_action]}, [20_000], beams, 3.0)["rule"][0]["distance_m"][0]
    assert printed == pytest.approx(expected, abs=0.01)


def test_compare_and_play_drive_with_the_network_asked_for(tmp_path, capsys):
    import torch

    from rc_testbed.dqn import DQNAgent

    # A checkpoint whose online network always reverses and whose target network always goes
    # straight on: which one drove shows in the distance.
    agent = DQNAgent(DQNConfig(hidden=(8,), history=1, task_kwargs=TASK))
    with torch.no_grad():
        for net, action in ((agent.online, 3), (agent.target, 1)):
            last = net.net[-1]
            last.weight.zero_()
            last.bias.zero_()
            last.bias[action] = 1.0
    path = str(agent.save(tmp_path / "a.pt", frame=0))
    distances = {}
    for network in ("online", "target", None):
        out = tmp_path / f"{network}.json"
        argv = ["dqn", "compare", "--policy", path, "--episodes", "1", "--time-limit", "2", "--json", str(out)]
        assert main([*argv, *(["--network", network] if network else [])]) == 0
        distances[network] = json.loads(out.read_text())["dqn"]["distance_m"]["iqm"]
    assert distances["target"] > 2.0 > distances["online"]  # straight on drives ~4 m in 2 s
    assert distances[None] == distances["online"]  # the default: the config's, the latest weights
    capsys.readouterr()
    assert main(["dqn", "play", "--policy", path, "--episodes", "1", "--time-limit", "2"]) == 0
    assert main(["dqn", "play", "--policy", path, "--episodes", "1", "--time-limit", "2", "--network", "target"]) == 0
    online_line, target_line = capsys.readouterr().out.strip().splitlines()
    assert float(online_line.split()[2]) < 2.0 < float(target_line.split()[2])


def test_compare_and_sweep_score_the_same_100_held_out_episodes_by_default():
    # 20 episodes moved the rule's IQM by 10 m from one set to another (README): both commands
    # default to the sweep's 100, so their tables are of the same episodes.
    from rc_testbed.cli import build_parser

    parser = build_parser()
    compare = parser.parse_args(["dqn", "compare"])
    sweep = parser.parse_args(["dqn", "sweep", "--out", "x"])
    defaults = SweepConfig()
    assert defaults.episodes == 100
    assert (compare.episodes, compare.seed) == (sweep.episodes, sweep.seed) == (100, defaults.episode_seed)


def test_compare_scores_the_rule_at_other_decision_rates_beside_the_verdicts_rule(tmp_path, capsys):
    out = tmp_path / "c.json"
    argv = ["dqn", "compare", "--episodes", "3", "--time-limit", "6", "--rule-every", "1", "4", "--json", str(out)]
    assert main(argv) == 0
    results = json.loads(out.read_text())
    printed = capsys.readouterr().out
    assert "rule_every_4" in printed
    # Deciding every step is the rule itself, episode for episode; holding each action 4 steps drives otherwise.
    assert results["rule_every_1"]["episodes"] == results["rule"]["episodes"]
    assert results["rule_every_4"]["episodes"][0]["distance_m"] != results["rule"]["episodes"][0]["distance_m"]
    _refused(capsys, ["dqn", "compare", "--episodes", "1", "--rule-every", "0"], "--rule-every")
