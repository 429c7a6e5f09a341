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
from types import FrameType
from typing import Any


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``): handled like Ctrl-C, reported as "terminated", exit code 143."""


_pending: list[int] = []
_installed = {"done": False}


def _raise(signum: int) -> None:
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _handler(signum: int, frame: FrameType | None) -> None:
    handle(signum)


def handle(signum: int) -> None:
    """What the handlers do, for handlers of their own (a sweep's pool processes): record the
    signal and raise it as :class:`KeyboardInterrupt` or :class:`Terminated`."""
    _pending.append(signum)
    _raise(signum)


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
