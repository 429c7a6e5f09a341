"""The ``mftg`` command line: thin typer wrappers over plain functions.

Exit codes: 0 success, 2 invalid input (game files, options, results files), 1 internal error,
130 interrupted (Ctrl-C), 143 terminated (SIGTERM). A user mistake never shows a traceback unless
``--debug`` is given; each problem is one line on stderr, usage errors included.
Every command's work is done by a plain function elsewhere; here we parse options and render.
One module per command; importing this package registers them all on :data:`app`.
"""

from __future__ import annotations

import typer

from ..runtime import interrupts
from . import certify, evaluate, finite, gap, inspect, learn, plot, solve, sweep, validate
from .app import app

__all__ = ["app", "main"]
#: registered on import
_COMMANDS = (validate, solve, learn, evaluate, gap, finite, certify, inspect, plot, sweep)


def main() -> None:
    """Console-script entry point."""
    from . import compiling

    interrupts.install()
    compiling.install()  # a note while a long numba kernel compiles on first use
    try:
        app(prog_name="mftg")
    except KeyboardInterrupt as e:  # outside a command (while parsing), or raised again
        typer.echo("terminated" if isinstance(e, interrupts.Terminated) else "interrupted",
                   err=True)  # fmt: skip
        raise SystemExit(143 if isinstance(e, interrupts.Terminated) else 130) from None
