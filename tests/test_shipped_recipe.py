"""tools/train_shipped_policy.sh runs the recipe its header and assets/policies/README.md describe."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "tools" / "train_shipped_policy.sh"


def _commands(tmp_path: Path, **env: str) -> list[list[str]]:
    """The rc-testbed command lines the recipe would run, recorded by a stand-in for rc-testbed."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    log = tmp_path / "calls.txt"
    fake = tmp_path / "fake-rc"
    fake.write_text(f'#!/usr/bin/env bash\nprintf "%s\\n" "$*" >> {log}\n')
    fake.chmod(0o755)
    subprocess.run(
        ["bash", str(SCRIPT), str(tmp_path / "work")],
        env={**os.environ, "RC": str(fake), **env},
        check=True,
        capture_output=True,
        timeout=60,
    )
    return [line.split() for line in log.read_text().splitlines()]


def _flag(command: list[str], name: str) -> str | None:
    return command[command.index(name) + 1] if name in command else None


def test_default_recipe_noisy_demonstrations_and_three_late_dagger_rounds(tmp_path):
    calls = _commands(tmp_path)
    assert [c[0] for c in calls] == ["collect", "train"] + ["dagger", "train"] * 5
    assert _flag(calls[0], "--demo-noise") == "0.1"
    daggers = [c for c in calls if c[0] == "dagger"]
    assert [_flag(c, "--latency-ms") for c in daggers] == [None, "80", "80", None, "100"]
    plans = ["overtake", "overtake", "overtake_corner", "overtake_corner", "overtake"]
    assert [_flag(c, "--plan") for c in daggers] == plans
    # Each round fine-tunes the network the round before produced.
    trains = [c for c in calls if c[0] == "train"]
    assert _flag(trains[1], "--init").endswith("bc/best.pt")
    assert [_flag(t, "--init").split("/")[-2] for t in trains[2:]] == ["dagger1", "dagger2", "dagger3", "dagger4"]


def test_ablation_switches_turn_the_noise_and_the_late_rounds_off(tmp_path):
    calls = _commands(tmp_path, DEMO_NOISE="0", DELAY_ROUNDS="0", ROUNDS="2")
    assert _flag(calls[0], "--demo-noise") == "0"
    daggers = [c for c in calls if c[0] == "dagger"]
    assert len(daggers) == 2 and all("--latency-ms" not in c for c in daggers)
    assert len(_commands(tmp_path / "all", DELAY_ROUNDS="0")) == 2 + 2 * 5
