"""`rc-testbed demo`: the whole OP-CAS pipeline on built-in defaults, with a report.

1. collect a small dataset with the scripted expert (the paper's session mix),
2. train the 3D-CNN by behavioural cloning on it,
3. one DAgger round: the trained 3D-CNN drives the overtaking scenarios from its
   own fisheye while the expert labels every frame; the episodes are appended to
   the dataset and the 3D-CNN is fine-tuned on the aggregate,
4. evaluate the final 3D-CNN closed loop at 25 Hz from its own fisheye on Case A
   (straight), Case B (corner) and a lane-keeping lap, beside the behavioural-cloning
   network it started from and the scripted expert (the upper bound),
5. write report.md with Table I / Table II style tables, plots and a video.

Every step writes into its own sub-folder, so an interrupted demo resumes where
it stopped when run again (collection and DAgger per episode, training per epoch,
evaluations are skipped when their results exist).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rc_testbed.atomic import write_json_atomic, write_text_atomic
from rc_testbed.backends import Backend, session
from rc_testbed.collect.dagger import DaggerConfig, dagger_round
from rc_testbed.collect.episode import CollectConfig
from rc_testbed.collect.runner import collect, composition
from rc_testbed.config import to_dict
from rc_testbed.data import open_dataset
from rc_testbed.data.writer import config_differences
from rc_testbed.deploy.evaluate import EvalConfig, evaluate, markdown_table
from rc_testbed.errors import ConfigError
from rc_testbed.paths import SHIPPED_POLICY
from rc_testbed.policy.config import TrainConfig
from rc_testbed.policy.train import train

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class DemoDagger:
    """The demo's DAgger rounds: the learner drives, the expert labels, then fine-tuning on the aggregate."""

    rounds: int = 1  # 0: behavioural cloning only
    episodes: int = 40
    episode_seconds: float = 8.0  # the approach, the pass, a few seconds of laps
    beta: float = 0.3
    # Two, not three: under the vehicle interface a fresh run with three took 15.8 min (DAgger step 355 s).
    epochs: int = 2  # fine-tuning epochs on the aggregate, per round
    lr: float = 5e-4


@dataclass(frozen=True)
class DemoEvaluation:
    """The demo's closed-loop table: every policy it made, the expert, the shipped network, same seeds."""

    trials: int = 10
    tasks: tuple[str, ...] = ("overtake_straight", "overtake_corner", "lane_keep")
    # Also evaluate the shipped 3D-CNN (assets/policies), made by this pipeline with five
    # DAgger rounds (tools/train_shipped_policy.sh), on the same seeds.
    include_shipped: bool = True


@dataclass(frozen=True)
class DemoConfig:
    """Sized to finish well inside 15 minutes on a 2-core CPU machine (about 25 min of driving).

    Four behavioural-cloning epochs, not more: with six, a fresh run on a busy
    shared machine took 16.9 min, and a weaker first network is no loss to the
    DAgger round that follows (it drives itself into more states to label).
    """

    episodes: int = 80  # collected episodes
    episode_seconds: float = 20.0
    workers: int = 2  # processes for collection, DAgger and evaluation
    epochs: int = 4  # behavioural-cloning epochs
    dagger: DemoDagger = DemoDagger()
    evaluation: DemoEvaluation = DemoEvaluation()
    seed: int = 0
    device: str = "auto"

    def to_dict(self) -> dict:
        return to_dict(self)


def run_demo(out_dir, config: DemoConfig = DemoConfig(), log=logger.info, backend: Backend | None = None) -> Path:
    """Run (or resume) the whole pipeline in `out_dir`; returns the report's path.

    `backend`: where collection, DAgger and evaluation jobs run (default
    `config.workers` local processes); one Ray connection serves every stage.
    """
    backend = backend or Backend(workers=config.workers)
    with session(backend):
        return _run_demo(Path(out_dir), config, log, backend)


def _run_demo(out: Path, config: DemoConfig, log, backend: Backend) -> Path:

    out.mkdir(parents=True, exist_ok=True)
    _check_resume(out / "demo_config.json", config)
    write_json_atomic(out / "demo_config.json", config.to_dict())
    timings = {}

    start = time.perf_counter()
    log(
        f"[1/5] collecting {config.episodes} episodes x {config.episode_seconds:.0f} s on {backend.kind} with {backend.workers} workers"
    )
    collect_config = demo_collect_config(config)
    collect(out / "dataset", collect_config, progress=True, backend=backend)
    timings["collect_s"] = time.perf_counter() - start

    start = time.perf_counter()
    log(f"[2/5] training the 3D-CNN for {config.epochs} epochs")
    run = out / "cnn3d"
    train_config = replace(TrainConfig(), epochs=config.epochs, seed=config.seed)
    metrics = {
        "cnn3d": train(
            train_config, out / "dataset", run, device=config.device, resume=(run / "checkpoint.pt").exists()
        )
    }
    timings["train_s"] = time.perf_counter() - start

    start = time.perf_counter()
    policies = {"cnn3d": run}
    for r in range(1, config.dagger.rounds + 1):
        log(
            f"[3/5] DAgger round {r}: {config.dagger.episodes} episodes driven by {run / 'best.pt'}, "
            f"then {config.dagger.epochs} fine-tuning epochs"
        )
        dagger = DaggerConfig(
            learner=str(run / "best.pt"),
            round=r,
            episodes=config.dagger.episodes,
            beta=config.dagger.beta,
            episode_seconds=config.dagger.episode_seconds,
        )
        dagger_round(out / "dataset", dagger, progress=True, backend=backend)
        tuned = out / f"cnn3d_dagger{r}"
        tune_config = replace(
            train_config, epochs=config.dagger.epochs, lr=config.dagger.lr, init_from=str(run / "best.pt")
        )
        metrics[tuned.name] = train(
            tune_config, out / "dataset", tuned, device=config.device, resume=(tuned / "checkpoint.pt").exists()
        )
        run = policies[f"cnn3d_dagger{r}"] = tuned
    timings["dagger_s"] = time.perf_counter() - start
    shares = composition(open_dataset(out / "dataset", load_images=False))

    start = time.perf_counter()
    evaluations = {}
    final = run.name
    if config.evaluation.include_shipped and SHIPPED_POLICY.is_file():
        policies["shipped"] = SHIPPED_POLICY
    for task in config.evaluation.tasks:
        for name, policy in [*policies.items(), ("expert", "expert")]:
            folder = out / f"eval_{task}_{name}"
            log(f"[4/5] evaluating {name} on {task}: {config.evaluation.trials} trials")
            eval_config = demo_eval_config(config, task, video=name == final)
            stored = _finished_evaluation(folder, eval_config)
            if stored is not None:
                evaluations[(task, name)] = stored
                continue
            evaluations[(task, name)] = evaluate(str(policy), eval_config, folder, progress=True, backend=backend)
    timings["evaluate_s"] = time.perf_counter() - start

    report = out / "report.md"
    write_text_atomic(report, _report(config, shares, metrics, evaluations, timings))
    return report


