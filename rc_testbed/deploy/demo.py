"""`rc-testbed demo`: the whole OP-CAS pipeline on built-in defaults, with a report.

1. collect a small dataset with the scripted expert (the paper's session mix),
2. train the 3D-CNN by behavioural cloning on it,
3. evaluate it closed loop at 25 Hz from its own fisheye on Case A (straight) and
   Case B (corner), beside the scripted expert (the upper bound),
4. write report.md with Table I / Table II style tables, plots and a video.

Every step writes into its own sub-folder, so an interrupted demo resumes where
it stopped when run again (collection resumes per episode, training per epoch,
evaluations are skipped when their results exist).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path


@dataclass(frozen=True)
class DemoConfig:
    """Sized to finish in about 15 minutes on a 2-core CPU machine (about 25 min of driving)."""

    episodes: int = 80
    episode_seconds: float = 20.0
    workers: int = 2
    epochs: int = 8
    trials: int = 10
    tasks: tuple[str, ...] = ("overtake_straight", "overtake_corner", "lane_keep")
    seed: int = 0
    device: str = "auto"

    def to_dict(self) -> dict:
        return asdict(self)


def run_demo(out_dir, config: DemoConfig = DemoConfig(), log=print) -> Path:
    from rc_testbed.collect.episode import CollectConfig
    from rc_testbed.collect.runner import collect, composition
    from rc_testbed.data import open_dataset
    from rc_testbed.deploy.evaluate import EvalConfig, evaluate
    from rc_testbed.policy.config import TrainConfig
    from rc_testbed.policy.train import train

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "demo_config.json").write_text(json.dumps(config.to_dict(), indent=2))
    timings = {}

    start = time.perf_counter()
    log(f"[1/3] collecting {config.episodes} episodes x {config.episode_seconds:.0f} s with {config.workers} workers")
    collect_config = CollectConfig(episodes=config.episodes, episode_seconds=config.episode_seconds, seed=config.seed)
    collect(out / "dataset", collect_config, workers=config.workers, progress=True)
    shares = composition(open_dataset(out / "dataset", load_images=False))
    timings["collect_s"] = time.perf_counter() - start

    start = time.perf_counter()
    log(f"[2/3] training the 3D-CNN for {config.epochs} epochs")
    run = out / "cnn3d"
    train_config = replace(TrainConfig(), epochs=config.epochs, seed=config.seed)
    resume = (run / "checkpoint.pt").exists()
    metrics = train(train_config, out / "dataset", run, device=config.device, resume=resume)
    timings["train_s"] = time.perf_counter() - start

    start = time.perf_counter()
    evaluations = {}
    for task in config.tasks:
        for policy in (str(run / "best.pt"), "expert"):
            name = "cnn3d" if policy != "expert" else "expert"
            folder = out / f"eval_{task}_{name}"
            log(f"[3/3] evaluating {name} on {task}: {config.trials} trials")
            if (folder / "results.json").exists():
                evaluations[(task, name)] = json.loads((folder / "results.json").read_text())
                continue
            eval_config = EvalConfig(task=task, trials=config.trials, seed=config.seed,
                                     video_trial=0 if name == "cnn3d" else None,
                                     device="cpu")
            evaluations[(task, name)] = evaluate(policy, eval_config, folder, progress=True)
    timings["evaluate_s"] = time.perf_counter() - start

    report = out / "report.md"
    report.write_text(_report(config, shares, metrics, evaluations, timings))
    return report


def _report(config, shares, metrics, evaluations, timings) -> str:
    from rc_testbed.deploy.evaluate import markdown_table

    total = sum(timings.values())
    lines = [
        "# rc_testbed demo report",
        "",
        f"Made by `rc-testbed demo` with {json.dumps(config.to_dict())}.",
        f"Wall time: collect {timings['collect_s']:.0f} s, train {timings['train_s']:.0f} s, "
        f"evaluate {timings['evaluate_s']:.0f} s, total {total / 60:.1f} min.",
        "",
        "## Dataset",
        "",
        "Recorded (gated) frames by session kind: "
        + ", ".join(f"{k} {v:.0%}" for k, v in shares.items())
        + " (paper: overtakes 50 %, recovery 25 %, laps 25 %). Details: `rc-testbed summary dataset`.",
        "",
        "## Behavioural cloning (Table I form, held-out episodes)",
        "",
        "| model | R2 steering | R2 throttle | paper |",
        "|---|---|---|---|",
        f"| 3D-CNN (this run) | {100 * metrics['r2_steering']:.0f} % | {100 * metrics['r2_throttle']:.0f} % | 98 % / 92 % |",
        "",
        "![loss](cnn3d/loss.png)",
        "",
        "## Closed loop at 25 Hz (Table II form, held-out seeds)",
        "",
        markdown_table(list(evaluations.values())),
    ]
    for (task, name), result in evaluations.items():
        folder = f"eval_{task}_{name}"
        lines += [f"### {name} on {task}", "", f"![trajectories]({folder}/trajectories.png)", ""]
        video = next((r.get("video") for r in result["per_trial"] if r.get("video")), None)
        if video:
            lines += [f"Video of trial 0 (fisheye | chase): [{folder}/{video}]({folder}/{video})", ""]
        timing = result["timing"]
        lines += [f"Control rate {timing['control_rate_sim_hz']:.1f} Hz (sim), real-time factor "
                  f"{timing['real_time_factor']:.2f}, policy latency p50 {timing['policy_latency_ms']['p50']:.1f} ms.", ""]
    return "\n".join(lines)
