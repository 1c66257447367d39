"""`rc-testbed export`: a dataset as a LeRobotDataset v3 or as DonkeyCar tubs."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from rc_testbed.cli import validate

if TYPE_CHECKING:
    from rc_testbed.export.lerobot import LeRobotExport
    from rc_testbed.export.tub import TubExport

FORMATS = ("lerobot", "tub")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export",
        help="write a dataset for other tools: LeRobotDataset v3 (lerobot) or DonkeyCar tubs (tub)",
        description="lerobot: one LeRobot episode per car stream (Parquet + MP4; LeRobotDataset(repo_id, root=OUT) "
        "loads it, `rc-testbed train --data OUT` reads it back). tub: one DonkeyCar tub v2 per car "
        "(donkey train --tub OUT/car0). Needs pip install -e '.[export]' (pyarrow, PyAV).",
    )
    p.add_argument("--data", required=True, help="dataset folder (made by collect, dagger or teleop)")
    p.add_argument("--format", required=True, choices=FORMATS)
    p.add_argument("--out", required=True, help="new (or empty) folder for the export")
    p.add_argument(
        "--gated-only",
        action="store_true",
        help="only frames a policy may learn from (the record gate); by default every frame, with the gate as a feature",
    )
    p.add_argument(
        "--context",
        type=int,
        default=0,
        metavar="N",
        help="lerobot with --gated-only: also the N frames before each kept frame (ungated: inputs of frame stacks)",
    )
    p.add_argument(
        "--lossless",
        action="store_true",
        help="lerobot: H.264 at qp 0 in RGB (frames decode bit-identical; several times larger) instead of AV1",
    )
    p.add_argument("--jpeg-quality", type=int, default=95, help="tub: JPEG quality of the images (1-100)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from rc_testbed.errors import ArgumentError

    validate.int_range("--context", args.context, 0, 10_000)
    validate.int_range("--jpeg-quality", args.jpeg_quality, 1, 100)
    if args.format == "tub" and (args.context or args.lossless):
        raise ArgumentError("--context and --lossless are options of --format lerobot (a tub stores JPEG frames)")
    if args.context and not args.gated_only:
        raise ArgumentError("--context N adds frames before gated ones: it needs --gated-only (else every frame is in)")
    validate.output_dir("--out", args.out)

    def progress(name: str) -> None:
        if not args.no_progress:
            print(f"[export] {name}", file=sys.stderr)

    report: LeRobotExport | TubExport
    if args.format == "lerobot":
        from rc_testbed.export.lerobot import export_lerobot

        report = export_lerobot(
            args.data,
            args.out,
            gated_only=args.gated_only,
            context=args.context,
            lossless=args.lossless,
            progress=progress,
        )
    else:
        from rc_testbed.export.tub import export_tub

        report = export_tub(
            args.data, args.out, gated_only=args.gated_only, jpeg_quality=args.jpeg_quality, progress=progress
        )
    print(report.summary())
    return 0
