"""A Ctrl-C that ends the command even when Python swallows its KeyboardInterrupt.

Python raises KeyboardInterrupt wherever the main thread happens to be when SIGINT
arrives. If that is a destructor (`__del__`, a weakref finalizer), the interpreter
prints "Exception ignored in ..." and carries on as if nothing had happened: a GL
context freed by the garbage collector mid-episode is enough. CI once saw a Ctrl-C'd
`collect` record every remaining episode and exit 0.

So the command line's handler (`install`) also remembers the request, and the long
loops call `raise_if_requested` at each unit of work (an episode job, a training
batch, an RL step): a swallowed Ctrl-C still ends the command, at the latest when the
unit in hand is done. Without `install` (rc_testbed used as a library) the check
never fires, and Python's own Ctrl-C handling is untouched.
"""

from __future__ import annotations

import signal
import threading

_requested = False


def install() -> bool:
    """Handle SIGINT here from now on; False (and nothing changed) where it can't or shouldn't.

    A process started with SIGINT ignored (`cmd &` in a script) keeps ignoring it,
    and only the main thread may set a handler.
    """
    if threading.current_thread() is not threading.main_thread():
        return False
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return False
    signal.signal(signal.SIGINT, _on_sigint)
    return True


def uninstall() -> None:
    """Python's own handler again, and no request pending (tests; a command run in-process)."""
    global _requested
    _requested = False
    if signal.getsignal(signal.SIGINT) is _on_sigint:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def requested() -> bool:
    """Whether a Ctrl-C arrived since `install`."""
    return _requested


def raise_if_requested() -> None:
    """KeyboardInterrupt if a Ctrl-C arrived, even one a destructor swallowed."""
    if _requested:
        raise KeyboardInterrupt


def _on_sigint(signum: int, frame: object) -> None:
    global _requested
    _requested = True
    raise KeyboardInterrupt
