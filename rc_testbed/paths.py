"""Where the project's data files live.

In the repository they are the top-level `assets/` and `tasks/` folders; a wheel ships
them as the packages `rc_testbed.assets` and `rc_testbed.tasks` (pyproject.toml maps
one onto the other), so they are found through `importlib.resources` however the
package was installed: editable, from a wheel, or into a virtual environment far from
any checkout. MuJoCo and torch read from real file paths, and both install forms put
the files on disk, so the traversables are turned into `Path`s.
"""

from importlib import resources
from pathlib import Path

from rc_testbed.errors import RCTestbedError


class MissingDataFile(RCTestbedError, FileNotFoundError):
    """A data file the package should carry is not where the installation put its data."""


def _package_folder(package: str) -> Path:
    folder = resources.files(package)
    # A regular package on disk gives a Path already; anything else (a zip import)
    # would need extracting, which no supported install does.
    return Path(str(folder))


ASSETS_DIR = _package_folder("rc_testbed.assets")
TASKS_DIR = _package_folder("rc_testbed.tasks")
# The 3D-CNN this project trained with tools/train_shipped_policy.sh (see assets/policies/README.md).
SHIPPED_POLICY = ASSETS_DIR / "policies" / "cnn3d_dagger.pt"


def asset(name: str) -> Path:
    """Path of a file in the assets, with a clear error when the installation lacks it."""
    path = ASSETS_DIR / name
    if not path.exists():
        raise MissingDataFile(
            f"asset {name!r} not found at {path}: this installation of rc_testbed is incomplete; "
            "reinstall it (`pip install rc_testbed` or `pip install -e .` in a checkout)."
        )
    return path
