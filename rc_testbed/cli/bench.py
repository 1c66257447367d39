"""`rc-testbed bench`: print every benchmark figure as a table, or as JSON."""

from __future__ import annotations

import json
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="measure speeds (physics, rendering, collection, training, closed loop)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--only", nargs="+", metavar="AREA", help="run only these areas (see --list)")
    p.add_argument("--list", action="store_true", help="list the benchmark areas and exit")
    p.add_argument("--quick", action="store_true", help="shorter measurements (noisier)")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from rc_testbed import bench

    if args.list:
        print("\n".join(bench.areas()))
        return 0
    unknown = sorted(set(args.only or ()) - set(bench.areas()))
    if unknown:
        from rc_testbed.errors import ArgumentError

        raise ArgumentError(f"--only: unknown benchmark area(s) {unknown}; choose from {list(bench.areas())}")

    def log(name: str) -> None:
        print(f"[bench] {name} ...", file=sys.stderr)

    figures: list[bench.Figure] = []
    try:
        for area_figures in bench.run_areas(only=args.only, quick=args.quick, progress=log):
            figures += area_figures
    except KeyboardInterrupt:
        if figures:  # finished work: the areas that ran to their end
            print("[bench] interrupted; the figures of the areas that finished:", file=sys.stderr)
            _print(figures, args.json)
        raise
    _print(figures, args.json)
    return 0


def _print(figures: list, as_json: bool) -> None:
    from rc_testbed import bench

    if as_json:
        print(json.dumps({"figures": [f.as_dict() for f in figures]}, indent=2))
    else:
        print(bench.format_table(figures))
