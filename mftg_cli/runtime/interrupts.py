"""Ctrl-C and ``kill``: an interrupt stops the run, exits 130 (143 for SIGTERM) and publishes
no output.

Python turns SIGINT into :class:`KeyboardInterrupt` wherever the main thread runs Python code, but
an exception raised inside a callback that compiled code makes into Python (numba's compiler
calls llvmlite through ctypes) is *swallowed*: printed as "Exception ignored ..." and dropped, and
the run goes on. So the console script installs handlers (:func:`install`) that *record* the
signal before raising, hide that "Exception ignored" report, and let :func:`check` raise the
recorded interrupt again. Atomic writes call :func:`check` just before their final rename, and
the CLI calls it from progress callbacks and after a command returns, so an interrupt is never
lost: at worst it takes effect when the compiled section ends.

Without :func:`install` (library use, tests) nothing changes and :func:`check` never raises.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``): handled like Ctrl-C, reported as "terminated", exit code 143."""


_pending: list[int] = []
_installed = {"done": False}
_deferring = [0]  # depth of deferred() sections in the main thread


def _raise(signum: int) -> None:
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _handler(signum: int, frame: FrameType | None) -> None:
    handle(signum)


def handle(signum: int) -> None:
    """What the handlers do, for handlers of their own (a sweep's pool processes): record the
    signal and raise it as :class:`KeyboardInterrupt` or :class:`Terminated` (at the end of a
    :func:`deferred` section when inside one)."""
    _pending.append(signum)
    if not _deferring[0]:
        _raise(signum)


@contextmanager
def deferred() -> Iterator[None]:
    """A section in which an interrupt is recorded, not raised, and raised when it ends.

    For code that a library calls back from C (h5py's file-object driver writes a results
    file through :class:`~mftg_cli.runtime.outputs.SafeFile`): an exception raised in such a
    callback becomes an HDF5 error, and h5py crashes after one. Without :func:`install`
    (library use) Ctrl-C is still deferred, with a handler of this section's own, and raised
    as KeyboardInterrupt at its end without being recorded for later checks.
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers run in the main thread: nothing is raised in this one
        return
    local: list[int] = []
    previous = None
    if not _installed["done"] and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        previous = signal.signal(signal.SIGINT, lambda signum, frame: local.append(signum))
    _deferring[0] += 1
    try:
        yield
    finally:
        _deferring[0] -= 1
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    if local:
        raise KeyboardInterrupt()
    check()


def _unraisable(previous: Any) -> Any:
    def hook(info: Any) -> None:
        if _pending and isinstance(info.exc_value, KeyboardInterrupt):
            return  # recorded; check() raises it again where it can propagate
        previous(info)

    return hook


def install() -> None:
    """Install the SIGINT/SIGTERM handlers (main thread only; a no-op elsewhere or twice)."""
    if _installed["done"] or threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    sys.unraisablehook = _unraisable(sys.unraisablehook)
    _installed["done"] = True


def pending() -> int | None:
    """The signal number of a recorded interrupt, or None."""
    return _pending[-1] if _pending else None


def check() -> None:
    """Raise the recorded interrupt (KeyboardInterrupt or :class:`Terminated`), if any."""
    if _pending:
        _raise(_pending[-1])


def reset() -> None:
    """Forget recorded interrupts (tests)."""
    _pending.clear()
