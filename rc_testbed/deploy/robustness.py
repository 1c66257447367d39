"""Robustness protocol: one policy (and the expert) over a matrix of vehicle interfaces, delays and randomisation.

Each cell of the matrix is one evaluation (default 20 trials; all remaining cells' trials
run as one set of jobs, `deploy.evaluate.evaluate_many`) of a track
task under one condition: the ideal interface, the paper's nominal interface
profile, the paper profile with its mean camera-to-wheel delay set to 0..100 ms,
or one randomisation group (appearance, camera, dynamics, actuators, or all).
Every cell uses the same evaluation seed, so the cells drive the same trial
seeds (common random numbers): a difference between two cells comes from the
condition, not from different starts.

Outputs in `out_dir`: robustness_config.json, one evaluate() folder per policy
and cell (`<policy>/<case>__<variant>/`), robustness.json (one row per policy
and cell), robustness.md (the table) and robustness.png (success against delay).
A rerun into the same folder resumes: finished cells are read back, not rerun.
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import asdict, dataclass
from pathlib import Path

from rc_testbed.atomic import write_json_atomic, write_text_atomic
from rc_testbed.backends import Backend, session
from rc_testbed.deploy.evaluate import PAPER_TABLE_II, EvalConfig, EvalRun, evaluate_many, policy_file_identity
from rc_testbed.deploy.stats import format_rate, wilson_interval

logger = logging.getLogger(__name__)

CASES = ("overtake_straight", "overtake_corner", "lane_keep")
MOVING_CASES = ("overtake_straight_moving", "overtake_corner_moving")
RANDOMISATION_GROUPS = ("appearance", "camera", "dynamics", "actuators")
FULL_DELAYS_MS = (0, 20, 40, 60, 80, 100)
QUICK_DELAYS_MS = (0, 50, 100)
# Settings that do not change the scores (evaluate() says so), so a resume may differ in them.
RESUME_IGNORED_KEYS = ("workers",)


@dataclass(frozen=True)
class Cell:
    """One condition: `name` is '<task>/<variant>'; latency_ms overrides the profile's mean total delay (ms)."""

    name: str
    task: str
    interface: str = "paper"
    latency_ms: float | None = None
    task_kwargs: tuple = ()  # (key, value) pairs, a tuple so that a Cell is hashable

    def kwargs(self) -> dict:
        return dict(self.task_kwargs)

    @property
    def variant(self) -> str:
        return self.name.split("/", 1)[1]


def _case_cells(task: str, delays_ms, groups) -> list[Cell]:
    cells = [Cell(f"{task}/ideal", task, interface="ideal"), Cell(f"{task}/paper", task)]
    cells += [Cell(f"{task}/delay_{d}ms", task, latency_ms=float(d)) for d in delays_ms]
    cells += [Cell(f"{task}/random_{g}", task, task_kwargs=(("randomization", g),)) for g in groups]
    return cells + [Cell(f"{task}/random_all", task, task_kwargs=(("randomization", True),))]


def robustness_matrix(quick: bool = False) -> list[Cell]:
    """The cells to run: full (41 cells) or quick (19 cells: fewer delays, no single randomisation groups)."""
    delays, groups = (QUICK_DELAYS_MS, ()) if quick else (FULL_DELAYS_MS, RANDOMISATION_GROUPS)
    cells = [cell for task in CASES for cell in _case_cells(task, delays, groups)]
    moving = MOVING_CASES[:1] if quick else MOVING_CASES
    return cells + [Cell(f"{t}/random_all", t, task_kwargs=(("randomization", True),)) for t in moving]


@dataclass(frozen=True)
class RobustnessConfig:
    """How the protocol runs; trial_seconds is an overtake trial's length (s); saved in robustness_config.json."""

    trials: int = 20
    seed: int = 0
    quick: bool = False
    workers: int = 1
    device: str = "cpu"
    include_expert: bool = True
    trial_seconds: float = 12.0

    def __post_init__(self):
        if self.trials < 1:
            raise ValueError(f"trials must be >= 1, got {self.trials}")
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")

    def to_dict(self) -> dict:
        return asdict(self)


def policy_label(spec: str) -> str:
    """A folder-safe name for a policy spec: 'expert', or e.g. 'cnn3d_best' for runs/cnn3d/best.pt."""
    if spec == "expert":
        return "expert"
    path = Path(spec)
    label = f"{path.parent.name}_{path.stem}" if path.suffix else path.name
    label = re.sub(r"[^A-Za-z0-9._-]+", "_", label).strip("._") or "policy"
    return "policy_expert" if label == "expert" else label  # never share the expert's folder


