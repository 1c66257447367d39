"""Behavioural-cloning training: one flat loop, checkpoints that carry their config.

    metrics = train(TrainConfig(policy=preset("cnn3d")), "data/run1", "runs/cnn3d")

writes into out_dir:
    config.json      the TrainConfig (with its PolicyConfig) and the data source
    checkpoint.pt    after every finished epoch: weights, optimizer, epoch, history
    best.pt          the weights of the epoch with the lowest validation loss
    metrics.json     held-out r2_steering / r2_throttle of the final weights, the same for
                     best.pt under best_checkpoint, and per-epoch losses
    loss.png         training and validation loss per epoch

Resuming (`resume=True`) continues after the last finished epoch and ends with the
same weights as an uninterrupted run on the CPU: the schedule is a pure function of
the step, and every epoch reseeds its shuffle, augmentation and dropout from
(seed, epoch). Ctrl-C leaves the last finished epoch's checkpoint in place.
"""

from __future__ import annotations

import logging
import math
import sys
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from rc_testbed import interrupts
from rc_testbed.atomic import remove_stale_temporaries, write_json_atomic
from rc_testbed.data import open_dataset
from rc_testbed.data.episodes import episode_source, source_name
from rc_testbed.data.view import FULL_FRAME, validate_crop
from rc_testbed.errors import ConfigError, DeviceUnavailable
from rc_testbed.export.lerobot import is_lerobot_export, open_lerobot_dataset
from rc_testbed.policy.checkpoint import CheckpointMismatch, load_checkpoint, load_weights, save_checkpoint
from rc_testbed.policy.config import PolicyConfig, TrainConfig
from rc_testbed.policy.loader import GateViolation, WindowLoader
from rc_testbed.policy.metrics import regression_report
from rc_testbed.policy.models import build, policy_loss

logger = logging.getLogger(__name__)


def config_difference(saved: dict, now: dict, prefix: str = "", limit: int = 4) -> str:
    """The settings that differ between two config dicts, e.g. "epochs 10 -> 20, policy.hidden 64 -> 32"."""
    diffs = []
    for key in sorted(set(saved) | set(now)):
        a, b = saved.get(key), now.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            inner = config_difference(a, b, f"{prefix}{key}.", limit=limit)
            diffs += [inner] if inner else []
        elif a != b:
            diffs.append(f"{prefix}{key} {a!r} -> {b!r}")
    shown = ", ".join(diffs[:limit])
    return shown + (f" and {len(diffs) - limit} more" if len(diffs) > limit else "")


def resolve_device(device: str = "auto") -> torch.device:
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise DeviceUnavailable(
            "--device cuda: torch sees no CUDA device (torch.cuda.is_available() is False); "
            "use --device cpu, or --device auto to take a GPU when there is one"
        )
    return torch.device(device)


def split_episodes(episodes, val_fraction: float, seed: int, episode_attrs=None) -> tuple[list[int], list[int]]:
    """Seeded split of episode indices into (train, validation); at least one on each side.

    Collected episodes and each DAgger round's episodes (data.episodes.episode_source,
    read from the episodes' stored attributes when `episode_attrs` gives them) are split
    separately, so extending a dataset by a round keeps the split of what was there: a
    policy fine-tuned on the aggregate is never validated on episodes it was first
    trained on.
    """
    attrs = episode_attrs or {}
    episodes = sorted(int(e) for e in episodes)
    if len(episodes) < 2:
        raise ConfigError(
            f"need at least 2 episodes to hold one out for validation, got {len(episodes)}; "
            "record more (rc-testbed collect --episodes N)"
        )
    groups: dict[int, list[int]] = {}
    for e in episodes:
        groups.setdefault(episode_source(e, attrs.get(e)), []).append(e)
    val = []
    for group in groups.values():
        if len(group) < 2:
            continue  # a lone episode trains
        n_val = min(len(group) - 1, max(1, round(val_fraction * len(group))))
        perm = np.random.default_rng(seed).permutation(len(group))
        val += [group[i] for i in perm[:n_val]]
    if not val:
        val = [episodes[-1]]
    val = sorted(val)
    return [e for e in episodes if e not in val], val


