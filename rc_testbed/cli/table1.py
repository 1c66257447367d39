"""`rc-testbed table1`: train the three architectures and print the paper's Table I beside ours."""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser("table1", help="reproduce Table I (R-squared of 2D-CNN, 3D-CNN, LRCN)")
    p.add_argument("--data", required=True, metavar="DIR", help="dataset folder")
    p.add_argument("--out", required=True, metavar="DIR", help="writes <arch>/ runs, table1.md, table1.json")
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--preset", default="default", choices=["default", "paper"])
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--overwrite", action="store_true", help="replace the runs and tables already in --out")
    p.add_argument(
        "--no-augment",
        action="store_true",
        help="no brightness/shift augmentation (e.g. for the synthetic set, whose throttle is a brightness)",
    )
    p.set_defaults(func=_main)


def _main(args) -> int:
    from rc_testbed.cli import validate

    validate.int_range("--epochs", args.epochs, 1, 100_000)
    validate.int_range("--batch-size", args.batch_size, 1, 65_536)
    validate.seed("--seed", args.seed)
    validate.device("--device", args.device)
    out = validate.output_dir("--out", args.out)
    from rc_testbed.policy.config import ARCHS
    from rc_testbed.policy.table1 import format_table1, run_table1

    # The three architectures' training runs and the tables: hours of CPU training.
    patterns = (
        "table1.json",
        "table1.md",
        *(f"{arch}/{name}" for arch in ARCHS for name in ("checkpoint.pt", "best.pt", "metrics.json", "loss.png")),
    )
    replaced = validate.refuse_finished_output("--out", out, patterns, "a Table I run", args.overwrite)
    if replaced:
        from rc_testbed.data import open_dataset

        open_dataset(args.data, load_images=False)  # a missing or empty --data must not cost the old runs
        for path in replaced:
            path.unlink(missing_ok=True)

    result = run_table1(
        args.data,
        args.out,
        epochs=args.epochs,
        preset_name=args.preset,
        device=args.device,
        seed=args.seed,
        batch_size=args.batch_size,
        augment=not args.no_augment,
        verbose=not args.quiet,
    )
    print(format_table1(result))
    return 0
