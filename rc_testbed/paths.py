"""Where the project's data files live (the repository's top-level `assets/` and `tasks/`)."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
ASSETS_DIR = REPO_ROOT / "assets"
TASKS_DIR = REPO_ROOT / "tasks"
# The 3D-CNN this project trained with tools/train_shipped_policy.sh (see assets/policies/README.md).
SHIPPED_POLICY = ASSETS_DIR / "policies" / "cnn3d_dagger.pt"


def asset(name: str) -> Path:
    """Path of a file in `assets/`, with a clear error when the checkout lacks it."""
    path = ASSETS_DIR / name
    if not path.exists():
        raise FileNotFoundError(
            f"asset {name!r} not found at {path}. rc_testbed reads its models from the "
            "repository's assets/ folder: install it from a checkout with `pip install -e .`."
        )
    return path
