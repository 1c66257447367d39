"""`rc-testbed train`: behavioural cloning of one policy on a recorded dataset."""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser("train", help="train a 2D-CNN, 3D-CNN or LRCN driving policy")
    p.add_argument("--data", required=True, metavar="DIR", help="dataset folder (from `rc-testbed collect`)")
    p.add_argument("--arch", required=True, choices=["cnn2d", "cnn3d", "lrcn"])
    p.add_argument("--out", required=True, metavar="RUN", help="run folder: checkpoint.pt, best.pt, metrics.json, loss.png")
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", default="default", choices=["default", "paper"],
                   help="default: 80 px, light (CPU); paper: 160 px, the paper's channels (GPU)")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=None, help="peak learning rate (default: TrainConfig's)")
    p.add_argument("--view", default="preset", choices=["preset", "full", "forward"],
                   help="what the network sees: the preset's choice, the whole fisheye, or its forward crop")
    p.add_argument("--no-augment", action="store_true", help="no brightness/shift augmentation")
    p.add_argument("--resume", action="store_true", help="continue from RUN/checkpoint.pt")
    p.add_argument("--label-lead-frames", type=int, default=0, metavar="K",
                   help="delay-aware targets: a window learns the expert's label K frames after its last frame "
                        "(1 frame = 40 ms, about the paper car's camera-to-wheel delay); default 0")
    p.add_argument("--init", metavar="CKPT", default=None,
                   help="start from this checkpoint's weights and network settings (fine-tuning, e.g. after `rc-testbed dagger`)")
    p.set_defaults(func=_main)


def _main(args) -> int:
    import dataclasses
    import json

    from rc_testbed.policy.config import TrainConfig, preset
    from rc_testbed.policy.train import train
    from rc_testbed.data.view import FORWARD_CROP, FULL_FRAME

    policy = preset(args.arch, args.preset)
    if args.init is not None:
        from rc_testbed.policy.checkpoint import load_checkpoint
        from rc_testbed.policy.config import PolicyConfig

        policy = PolicyConfig.from_dict(load_checkpoint(args.init)["config"])
        if policy.arch != args.arch:
            raise SystemExit(f"--init {args.init} holds a {policy.arch}, not the requested --arch {args.arch}")
    if args.view != "preset":
        policy = dataclasses.replace(policy, crop=FULL_FRAME if args.view == "full" else FORWARD_CROP)
    config = TrainConfig(policy=policy, epochs=args.epochs, batch_size=args.batch_size,
                         augment=not args.no_augment, seed=args.seed,
                         lr=TrainConfig.lr if args.lr is None else args.lr, init_from=args.init,
                         label_lead_frames=args.label_lead_frames)
    m = train(config, args.data, args.out, device=args.device, resume=args.resume)
    print(json.dumps({k: m[k] for k in ("arch", "epochs", "r2_steering", "r2_throttle", "best_checkpoint", "val_episodes")}))
    return 0