def load_data(data, input_size: int, crop=FULL_FRAME, image_cache_mb: float | None = None):
    """A dataset at the model's input (crop, then size): `data` is a directory or an opened dataset.

    A directory is a dataset or a LeRobot export of one (rc_testbed.export.lerobot).
    image_cache_mb: None decodes every frame into memory; a number streams frames from
    the episode files through a cache of that many MiB (rc_testbed.data.frames); an
    export's video is always decoded into memory.
    """
    if isinstance(data, (str, Path)):
        if is_lerobot_export(data):
            if image_cache_mb is not None:
                logger.warning("%s is a LeRobot export: its frames are decoded into memory (no image cache)", data)
            return open_lerobot_dataset(data, image_size=input_size, crop=crop)
        return open_dataset(data, image_size=input_size, crop=crop, image_cache_mb=image_cache_mb)
    if data.images.shape[1:3] != (input_size, input_size):
        raise ConfigError(
            f"dataset images are {data.images.shape[1:3]} px, the model wants {input_size}; "
            "open it with image_size=input_size"
        )
    loaded, wanted = validate_crop(data.crop), validate_crop(crop)
    if loaded != wanted:
        raise ConfigError(
            f"dataset images were loaded with crop {loaded}, the model wants {wanted}; "
            "open it with crop=the policy's crop"
        )
    return data


def lr_at(step: int, total_steps: int, peak: float, warmup_frac: float) -> float:
    """One-cycle learning rate: linear warm-up to `peak`, cosine decay to peak / 100."""
    warmup = int(warmup_frac * total_steps)
    if step < warmup:
        return peak * (step + 1) / warmup
    progress = (step - warmup) / max(1, total_steps - warmup)
    return peak * (0.01 + 0.99 * 0.5 * (1.0 + math.cos(math.pi * progress)))


@torch.inference_mode()
def predict(model, loader: WindowLoader, device: torch.device) -> tuple[np.ndarray, np.ndarray]:
    """(predictions, labels), both float32 (N, 2), in the loader's order."""
    model.eval()
    preds, labels = [], []
    for pixels, y in loader.epoch(0):
        preds.append(model(pixels.to(device)).float().cpu())
        labels.append(y)
    return torch.cat(preds).numpy(), torch.cat(labels).numpy()


def labelled_window_ends(ds, need: int, lead: int, episodes) -> np.ndarray:
    """Ends of windows of `need` frames whose label frame (end + lead) is gated and in the same segment."""
    if lead == 0:
        return ds.windows(need, 1, gated_only=True, episodes=episodes)
    ends = ds.windows(need, 1, gated_only=False, episodes=episodes)
    target = ends + lead
    inside = target < ds.num_frames
    ends, target = ends[inside], target[inside]
    keep = (ds.segment_start[target] == ds.segment_start[ends]) & ds.gate[target]
    return ends[keep]


