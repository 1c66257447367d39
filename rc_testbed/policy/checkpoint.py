"""Policy checkpoints: plain dicts of tensors and primitives, loadable with weights_only=True.

A checkpoint carries everything needed to rebuild and continue its run:

    {"format": FORMAT, "config": PolicyConfig dict, "train_config": TrainConfig dict | None,
     "epoch": finished epochs, "model": state_dict, "optimizer": state_dict | None,
     "extra": {"best_val": float, "history": {name: [float, ...]}, ...}}
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from rc_testbed.atomic import save_torch_atomic
from rc_testbed.errors import RCTestbedError
from rc_testbed.policy.config import PolicyConfig
from rc_testbed.policy.layers import PolicyNetwork
from rc_testbed.policy.models import build

FORMAT = "rc_testbed.policy/1"


class CheckpointMismatch(RCTestbedError, ValueError):
    """A checkpoint does not fit the network it is loaded into, or the file is no checkpoint at all."""


def describe(config: PolicyConfig) -> str:
    return (
        f"{config.arch} (n_frames={config.n_frames}, stride={config.frame_stride}, "
        f"input {config.input_size} px, widths {list(config.widths)}, hidden {config.hidden})"
    )


def save_checkpoint(
    path: str | Path,
    model: PolicyNetwork,
    *,
    train_config=None,
    epoch: int = 0,
    optimizer: torch.optim.Optimizer | None = None,
    extra: dict | None = None,
) -> None:
    """Write atomically (temporary file, then rename), so an interrupt never leaves half a file."""
    path = Path(path)
    payload = {
        "format": FORMAT,
        "config": model.config.to_dict(),
        "train_config": None if train_config is None else train_config.to_dict(),
        "epoch": int(epoch),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "optimizer": None if optimizer is None else optimizer.state_dict(),
        "extra": dict(extra or {}),
    }
    save_torch_atomic(payload, path)


def read_torch_file(path: str | Path, what: str = "a checkpoint"):
    """torch.load(path, weights_only=True) on the CPU; CheckpointMismatch when the file is not one.

    A text file, an empty or truncated file, or an arbitrary pickle makes torch raise
    anything from KeyError to IndexError ("pop from empty list"); all of them become one
    CheckpointMismatch that says the file is not `what`. A missing file stays FileNotFoundError.
    """
    try:
        return torch.load(Path(path), map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except OSError as err:
        raise CheckpointMismatch(f"{path} cannot be read as {what}: {err.strerror or err}") from err
    except Exception as err:  # noqa: BLE001 - torch/pickle raise many types for a file that is no checkpoint
        detail = (str(err).strip().splitlines() or [type(err).__name__])[0][:160]
        raise CheckpointMismatch(
            f"{path} is not {what}: torch.load cannot read it ({type(err).__name__}: {detail})"
        ) from err


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checkpoint dict (tensors on the CPU), read with weights_only=True."""
    ckpt = read_torch_file(path, "an rc_testbed policy checkpoint")
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        kind = (
            " (it is a DQN agent from `rc-testbed dqn train`)"
            if isinstance(ckpt, dict) and {"online", "target"} <= set(ckpt)
            else ""
        )
        raise CheckpointMismatch(f"{path} is not an rc_testbed policy checkpoint (format {FORMAT}){kind}")
    return ckpt


def load_weights(model: PolicyNetwork, ckpt: dict | str | Path, source: str = "checkpoint") -> None:
    """Copy a checkpoint's weights into `model`, or raise CheckpointMismatch naming both networks."""
    if not isinstance(ckpt, dict):
        source, ckpt = str(ckpt), load_checkpoint(ckpt)
    saved = PolicyConfig.from_dict(ckpt["config"])
    target = model.config
    if saved.arch != target.arch:
        raise CheckpointMismatch(f"{source} holds a {describe(saved)} but the model is a {describe(target)}")
    own = model.state_dict()
    wrong = [
        f"{k}: checkpoint {tuple(v.shape)} vs model {tuple(own[k].shape)}"
        for k, v in ckpt["model"].items()
        if k in own and own[k].shape != v.shape
    ]
    missing = sorted(set(own) - set(ckpt["model"]))
    unexpected = sorted(set(ckpt["model"]) - set(own))
    if wrong or missing or unexpected:
        raise CheckpointMismatch(
            f"{source} holds a {describe(saved)} that does not fit the model, a {describe(target)}: "
            + "; ".join(
                wrong[:4]
                + [f"missing {missing[:4]}"] * bool(missing)
                + [f"unexpected {unexpected[:4]}"] * bool(unexpected)
            )
        )
    model.load_state_dict(ckpt["model"])


def load_model(
    path: str | Path, device: str | torch.device = "cpu", arch: str | None = None
) -> tuple[PolicyNetwork, dict[str, Any]]:
    """Rebuild the network a checkpoint describes; returns (model in eval mode, checkpoint dict).

    arch: if given, the checkpoint must hold that architecture.
    """
    ckpt = load_checkpoint(path)
    config = PolicyConfig.from_dict(ckpt["config"])
    if arch is not None and arch != config.arch:
        raise CheckpointMismatch(f"{path} holds a {describe(config)}, not the requested {arch}")
    model = build(config)
    load_weights(model, ckpt, source=str(path))
    return model.to(device).eval(), ckpt
