"""`rc-testbed summary DIR`: what a collected dataset holds (frames, modes, labels)."""

from __future__ import annotations

import json
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser("summary", help="summarise a collected dataset (composition, label histograms)")
    p.add_argument("dataset_dir", metavar="DIR", help="dataset folder (holds dataset.json and episodes/)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--plot", metavar="PNG", help="also save the label histograms to this PNG file")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from rc_testbed.cli import validate
    from rc_testbed.data import format_summary, summarize
    from rc_testbed.data.summary import plot_summary

    if args.plot:
        validate.output_file("--plot", args.plot)
    # A DatasetError (no such folder, a damaged dataset) becomes the one-line `error:` of rc_testbed.cli.
    summary = summarize(args.dataset_dir)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
    if args.plot:
        print(f"wrote {plot_summary(summary, args.plot)}", file=sys.stderr)
    return 0
