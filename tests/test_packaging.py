"""The package as users install it: the wheel carries its data and works far from a checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
DATA_FOLDERS = {"rc_testbed.assets": REPO / "assets", "rc_testbed.tasks": REPO / "tasks"}


def _setuptools_table() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_subpackage_and_data_folder_is_in_the_wheels_package_list():
    listed = set(_setuptools_table()["packages"])
    on_disk = {".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "rc_testbed").rglob("__init__.py")}
    for package, folder in DATA_FOLDERS.items():
        on_disk.add(package)
        on_disk |= {f"{package}.{d.name}" for d in folder.iterdir() if d.is_dir() and d.name != "__pycache__"}
    assert listed == on_disk


def test_every_data_file_matches_a_package_data_pattern():
    table = _setuptools_table()
    patterns = table["package-data"]
    for package, folder in DATA_FOLDERS.items():
        for path in folder.rglob("*"):
            if path.is_dir() or path.suffix in (".py", ".pyc") or "__pycache__" in path.parts:
                continue
            owner = ".".join((package, *path.parent.relative_to(folder).parts))
            assert any(path.match(pattern) for pattern in patterns.get(owner, [])), (
                f"{path.relative_to(REPO)} would be left out of the wheel: add it to package-data[{owner!r}]"
            )


def test_the_package_reads_its_data_through_importlib_resources():
    from importlib import resources

    from rc_testbed import paths, suite

    assert paths.ASSETS_DIR == Path(str(resources.files("rc_testbed.assets")))
    assert (paths.ASSETS_DIR / "rc_car" / "rc_car.xml").is_file() and paths.SHIPPED_POLICY.is_file()
    assert {domain for domain, _ in suite.ALL_TASKS} == {p.stem for p in paths.TASKS_DIR.glob("*.toml")}


# The environment is reused between runs (installing torch's CUDA build takes minutes);
# each run reinstalls the freshly built wheel into it.
SMOKE_VENV = Path(
    os.environ.get(
        "RC_TESTBED_SMOKE_VENV",
        Path.home() / ".cache" / "rc_testbed" / f"wheel-smoke-py{sys.version_info[0]}{sys.version_info[1]}",
    )
)


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.timeout(1800)
def test_the_built_wheel_works_in_a_clean_environment_outside_the_checkout(tmp_path):
    """Wheel -> fresh venv with a plain `pip install` (torch resolves to the newest build pip
    offers: a CUDA build with triton) -> tools/smoke_installed.py from an empty folder."""
    # Built from a copy: setuptools keeps build/ in the source tree, and a stale build/lib
    # could slip files that no longer exist into the wheel.
    source = tmp_path / "source"
    shutil.copytree(
        REPO,
        source,
        ignore=shutil.ignore_patterns(
            ".git", ".venv", "runs", "build", "*.egg-info", "__pycache__", ".pytest_cache", "docs"
        ),
    )
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(wheels), str(source)],
        check=True,
        cwd=tmp_path,
    )
    wheel = next(wheels.glob("rc_testbed-*.whl"))
    python = SMOKE_VENV / "bin" / "python"
    if not python.exists():
        SMOKE_VENV.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, "-m", "venv", str(SMOKE_VENV)], check=True)
    pip = [str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
    subprocess.run([*pip, str(wheel)], check=True, cwd=tmp_path)  # resolves the dependencies as a user's pip does
    subprocess.run([*pip, "--no-deps", "--force-reinstall", str(wheel)], check=True, cwd=tmp_path)
    run_dir = tmp_path / "elsewhere"
    run_dir.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "RC_TESTBED_PRELOAD_TRITON")}
    result = subprocess.run(
        [str(python), str(REPO / "tools" / "smoke_installed.py")],
        cwd=run_dir,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, f"exit {result.returncode}\n{result.stdout}\n{result.stderr[-3000:]}"
    assert "smoke ok" in result.stdout
