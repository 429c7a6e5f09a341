"""A note on stderr while numba compiles one of mftg's long kernels on first use.

``make install`` compiles only the kernels of the quick start's solve (Example 1's shapes) into
numba's cache; every other kernel is compiled the first time a game needs it (a 3-state team's
max-min kernel, a discounted game's sweep kernel, ...), once per machine, and loaded from the
cache in a fraction of a second afterwards. Such a compile is silent and can take a minute, so
the console script listens to numba's compile events and says what is compiling and, when it is
done, how long it took. Only the kernels below (those of more than a few seconds) are named; the
core never prints (this module is the CLI's).
"""

from __future__ import annotations

import sys
import time

from numba.core import event

#: top-level kernels that take long to compile, with what a user sees and the CPU time measured
#: on the development machine (2 cores, 2026-12-22)
LONG: dict[str, tuple[str, str]] = {
    "maxmin_kernel": ("the one-step max-min kernel", "about 1.5 min"),
    "_sets_nd_kernel": ("the reachable-set kernel of teams of 4 or more states", "about 1 min"),
    "_sets_2d_kernel": ("the reachable-set kernel of 3-state teams", "about 20 s"),
    "_ray_kernel": ("the local-policy kernel of teams of 3 or more states", "about 20 s"),
    "_combine_kernel": ("the sub-populations' set kernel", "about 10 s"),
    "_inner_rows": ("the one-step max-min's row kernel", "about 10 s"),
}


class CompileNotes(event.Listener):
    """Writes ``mftg: compiling ...`` when a :data:`LONG` kernel starts compiling (not when it
    is loaded from the cache: numba sends no event then) and the seconds it took when done."""

    def __init__(self) -> None:
        self.depth = 0
        self.started: float | None = None

    def on_start(self, ev: event.Event) -> None:
        if self.depth == 0:
            func = getattr(ev.data.get("dispatcher"), "py_func", None)
            name = getattr(func, "__name__", "")
            if name in LONG and getattr(func, "__module__", "").startswith("mftg_cli."):
                what, how_long = LONG[name]
                note = (f"mftg: compiling {what} for these array shapes, once per machine "
                        f"({how_long}; numba's cache keeps it)...")  # fmt: skip
                print(note, file=sys.stderr, flush=True)
                self.started = time.perf_counter()
        self.depth += 1

    def on_end(self, ev: event.Event) -> None:
        self.depth -= 1
        if self.depth == 0 and self.started is not None:
            print(f"mftg: compiled in {time.perf_counter() - self.started:.0f} s",
                  file=sys.stderr, flush=True)  # fmt: skip
            self.started = None


def install() -> None:
    """Listen to numba's compile events for the rest of the process."""
    event.register("numba:compile", CompileNotes())