def eval_config(cell: Cell, config: RobustnessConfig) -> EvalConfig:
    return EvalConfig(
        task=cell.task,
        trials=config.trials,
        seed=config.seed,
        trial_seconds=config.trial_seconds,
        interface=cell.interface,
        latency_ms=cell.latency_ms,
        task_kwargs=cell.kwargs(),
        video_trial=None,
        device=config.device,
        workers=config.workers,
    )


def differing_keys(stored: dict, wanted: dict, ignore=()) -> list[str]:
    """Keys whose values differ (or that only one side has), compared in their JSON form."""
    stored, wanted = json.loads(json.dumps(stored)), json.loads(json.dumps(wanted))
    return sorted(k for k in set(stored) | set(wanted) if k not in ignore and stored.get(k) != wanted.get(k))


def run_robustness(
    policy_spec: str, config: RobustnessConfig, out_dir, progress: bool = True, backend: Backend | None = None
) -> dict:
    """Run (or resume) every cell for the policy and the expert; write the json, table and figure; return the json.

    `backend`: where the trials run (default `config.workers` local processes); one
    Ray connection serves every cell.

    Raises ValueError, before running anything, when out_dir holds a run made
    with another robustness config or a cell made with another EvalConfig.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    policies = [policy_spec] + (["expert"] if config.include_expert and policy_spec != "expert" else [])
    top = {"policy": policy_spec, **config.to_dict()}
    top_path = out_dir / "robustness_config.json"
    if top_path.exists():
        diff = differing_keys(json.loads(top_path.read_text()), top, RESUME_IGNORED_KEYS)
        if diff:
            raise ValueError(
                f"{out_dir} holds a robustness run with other settings ({', '.join(diff)}); "
                "use another --out or delete it"
            )
    cells = robustness_matrix(config.quick)
    identity = {spec: policy_file_identity(spec) for spec in policies}
    jobs, results = [], {}
    for spec in policies:
        for cell in cells:
            folder = out_dir / policy_label(spec) / cell.name.replace("/", "__")
            wanted = eval_config(cell, config)
            done = folder / "results.json"
            stored = _read_results(done)
            if stored is not None:  # check every cell first, so that a mismatch fails before hours of running
                diff = differing_keys(stored.get("config", {}), wanted.to_dict(), RESUME_IGNORED_KEYS)
                if diff:
                    raise ValueError(f"{done} was made with another evaluation config ({', '.join(diff)})")
                if stored.get("policy_file") != identity[spec]:
                    raise ValueError(
                        f"{done} was made with another {spec} (its checkpoint's SHA-256 differs): "
                        "use another --out for the retrained policy"
                    )
                results[(policy_label(spec), cell)] = stored
            else:
                jobs.append((spec, cell, wanted, folder))
    write_json_atomic(top_path, top)
    backend = backend or Backend(workers=config.workers)
    runs = [EvalRun(spec, wanted, folder) for spec, _, wanted, folder in jobs]
    done_cells = [0]

    def finished(i: int, cell_results: dict) -> None:
        spec, cell = jobs[i][0], jobs[i][1]
        results[(policy_label(spec), cell)] = cell_results
        done_cells[0] += 1
        logger.info(
            "[robustness %d/%d] %s on %s: %d/%d",
            done_cells[0],
            len(jobs),
            policy_label(spec),
            cell.name,
            cell_results["successes"],
            cell_results["trials"],
        )

    # Every remaining cell's trials are one set of jobs: the workers never wait for a cell to end.
    with session(backend):
        evaluate_many(runs, progress, backend, on_finished=finished, desc=f"robustness ({len(jobs)} cells)")
    rows = summarise({key: results[key] for key in ((policy_label(spec), cell) for spec in policies for cell in cells)})
    report = {"policy": policy_spec, "config": config.to_dict(), "rows": rows}
    write_json_atomic(out_dir / "robustness.json", report)
    note = (
        f"Made by `run_robustness` (rc_testbed.deploy.robustness) for policy `{policy_spec}` with "
        f"{json.dumps(config.to_dict())}; every cell drives the same trial seeds. Success: k/n with its "
        "95 % Wilson interval. Paper: the real car's Table II (20 laps), for comparison with the overtake rows."
    )
    write_text_atomic(out_dir / "robustness.md", markdown(rows, note))
    plot_delay_curves(rows, out_dir / "robustness.png")
    return report


def _read_results(path: Path) -> dict | None:
    """A finished cell's results, or None when there are none (or only an unreadable remnant to redo)."""
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def summarise(results_by_cell: dict) -> list[dict]:
    """{(policy label, Cell): evaluate() results} -> one row per entry, in the dict's order (pure)."""
    rows = []
    for (policy, cell), r in results_by_cell.items():
        low, high = wilson_interval(r["successes"], r["trials"])
        rows.append(
            {
                "policy": policy,
                "cell": cell.name,
                "task": cell.task,
                "variant": cell.variant,
                "interface": cell.interface,
                "latency_ms": cell.latency_ms,
                "task_kwargs": cell.kwargs(),
                "successes": r["successes"],
                "trials": r["trials"],
                "success_rate": r["successes"] / r["trials"],
                "wilson_low": low,
                "wilson_high": high,
                "collisions": r["collisions"],
                "off_track": r["off_track"],
            }
        )
    return rows