def _check_resume(path: Path, config: DemoConfig) -> None:
    """A demo folder resumes only with the settings that made it; the error names the keys that differ."""
    if not path.exists():
        return
    try:
        stored = json.loads(path.read_text())
    except ValueError:
        return  # unreadable: written atomically, so only a hand edit; the run writes it again
    asked = to_dict(config)
    changed = config_differences(stored, asked)
    if changed:
        listing = "; ".join(f"{key}: {_at(stored, key)!r} there, {_at(asked, key)!r} asked" for key in changed)
        raise ConfigError(
            f"{path.parent} holds a demo made with other settings ({listing}); "
            "resume it with those, or give another --out"
        )


def _at(table: dict[str, Any], dotted: str) -> Any:
    value: Any = table
    for part in dotted.split("."):
        value = value.get(part) if isinstance(value, dict) else None
    return value


def _finished_evaluation(folder: Path, eval_config) -> dict | None:
    """The stored results of an evaluation made with `eval_config`, else None (it runs again)."""
    path = folder / "results.json"
    if not path.exists():
        return None
    stored = json.loads(path.read_text())
    return stored if stored.get("config") == to_dict(eval_config) else None


def demo_collect_config(config: DemoConfig):
    """The demo's collection: the library's defaults (the paper car's interface, randomisation on)."""

    return CollectConfig(episodes=config.episodes, episode_seconds=config.episode_seconds, seed=config.seed)


def demo_eval_config(config: DemoConfig, task: str, video: bool = False):
    """One of the demo's evaluations: the library's defaults (the paper car's interface)."""

    return EvalConfig(
        task=task,
        trials=config.evaluation.trials,
        seed=config.seed,
        video_trial=0 if video else None,
        device="cpu",
        workers=config.workers,
    )


def _table1_row(name: str, metrics: dict) -> str:
    def pct(m):
        return f"{100 * m['r2_steering']:.0f} % | {100 * m['r2_throttle']:.0f} %"

    parts = metrics.get("held_out_by_source")
    if not parts:
        return f"| {name} | {pct(metrics)} | 98 % / 92 % |"
    rows = [f"| {name}, {source} episodes | {pct(m)} | 98 % / 92 % |" for source, m in parts.items()]
    return "\n".join(rows)


def _report(config, shares, metrics, evaluations, timings) -> str:

    total = sum(timings.values())
    lines = [
        "# rc_testbed demo report",
        "",
        f"Made by `rc-testbed demo` with {json.dumps(config.to_dict())}.",
        f"Wall time: collect {timings['collect_s']:.0f} s, train {timings['train_s']:.0f} s, "
        f"DAgger {timings['dagger_s']:.0f} s, evaluate {timings['evaluate_s']:.0f} s, total {total / 60:.1f} min.",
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
        *[_table1_row(name, m) for name, m in metrics.items()],
        "",
        "cnn3d: behavioural cloning on the expert's data; cnn3d_daggerN: fine-tuned after DAgger round N, scored "
        "on held-out collected episodes (the same ones as cnn3d) and held-out DAgger episodes. In the closed-loop "
        "table, `shipped` is the 3D-CNN in assets/policies (this pipeline with DART noise and five DAgger rounds, "
        "tools/train_shipped_policy.sh), on the same seeds.",
        "",
        *[f"![loss {name}]({name}/loss.png)" for name in metrics],
        "",
        "## Closed loop at 25 Hz (Table II form, held-out seeds)",
        "",
        "Every car drives through the paper car's vehicle interface (the default of every task, collection and "
        "evaluation: about 38 ms from the frame to the wheels, a 50 Hz PWM train, a slew-limited servo, a hobby "
        "ESC; `assets/rc_car/README.md`), and the dataset was recorded with domain randomisation on. For delays "
        "0-100 ms, each randomisation group and a moving car: `rc-testbed evaluate --protocol robustness --quick "
        "--policy POLICY --out ROB`.",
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
        lines += [
            f"Control rate {timing['control_rate_sim_hz']:.1f} Hz (sim), real-time factor "
            f"{timing['real_time_factor']:.2f}, policy latency p50 {timing['policy_latency_ms']['p50']:.1f} ms.",
            "",
        ]
    return "\n".join(lines)
