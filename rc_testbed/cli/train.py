"""`rc-testbed train`: behavioural cloning of one policy on a recorded dataset."""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser("train", help="train a 2D-CNN, 3D-CNN or LRCN driving policy")
    p.add_argument("--data", required=True, metavar="DIR", help="dataset folder (from `rc-testbed collect`)")
    p.add_argument("--arch", required=True, choices=["cnn2d", "cnn3d", "lrcn"])
    p.add_argument(
        "--out", required=True, metavar="RUN", help="run folder: checkpoint.pt, best.pt, metrics.json, loss.png"
    )
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--preset",
        default="default",
        choices=["default", "paper"],
        help="default: 80 px, light (CPU); paper: 160 px, the paper's channels (GPU)",
    )
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=None, help="peak learning rate (default: TrainConfig's)")
    p.add_argument(
        "--view",
        default="preset",
        choices=["preset", "full", "forward"],
        help="what the network sees: the preset's choice, the whole fisheye, or its forward crop",
    )
    p.add_argument("--no-augment", action="store_true", help="no brightness/shift augmentation")
    p.add_argument("--resume", action="store_true", help="continue from RUN/checkpoint.pt")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="start again in a RUN that already holds a run (its checkpoints and metrics are replaced)",
    )
    p.add_argument(
        "--label-lead-frames",
        type=int,
        default=0,
        metavar="K",
        help="delay-aware targets: a window learns the expert's label K frames after its last frame "
        "(1 frame = 40 ms). For datasets recorded under --profile ideal; a dataset recorded with a "
        "delay has compensated labels already (keep the default 0)",
    )
    p.add_argument(
        "--init",
        metavar="CKPT",
        default=None,
        help="start from this checkpoint's weights and network settings (fine-tuning, e.g. after `rc-testbed dagger`)",
    )
    p.add_argument(
        "--image-cache-mb",
        type=float,
        default=None,
        metavar="MIB",
        help="stream frames from the episode files through a cache of this many MiB instead of "
        "decoding the whole dataset into memory (for datasets larger than RAM; same results)",
    )
    p.set_defaults(func=_main)


# What a finished or interrupted run leaves in RUN; --overwrite removes them before starting again.
RUN_FILES = ("checkpoint.pt", "best.pt", "metrics.json", "loss.png")


def _main(args) -> int:
    import dataclasses
    import json
    from pathlib import Path

    from rc_testbed.cli import validate
    from rc_testbed.errors import ArgumentError

    validate.int_range("--epochs", args.epochs, 1, 100_000)
    validate.int_range("--batch-size", args.batch_size, 1, 65_536)
    if args.lr is not None:
        validate.positive("--lr", args.lr, high=10.0)
    validate.seed("--seed", args.seed)
    validate.int_range("--label-lead-frames", args.label_lead_frames, 0, 25)
    validate.device("--device", args.device)
    if args.image_cache_mb is not None:
        validate.positive("--image-cache-mb", args.image_cache_mb, high=1e7, unit=" MiB")
    if args.resume and args.overwrite:
        raise ArgumentError(
            "--resume and --overwrite contradict each other: --resume continues the run in "
            f"{args.out}, --overwrite starts it again; pass one"
        )
    out = validate.output_dir("--out", args.out)
    held = [name for name in ("checkpoint.pt", "best.pt") if (out / name).exists()]
    if held and not (args.resume or args.overwrite):
        raise ArgumentError(
            f"--out {out} already holds a training run ({', '.join(held)}): pass --resume to "
            "continue it, or --overwrite to start again"
        )

    from rc_testbed.data.view import FORWARD_CROP, FULL_FRAME
    from rc_testbed.policy.config import PolicyConfig, TrainConfig, preset
    from rc_testbed.policy.train import train

    policy = preset(args.arch, args.preset)
    if args.init is not None:
        saved = validate.policy_checkpoint("--init", args.init)
        policy = PolicyConfig.from_dict(saved["config"])
        if policy.arch != args.arch:
            raise ArgumentError(f"--init {args.init} holds a {policy.arch}, not the requested --arch {args.arch}")
    if args.view != "preset":
        policy = dataclasses.replace(policy, crop=FULL_FRAME if args.view == "full" else FORWARD_CROP)
    config = validate.build(
        TrainConfig,
        policy=policy,
        epochs=args.epochs,
        batch_size=args.batch_size,
        augment=not args.no_augment,
        seed=args.seed,
        lr=TrainConfig.lr if args.lr is None else args.lr,
        init_from=args.init,
        label_lead_frames=args.label_lead_frames,
    )
    if args.overwrite and held:
        from rc_testbed.data import open_dataset
        from rc_testbed.export.lerobot import is_lerobot_export, open_lerobot_dataset

        # A missing or empty --data must not cost the old run.
        (open_lerobot_dataset if is_lerobot_export(args.data) else open_dataset)(args.data, load_images=False)
        for name in RUN_FILES:
            Path(out, name).unlink(missing_ok=True)
    m = train(
        config,
        args.data,
        args.out,
        device=args.device,
        resume=args.resume,
        verbose=not args.quiet,
        image_cache_mb=args.image_cache_mb,
    )
    print(
        json.dumps(
            {k: m[k] for k in ("arch", "epochs", "r2_steering", "r2_throttle", "best_checkpoint", "val_episodes")}
        )
    )
    return 0