def markdown(rows: list[dict], note: str = "") -> str:
    """One table: a row per cell; per policy (in order of appearance) success, collisions, off track; the paper."""
    policies = list(dict.fromkeys(row["policy"] for row in rows))
    by_key = {(row["policy"], row["cell"]): row for row in rows}
    cells = list(dict.fromkeys(row["cell"] for row in rows))
    tasks = {row["cell"]: row["task"] for row in rows}
    header = ["cell"] + [f"{p} {col}" for p in policies for col in ("success (95 % CI)", "collisions", "off track")]
    lines = [f"| {' | '.join(header + ['paper (real car)'])} |", "|" + "---|" * (len(header) + 1)]
    for cell in cells:
        parts = [cell]
        for policy in policies:
            row = by_key.get((policy, cell))
            parts += (
                [format_rate(row["successes"], row["trials"]), str(row["collisions"]), str(row["off_track"])]
                if row
                else ["-", "-", "-"]
            )
        paper = PAPER_TABLE_II.get(tasks[cell])
        parts.append(format_rate(paper["successful"], 20) if paper else "-")
        lines.append(f"| {' | '.join(parts)} |")
    return (f"{note}\n\n" if note else "") + "\n".join(lines) + "\n"


def plot_delay_curves(rows: list[dict], path) -> Path:
    """Success rate against the mean delay (ms), one colour per case, the expert dashed, the paper as markers."""
    import matplotlib  # noqa: PLC0415 - matplotlib only for the figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib only for the figure

    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    delay_rows = [r for r in rows if r["variant"].startswith("delay_")]
    tasks = list(dict.fromkeys(r["task"] for r in delay_rows))
    colours = {task: f"C{i}" for i, task in enumerate(tasks)}
    for policy in dict.fromkeys(r["policy"] for r in delay_rows):
        for task in tasks:
            line = sorted(
                (r for r in delay_rows if r["policy"] == policy and r["task"] == task), key=lambda r: r["latency_ms"]
            )
            if not line:
                continue
            # Shift each case by a small step (1.5 ms) so overlapping error bars stay readable.
            dodge = 1.5 * (tasks.index(task) - (len(tasks) - 1) / 2)
            x = [r["latency_ms"] + dodge for r in line]
            y = [r["success_rate"] for r in line]
            err = [
                [r["success_rate"] - r["wilson_low"] for r in line],
                [r["wilson_high"] - r["success_rate"] for r in line],
            ]
            ax.errorbar(
                x,
                y,
                yerr=err,
                color=colours[task],
                ls="--" if policy == "expert" else "-",
                marker="o",
                capsize=3,
                label=f"{policy}, {task}",
            )
    for task, paper in PAPER_TABLE_II.items():
        if task in colours:  # the real car's rate at its own (unknown to us) delay: a reference level
            ax.axhline(
                paper["successful"] / 20,
                color=colours[task],
                ls=":",
                lw=1.2,
                label=f"paper, {task} ({paper['successful']}/20)",
            )
    ax.set_xlabel("mean camera-to-wheel delay (ms)")
    ax.set_ylabel("success rate (95 % Wilson interval)")
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlim(-5, 105)
    ax.legend(fontsize=7, loc="best")
    ax.set_title("Success against delay (paper interface profile)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
