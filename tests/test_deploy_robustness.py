"""Robustness protocol: Wilson intervals, the cell matrix, the table, and resume refusal (no simulation)."""

import dataclasses
import json

import pytest

from rc_testbed.deploy import robustness
from rc_testbed.deploy.evaluate import EvalConfig
from rc_testbed.deploy.robustness import (
    CASES,
    Cell,
    RobustnessConfig,
    markdown,
    policy_label,
    robustness_matrix,
    run_robustness,
    summarise,
)
from rc_testbed.deploy.stats import format_rate, wilson_interval


@pytest.mark.parametrize(
    "k, n, low, high",
    [
        # Hand-computed: centre (p + z^2/2n) / (1 + z^2/n), half-width z sqrt(p(1-p)/n + z^2/4n^2) / (1 + z^2/n).
        (19, 20, 0.76387, 0.99112),
        (16, 20, 0.58398, 0.91934),
        (0, 10, 0.0, 0.27753),
        (10, 10, 0.72247, 1.0),
        (5, 10, 0.23659, 0.76341),
    ],
)
def test_wilson_interval_matches_hand_computed_references(k, n, low, high):
    assert wilson_interval(k, n) == pytest.approx((low, high), abs=1e-5)


def test_wilson_interval_is_exact_at_the_ends_and_uninformative_without_trials():
    assert wilson_interval(0, 7)[0] == 0.0 and wilson_interval(7, 7)[1] == 1.0
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_format_rate_writes_the_count_and_whole_percent_interval():
    assert format_rate(19, 20) == "19/20 (76-99 %)"
    assert format_rate(0, 10) == "0/10 (0-28 %)"


@pytest.mark.parametrize("quick", [False, True])
def test_every_case_has_ideal_paper_and_delay_cells_with_unique_names(quick):
    cells = robustness_matrix(quick)
    names = [c.name for c in cells]
    assert len(names) == len(set(names))
    for case in CASES:
        variants = {c.variant for c in cells if c.task == case}
        assert {"ideal", "paper", "delay_0ms", "delay_100ms", "random_all"} <= variants
    assert all(c.name.startswith(c.task + "/") for c in cells)
    assert next(c for c in cells if c.variant == "ideal").interface == "ideal"
    assert next(c for c in cells if c.name == "overtake_straight/delay_0ms").latency_ms == 0.0


def test_full_matrix_has_every_delay_and_group_and_both_moving_cases():
    cells = {c.name: c for c in robustness_matrix()}
    assert len(cells) == 41
    for d in (0, 20, 40, 60, 80, 100):
        assert cells[f"lane_keep/delay_{d}ms"].latency_ms == d
    assert cells["overtake_corner/random_camera"].kwargs() == {"randomization": "camera"}
    assert cells["overtake_corner_moving/random_all"].kwargs() == {"randomization": True}
    assert cells["overtake_straight_moving/random_all"].interface == "paper"


def test_quick_matrix_is_a_smaller_run_of_the_same_kinds_of_cell():
    full, quick = robustness_matrix(), robustness_matrix(quick=True)
    assert len(quick) == 19 < len(full)
    full_variants, full_tasks = {c.variant for c in full}, {c.task for c in full}
    assert all(c.variant in full_variants or c.variant == "delay_50ms" for c in quick)
    assert {c.task for c in quick} <= full_tasks
    assert "overtake_straight_moving/random_all" in {c.name for c in quick}
    hash(quick[0])  # cells are hashable (task_kwargs is a tuple)


def test_config_rejects_zero_trials_or_workers():
    with pytest.raises(ValueError, match="trials"):
        RobustnessConfig(trials=0)
    with pytest.raises(ValueError, match="workers"):
        RobustnessConfig(workers=0)


def test_policy_labels_are_folder_safe_and_never_the_experts():
    assert policy_label("expert") == "expert"
    assert policy_label("runs/cnn3d/best.pt") == "cnn3d_best"
    assert policy_label("runs/my run") == "my_run"
    assert policy_label("runs/expert") == "policy_expert"


def _results(successes, trials=20, collisions=0, off_track=0):
    return {"successes": successes, "trials": trials, "collisions": collisions, "off_track": off_track}


