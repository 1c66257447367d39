"""The `rc-testbed` command line.

Every module in this package that defines `register(subparsers)` adds one
subcommand; the module parses arguments and calls one library function. Library
imports happen inside each command so `rc-testbed --help` stays fast.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import pkgutil
import signal
import sys

from rc_testbed import interrupts, logs
from rc_testbed.cli import config_file


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rc-testbed",
        description="MuJoCo testbed of 1/8-scale RC cars (OP-CAS reproduction).",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(subparsers)
    config_file.add_to_every_command(parser)
    _add_verbosity(parser)
    return parser


def _add_verbosity(parser: argparse.ArgumentParser) -> None:
    # One convention for every command (rc_testbed.logs): progress messages on stderr at INFO.
    for sub in config_file._leaf_parsers(parser):
        group = sub.add_mutually_exclusive_group()
        group.add_argument("-v", "--verbose", action="store_true", help="also print debugging messages")
        group.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors; no progress bars")


def run() -> int:
    """The console entry point (`rc-testbed`, `python -m rc_testbed`): `main`, then no more Ctrl-C.

    Once the command has returned, its work is done or kept; what is left is the
    interpreter's teardown (worker pools' finalizers, GL contexts), where a Ctrl-C would
    print a KeyboardInterrupt traceback from inside a finalizer. So SIGINT is ignored from
    then on, and the exit status is the command's own.
    """
    status = main()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    return status


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    logs.configure(
        logs.QUIET
        if getattr(args, "quiet", False)
        else logs.VERBOSE
        if getattr(args, "verbose", False)
        else logs.NORMAL
    )
    if getattr(args, "quiet", False) and hasattr(args, "no_progress"):
        args.no_progress = True
    handling_ctrl_c = interrupts.install()
    try:
        config_file.apply(args, argv)
        result = args.func(args)
    except KeyboardInterrupt:
        print("interrupted; finished work is kept on disk", file=sys.stderr)
        return 130
    except _user_errors() as err:
        # Bad input (a missing file, a damaged dataset, a checkpoint of another network,
        # no GL back end): the message says what to do; a traceback would bury it.
        return _one_line_error(args.command, err)
    except OSError as err:
        # The file system said no (read-only folder, full disk, a file where a folder
        # belongs): the user's to fix as well. Other OS errors are bugs: keep the traceback.
        if err.errno not in _USER_ERRNOS:
            raise
        return _one_line_error(args.command, err)
    finally:
        if handling_ctrl_c:
            interrupts.uninstall()
    return int(result or 0)


_USER_ERRNOS = {
    errno.EACCES,
    errno.EPERM,
    errno.EROFS,
    errno.ENOSPC,
    errno.EDQUOT,
    errno.ENOTDIR,
    errno.EISDIR,
    errno.EEXIST,
    errno.ENOENT,
    errno.ENAMETOOLONG,
}


def _one_line_error(command: str, err: BaseException) -> int:
    """Print `rc-testbed COMMAND: error: MESSAGE` on one line (a multi-line message is joined); returns 2."""
    message = "; ".join(line.strip() for line in str(err).splitlines() if line.strip()) or type(err).__name__
    print(f"rc-testbed {command}: error: {message}", file=sys.stderr)
    return 2


def _user_errors() -> tuple[type[BaseException], ...]:
    from rc_testbed.data.schema import DatasetError
    from rc_testbed.errors import RCTestbedError
    from rc_testbed.gl import GLUnavailableError
    from rc_testbed.world.commands import CommandError

    # CheckpointMismatch is an RCTestbedError.
    return (RCTestbedError, FileNotFoundError, DatasetError, GLUnavailableError, CommandError)


if __name__ == "__main__":
    sys.exit(main())