def train(
    config: TrainConfig,
    data,
    out_dir: str | Path,
    device: str = "auto",
    resume: bool = False,
    verbose: bool = True,
    on_epoch_end=None,
    image_cache_mb: float | None = None,
) -> dict:
    """Train one policy; returns the metrics written to out_dir/metrics.json.

    data: dataset directory (opened at the model's input size) or an opened dataset.
    image_cache_mb: stream a dataset directory's frames through a cache of this many MiB
    instead of decoding them all into memory (same batches, same weights).
    on_epoch_end(epoch, record): optional callback after each saved epoch.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)  # what a killed run left half-written
    dev = resolve_device(device)
    if config.num_threads:
        torch.set_num_threads(config.num_threads)
    if dev.type == "cpu":
        # Saturated tanh outputs and tiny gradients produce denormal floats, which
        # made CPU epochs 10x slower (measured: 0.18 -> 2 s per batch); flush them to 0.
        torch.set_flush_denormal(True)
    pcfg: PolicyConfig = config.policy
    ds = load_data(data, pcfg.input_size, pcfg.crop, image_cache_mb)

    # Split by episode; labels come from gated frames only (earlier frames may be inputs).
    train_eps, val_eps = split_episodes(ds.episodes, config.val_fraction, config.seed, ds.episode_attrs)
    # A window of `span` consecutive frames inside one segment holds the strided stack too.
    need = max(pcfg.span, config.min_history_frames)
    lead = config.label_lead_frames
    ends = {name: labelled_window_ends(ds, need, lead, eps) for name, eps in (("train", train_eps), ("val", val_eps))}
    for name, idx in ends.items():
        if not ds.gate[idx + lead].all():
            raise GateViolation(f"dataset returned ungated {name} windows")
    train_loader = WindowLoader(
        ds,
        ends["train"],
        pcfg.n_frames,
        pcfg.frame_stride,
        config.batch_size,
        shuffle=True,
        augment=config.augment,
        shift_px=config.shift_px,
        seed=config.seed,
        label_lead=lead,
    )
    val_loader = WindowLoader(ds, ends["val"], pcfg.n_frames, pcfg.frame_stride, 256, label_lead=lead)

    torch.manual_seed(config.seed)
    model = build(pcfg).to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    history: dict[str, list[float]] = {
        "train_loss": [],
        "val_loss": [],
        "val_r2_steering": [],
        "val_r2_throttle": [],
        "lr": [],
    }
    start_epoch, best_val = 0, float("inf")
    if config.init_from is not None:
        _init_weights(model, config.init_from)
    if resume and (out / "checkpoint.pt").exists():
        ckpt = load_checkpoint(out / "checkpoint.pt")
        if ckpt["train_config"] != config.to_dict():
            raise ConfigError(
                f"--resume: {out / 'checkpoint.pt'} was made with another config "
                f"({config_difference(ckpt['train_config'], config.to_dict())}); resume with the "
                "saved settings, or pass --overwrite to start again"
            )
        load_weights(model, ckpt, source=str(out / "checkpoint.pt"))
        opt.load_state_dict(ckpt["optimizer"])
        start_epoch, best_val, history = ckpt["epoch"], ckpt["extra"]["best_val"], ckpt["extra"]["history"]
        if verbose:
            logger.info("resuming %s after epoch %d/%d", out, start_epoch, config.epochs)
    elif resume and verbose:
        logger.info("--resume: no %s yet, starting from epoch 1", out / "checkpoint.pt")
    write_json_atomic(
        out / "config.json",
        {
            "train": config.to_dict(),
            "data": str(data) if isinstance(data, (str, Path)) else type(data).__name__,
            "train_episodes": train_eps,
            "val_episodes": val_eps,
        },
    )

    amp = dev.type == "cuda"  # bf16 autocast on CUDA only; the CPU path stays float32 and deterministic
    total_steps = config.epochs * len(train_loader)
    for epoch in range(start_epoch, config.epochs):
        torch.manual_seed(config.seed * 100_003 + epoch)  # dropout of this epoch, independent of resumes
        model.train()
        running, seen = 0.0, 0
        bar = tqdm(
            train_loader.epoch(epoch),
            total=len(train_loader),
            desc=f"{pcfg.arch} epoch {epoch + 1}/{config.epochs}",
            disable=not verbose,
            file=sys.stderr,
            leave=False,
        )
        for i, (pixels, labels) in enumerate(bar):
            interrupts.raise_if_requested()  # a Ctrl-C a destructor swallowed
            lr = lr_at(epoch * len(train_loader) + i, total_steps, config.lr, config.warmup_frac)
            for group in opt.param_groups:
                group["lr"] = lr
            pixels, labels = pixels.to(dev, non_blocking=True), labels.to(dev, non_blocking=True)
            with torch.autocast(dev.type, dtype=torch.bfloat16, enabled=amp):
                pred = model(pixels)
            loss, parts = policy_loss(pred, labels)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            running += loss.item() * len(labels)
            seen += len(labels)
            bar.set_postfix(loss=f"{running / seen:.4f}", steer=f"{parts['steering'].item():.4f}")
        pred, target = predict(model, val_loader, dev)
        report = regression_report(target, pred)
        val_loss = report["mse_steering"] + report["mse_throttle"]
        for key, value in (
            ("train_loss", running / seen),
            ("val_loss", val_loss),
            ("lr", lr),
            ("val_r2_steering", report["r2_steering"]),
            ("val_r2_throttle", report["r2_throttle"]),
        ):
            history[key].append(float(value))
        if verbose:
            logger.info(
                f"{pcfg.arch} epoch {epoch + 1}/{config.epochs}: train {running / seen:.4f}  val {val_loss:.4f}  "
                f"R2 steer {report['r2_steering']:.3f} throttle {report['r2_throttle']:.3f}"
            )
        improved = val_loss < best_val
        best_val = min(best_val, val_loss)
        extra = {"best_val": best_val, "history": history}
        if improved:
            save_checkpoint(out / "best.pt", model, train_config=config, epoch=epoch + 1, extra=extra)
        save_checkpoint(out / "checkpoint.pt", model, train_config=config, epoch=epoch + 1, optimizer=opt, extra=extra)
        if on_epoch_end is not None:
            on_epoch_end(epoch, history)

    pred, target = predict(model, val_loader, dev)
    by_source = _report_by_source(ds.episode_id[ends["val"]], ds.episode_attrs, target, pred)
    best_epoch = int(np.argmin(history["val_loss"])) + 1
    metrics = {
        "arch": pcfg.arch,
        "epochs": config.epochs,
        **regression_report(target, pred),
        **({"held_out_by_source": by_source} if len(by_source) > 1 else {}),
        "best_val_loss": best_val,
        "best_epoch": best_epoch,
        # best.pt is what `rc-testbed evaluate` loads; its scores, beside the final weights' above.
        "best_checkpoint": {
            "file": "best.pt",
            "epoch": best_epoch,
            "r2_steering": history["val_r2_steering"][best_epoch - 1],
            "r2_throttle": history["val_r2_throttle"][best_epoch - 1],
        },
        "train_windows": int(len(ends["train"])),
        "val_windows": int(len(ends["val"])),
        "train_episodes": train_eps,
        "val_episodes": val_eps,
        "history": history,
    }
    write_json_atomic(out / "metrics.json", metrics)
    plot_losses(history, out / "loss.png", title=f"{pcfg.arch}: MSE steering + throttle")
    return metrics


def _report_by_source(episode_ids, episode_attrs, target, pred) -> dict:
    """Held-out scores of the collected episodes ("collected"), each DAgger round ("dagger_round_r") and a person's ("human")."""
    sources = np.array([episode_source(int(e), episode_attrs.get(int(e))) for e in episode_ids])
    return {
        source_name(s): regression_report(target[sources == s], pred[sources == s])
        for s in sorted(set(sources.tolist()))
    }


def _init_weights(model, path: str) -> None:
    """Start from a checkpoint's weights; its network must be the one being trained, crop and size included."""
    ckpt = load_checkpoint(path)
    saved = PolicyConfig.from_dict(ckpt["config"])
    if saved != model.config:
        raise CheckpointMismatch(
            f"--init {path} holds {saved}, but the network to train is {model.config}; "
            "train with the checkpoint's own settings"
        )
    load_weights(model, ckpt, source=str(path))


def plot_losses(history: dict, path: Path, title: str = "") -> None:
    import matplotlib  # noqa: PLC0415 - matplotlib only for the loss plot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib only for the loss plot

    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    epochs = np.arange(1, len(history["train_loss"]) + 1)
    ax.plot(epochs, history["train_loss"], "o-", label="train (augmented)")
    ax.plot(epochs, history["val_loss"], "s-", label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
