"""`rc-testbed verify DIR`: read back a whole dataset and name every damaged episode file."""

from __future__ import annotations

import sys

from rc_testbed.errors import RCTestbedError


class DamagedDataset(RCTestbedError):
    """Some episode files fail to read or fail their checksums."""


def register(subparsers) -> None:
    p = subparsers.add_parser("verify", help="check every episode of a dataset against its checksums")
    p.add_argument("dataset_dir", metavar="DIR", help="dataset folder (holds dataset.json and episodes/)")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from rc_testbed.data.verify import verify_dataset

    report = verify_dataset(args.dataset_dir)
    for name, why in sorted(report.damaged.items()):
        print(f"DAMAGED {name}: {why}")
    for name in report.stray:
        print(f"stray file in episodes/: {name} (not an episode; ignored by every reader)")
    if not report.ok:
        names = ", ".join(sorted(report.damaged))
        raise DamagedDataset(
            f"{len(report.damaged)} of {report.checked} episode files in {args.dataset_dir} are damaged ({names}); "
            f"delete them and run the same `rc-testbed collect` (or `dagger`) again: it records only missing episodes"
        )
    if not args.quiet:
        old = (
            f"; {report.without_checksums} of them schema version 1, without checksums (readable only)"
            if report.without_checksums
            else ""
        )
        print(
            f"ok: {report.checked} episode files in {args.dataset_dir} read back and match their checksums{old}",
            file=sys.stdout,
        )
    return 0
