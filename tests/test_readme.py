"""The documentation's Python snippets run as written (in a fresh interpreter, outside the checkout)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
_BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)

# What each snippet must have produced, checked after it ran (keyed by a line of the snippet).
POSTCONDITIONS = {
    "FisheyeRenderer(model": "assert images.shape == (1, 160, 160, 3) and images.std() > 5, 'a uniform image'",
    'suite.load("track", "overtake_corner"': "assert env.task.status == 'off_track', env.task.status",
    "h5py.File(": "assert images.ndim == 4 and len(steering) == len(gate) and config",
    'gymnasium.make_vec("rc_testbed/LaneKeep-v1"': "assert obs['fisheye'].shape == (2, 160, 160, 3) and step == 199",
}


def _blocks(path: Path) -> list[str]:
    return _BLOCK.findall(path.read_text())


def _run(code: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=600)


def _with_postcondition(code: str) -> str:
    checks = [check for key, check in POSTCONDITIONS.items() if key in code]
    return code + "\n" + "\n".join(checks) + "\n"


README_BLOCKS = _blocks(REPO / "README.md")


def test_the_readme_has_python_snippets_and_every_one_has_a_postcondition():
    assert len(README_BLOCKS) >= 2
    for code in README_BLOCKS:
        assert any(key in code for key in POSTCONDITIONS), f"no postcondition for:\n{code}"


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.parametrize("index", range(len(README_BLOCKS)))
def test_every_python_block_of_the_readme_runs(tmp_path, index):
    result = _run(_with_postcondition(README_BLOCKS[index]), tmp_path)
    assert result.returncode == 0, f"{README_BLOCKS[index]}\n{result.stderr[-3000:]}"


def test_the_schemas_reading_snippet_reads_a_dataset_without_rc_testbed(tmp_path):
    from rc_testbed.data.synthetic import make_synthetic_dataset

    (code,) = _blocks(REPO / "rc_testbed" / "data" / "SCHEMA.md")
    dataset = make_synthetic_dataset(tmp_path / "ds", episodes=1, frames=10, image_size=16)
    # DIR is the snippet's placeholder for a dataset folder.
    code = code.replace('"DIR/', f'"{dataset}/')
    code = "import sys; sys.modules['rc_testbed'] = None  # the snippet must not need it\n" + code
    result = _run(_with_postcondition(code), tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]


def test_the_readmes_config_file_example_is_a_valid_collect_config(tmp_path):
    from rc_testbed.cli import build_parser, config_file

    blocks = re.compile(r"^```toml\n(.*?)^```", re.S | re.M).findall((REPO / "README.md").read_text())
    assert blocks
    (tmp_path / "collect.toml").write_text(blocks[0])
    argv = ["collect", "--out", "DS", "--config", str(tmp_path / "collect.toml")]
    args = config_file.apply(build_parser().parse_args(argv), argv)
    assert args.episodes == 80 and args.demo_noise == 0.1 and "speed_ratio" in args.task_kwargs
