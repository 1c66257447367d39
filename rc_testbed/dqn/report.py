"""Held-out scoring of several training seeds against the baselines, as results JSON and a markdown table.

Every policy drives the same held-out episodes (same seeds, so the same arenas,
obstacle motions and wandering car). A policy entry is a list of runs (one per
training seed; the rule and random are one run each); each run yields a row of
per-episode distances (m) and crash-free times (s, driven before the episode
ended). `scores.summarize` turns the (runs, episodes) matrices into IQMs with
stratified bootstrap intervals.
"""

from __future__ import annotations

import numpy as np

from rc_testbed.dqn.baselines import Score, score_policies
from rc_testbed.dqn.scores import summarize
from rc_testbed.suite.base import CONTROL_TIMESTEP_S


def episode_rows(score: Score) -> dict:
    """One run's per-episode record: distance (m), crash-free time (s), status."""
    return {
        "distance_m": [float(r.distance_m) for r in score.results],
        "time_s": [float(r.steps * CONTROL_TIMESTEP_S) for r in score.results],
        "status": [r.status for r in score.results],
    }


def score_runs(runs: dict, seeds, task_kwargs: dict | None = None, time_limit_s: float = 30.0) -> dict:
    """{name: [policy, ...]} -> {name: [episode_rows, ...]}, every policy on the same episode seeds."""
    flat = {f"{name}\x00{i}": policy for name, policies in runs.items() for i, policy in enumerate(policies)}
    scores = score_policies(flat, seeds, task_kwargs=task_kwargs, time_limit_s=time_limit_s)
    out: dict[str, list[dict]] = {name: [] for name in runs}
    for key, score in scores.items():
        out[key.split("\x00")[0]].append(episode_rows(score))
    return out


def build_results(rows: dict, labels: dict | None = None, reps: int = 2000, seed: int = 0) -> dict:
    """{name: [episode_rows, ...]} -> per policy: IQM + CI of distance and crash-free time, per-run medians.

    `labels` ({name: [label per run]}) names the runs, e.g. "seed 3, ckpt_075000.pt".
    Where both `dqn` and `rule` are present, also whether each DQN run beats the rule
    on median and on mean distance, and the ratio of IQMs.
    """
    out: dict = {}
    for name, runs in rows.items():
        distances = np.array([r["distance_m"] for r in runs])  # (runs, episodes)
        times = np.array([r["time_s"] for r in runs])
        crashed = np.array([[s == "crashed" for s in r["status"]] for r in runs])
        out[name] = {
            "distance_m": summarize(distances, reps, seed),
            "crash_free_time_s": summarize(times, reps, seed),
            "crash_fraction_per_run": [float(v) for v in crashed.mean(axis=1)],
            "runs": (labels or {}).get(name, [str(i) for i in range(len(runs))]),
            "episodes": runs,
        }
    if "dqn" in out and "rule" in out:
        rule = out["rule"]["distance_m"]
        dqn = out["dqn"]["distance_m"]
        beats = [
            bool(m > rule["median_per_run"][0] and a > rule["mean_per_run"][0])
            for m, a in zip(dqn["median_per_run"], dqn["mean_per_run"])
        ]
        out["dqn_vs_rule"] = {
            "runs_beating_rule_on_median_and_mean": beats,
            "all_runs_beat_rule": all(beats),
            "iqm_ratio": dqn["iqm"] / rule["iqm"] if rule["iqm"] > 0 else float("inf"),
        }
    return out


def _fmt_ci(s: dict, digits: int = 1) -> str:
    low, high = s["iqm_ci"]
    return f"{s['iqm']:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def markdown_table(results: dict, header: str = "") -> str:
    """The results as a markdown table (one row per policy), with the DQN-vs-rule line below."""
    lines = [header, ""] if header else []
    lines += [
        "| policy | runs x episodes | IQM distance (m) [95 % CI] | IQM crash-free time (s) [95 % CI] "
        "| median distance per run (m) | mean distance per run (m) | crashed |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        if "distance_m" not in r:  # dqn_vs_rule, settings
            continue
        d, t = r["distance_m"], r["crash_free_time_s"]
        medians = ", ".join(f"{v:.1f}" for v in d["median_per_run"])
        means = ", ".join(f"{v:.1f}" for v in d["mean_per_run"])
        crashed = float(np.mean(r["crash_fraction_per_run"]))
        lines.append(
            f"| {name} | {d['runs']} x {d['episodes']} | {_fmt_ci(d)} | {_fmt_ci(t)} | {medians} | {means} "
            f"| {crashed:.0%} |"
        )
    versus = results.get("dqn_vs_rule")
    if versus:
        n_beat = sum(versus["runs_beating_rule_on_median_and_mean"])
        n = len(versus["runs_beating_rule_on_median_and_mean"])
        lines += [
            "",
            f"DQN runs beating the rule on median and mean distance: {n_beat} of {n}; "
            f"IQM distance DQN / rule = {versus['iqm_ratio']:.2f}.",
        ]
    return "\n".join(lines) + "\n"