def test_summarise_and_markdown_put_policy_expert_and_paper_side_by_side():
    a = Cell("overtake_straight/paper", "overtake_straight")
    b = Cell("lane_keep/delay_40ms", "lane_keep", latency_ms=40.0)
    rows = summarise(
        {
            ("cnn3d_best", a): _results(18, collisions=2),
            ("cnn3d_best", b): _results(20),
            ("expert", a): _results(20),
            ("expert", b): _results(19, off_track=1),
        }
    )
    assert rows[0]["wilson_low"] == pytest.approx(wilson_interval(18, 20)[0])
    assert rows[1]["latency_ms"] == 40.0 and rows[1]["variant"] == "delay_40ms"
    text = markdown(rows, "made by a test")
    assert text.startswith("made by a test\n")
    table = [line for line in text.splitlines() if line.startswith("| ")]
    assert "cnn3d_best success" in table[0] and "expert off track" in table[0]
    straight = next(line for line in table if line.startswith("| overtake_straight/paper"))
    assert "18/20 (" in straight and "| 2 |" in straight and straight.endswith("19/20 (76-99 %) |")
    lane = next(line for line in table if line.startswith("| lane_keep/delay_40ms"))
    assert lane.endswith("| 1 | - |")  # expert off track 1, no paper figure for lane keeping


@pytest.fixture
def fake_evaluate(monkeypatch):
    """Replace evaluate_many() by one that writes a results.json per run with its config; records the runs."""
    if "interface" not in EvalConfig.__dataclass_fields__:
        # Until EvalConfig gains the interface fields, stand in a subclass that has them.
        future = dataclasses.make_dataclass(
            "EvalConfig",
            [
                ("interface", str, "paper"),
                ("latency_ms", float | None, None),
                ("task_kwargs", dict, dataclasses.field(default_factory=dict)),
            ],
            bases=(EvalConfig,),
            frozen=True,
        )
        monkeypatch.setattr(robustness, "EvalConfig", future)
    calls = []

    def evaluate_many(runs, progress=True, backend=None, on_finished=None, desc=""):
        finished = []
        for i, run in enumerate(runs):
            spec, config = run.policy_spec, run.config
            calls.append((spec, config))
            successes = config.trials if spec == "expert" else config.trials // 2
            results = {**_results(successes, config.trials), "config": config.to_dict()}
            run.out_dir.mkdir(parents=True, exist_ok=True)
            (run.out_dir / "results.json").write_text(json.dumps(results))
            finished.append(results)
            if on_finished is not None:
                on_finished(i, results)
        return finished

    monkeypatch.setattr(robustness, "evaluate_many", evaluate_many)
    return calls


def test_a_quick_run_writes_every_cell_the_table_and_the_figure(tmp_path, fake_evaluate):
    config = RobustnessConfig(trials=4, quick=True)
    report = run_robustness("runs/cnn3d/best.pt", config, tmp_path, progress=False)
    assert len(fake_evaluate) == 2 * 19 and len(report["rows"]) == 2 * 19
    spec, first = fake_evaluate[0]
    assert (first.task, first.interface, first.video_trial, first.trials) == ("overtake_straight", "ideal", None, 4)
    delay = next(c for s, c in fake_evaluate if c.latency_ms == 50.0 and c.task == "lane_keep")
    assert delay.interface == "paper" and delay.task_kwargs == {}
    assert (tmp_path / "cnn3d_best" / "overtake_straight__delay_50ms" / "results.json").exists()
    assert (tmp_path / "expert" / "lane_keep__random_all" / "results.json").exists()
    assert json.loads((tmp_path / "robustness.json").read_text())["rows"][0]["successes"] == 2
    assert "| overtake_corner/paper |" in (tmp_path / "robustness.md").read_text()
    assert (tmp_path / "robustness.png").stat().st_size > 1000


def test_a_rerun_resumes_and_only_workers_may_change(tmp_path, fake_evaluate):
    config = RobustnessConfig(trials=3, quick=True, include_expert=False)
    run_robustness("expert", config, tmp_path, progress=False)
    assert len(fake_evaluate) == 19
    run_robustness("expert", dataclasses.replace(config, workers=2), tmp_path, progress=False)
    assert len(fake_evaluate) == 19  # every cell read back, none rerun
    (tmp_path / "expert" / "lane_keep__ideal" / "results.json").unlink()
    run_robustness("expert", config, tmp_path, progress=False)
    assert [c.task for _, c in fake_evaluate[19:]] == ["lane_keep"]


def test_resuming_with_other_settings_is_refused_naming_the_keys(tmp_path, fake_evaluate):
    config = RobustnessConfig(trials=3, quick=True, include_expert=False)
    run_robustness("expert", config, tmp_path, progress=False)
    with pytest.raises(ValueError, match="seed, trials"):
        run_robustness("expert", dataclasses.replace(config, trials=5, seed=1), tmp_path, progress=False)
    # A cell folder made with another evaluation config is refused too, before anything runs.
    (tmp_path / "robustness_config.json").unlink()
    cell = tmp_path / "expert" / "overtake_corner__delay_100ms" / "results.json"
    stored = json.loads(cell.read_text())
    stored["config"]["latency_ms"] = 90.0
    cell.write_text(json.dumps(stored))
    with pytest.raises(ValueError, match="latency_ms"):
        run_robustness("expert", config, tmp_path, progress=False)
    assert len(fake_evaluate) == 19
