"""`rc-testbed saliency`: VisualBackProp masks of trained policies, overlaid on dataset frames."""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser("saliency", help="VisualBackProp overlays of one or more policies (paper Fig. 5)")
    p.add_argument(
        "--policy",
        required=True,
        nargs="+",
        action="extend",
        metavar="CKPT",
        help="checkpoint(s); repeat or list several to compare architectures side by side",
    )
    p.add_argument("--data", required=True, metavar="DIR", help="dataset folder to take frames from")
    p.add_argument("--out", required=True, metavar="DIR", help="writes <arch>_frame<i>.png and grid.png")
    p.add_argument("--frames", type=int, default=6, help="number of frames (chosen at random, seeded)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_main)


def _main(args) -> int:
    from rc_testbed.cli import validate

    validate.int_range("--frames", args.frames, 1, 1000)
    validate.seed("--seed", args.seed)
    for path in args.policy:
        validate.policy_checkpoint("--policy", path)
    validate.output_dir("--out", args.out)
    from rc_testbed.policy.saliency import render_saliency

    result = render_saliency(args.policy, args.data, args.out, frames=args.frames, seed=args.seed)
    print(f"{len(result['files'])} overlays of frames {result['frames']}; grid: {result['grid']}")
    return 0
