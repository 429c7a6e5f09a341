"""The ``mftg`` application: the typer app, exit-code mapping, consoles and shared option parsing.

Exit codes: 0 success, 2 invalid input (game files, options, results files), 1 internal error,
130 interrupted (Ctrl-C), 143 terminated (SIGTERM), 141 stdout closed before the output was all
written (``mftg ... | head``: 128 + SIGPIPE, what a shell reports for a tool that a closed pipe
stops; files the command writes are complete, only the printed text is cut). A user mistake never
shows a traceback unless ``--debug`` is given; each problem is one line on stderr, usage errors
included. Every command's work is done by a plain function elsewhere; here we parse options and
render.
"""

from __future__ import annotations

import errno
import math
import os
import signal
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from typer._click.core import Context, Parameter
from typer._click.exceptions import (
    BadParameter,
    MissingParameter,
    NoArgsIsHelpError,
    UsageError,
)
from typer.core import TyperCommand, TyperGroup

from ..errors import UserError
from ..runtime import interrupts

_STATE = {"debug": False}

#: Exit code when stdout is closed under a command (``mftg ... | head``): 128 + SIGPIPE (141),
#: what a shell reports for ``yes | head``; not 1, which means an internal error.
EXIT_CLOSED_STDOUT = 128 + int(signal.SIGPIPE)


def _silence_closed_streams() -> None:
    """After a write to a closed pipe: point stdout (and stderr, when it is closed too) at
    /dev/null, so that the interpreter's flush at exit neither fails nor prints "Exception
    ignored" (the recipe of the Python documentation, ``signal``: "Note on SIGPIPE")."""
    for stream in (sys.stdout, sys.stderr):
        try:
            fd = stream.fileno()
        except (AttributeError, OSError, ValueError):
            continue  # a test runner's in-memory stream: nothing to flush at exit
        if stream is sys.stderr:
            try:
                stream.flush()
                continue  # stderr still works: keep it
            except OSError:
                pass
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, fd)
        finally:
            os.close(devnull)


def _usage_line(e: UsageError, ctx: typer.Context) -> str:
    """A usage error (typer's own option parsing) as one line naming the option."""
    if e.ctx is not None:
        where = e.ctx.command_path
    else:
        where = " ".join(filter(None, (ctx.command_path, ctx.invoked_subcommand)))
    param = getattr(e, "param", None)
    if isinstance(e, BadParameter) and not isinstance(e, MissingParameter) and param is not None:
        what = f"{'/'.join(param.opts)}: invalid value: {e.message}"
    else:
        what = f"{where}: {e.format_message()}"
    return " ".join(f"{what} (see '{where} -h')".split())


class _FlagsTakeNoValue:
    """typer 0.29 prints a boolean flag's type, ``--json <bool>``, as if it took a value (and
    ``--json true`` is then a usage error): flags show none."""

    def get_params(self, ctx: Context) -> list[Parameter]:
        params: list[Parameter] = super().get_params(ctx)  # type: ignore[misc]
        for p in params:
            if getattr(p, "is_flag", False) and p.metavar is None:
                p.metavar = ""
        return params

    def format_help(self, ctx: Context, formatter: Any) -> None:
        """typer prints help through a rich console of its own, whose reaction to a closed
        stdout (``mftg solve -h | head -1``) is ``SystemExit(1)``: help raises nothing else, so
        that exit is the closed pipe's, 141."""
        try:
            super().format_help(ctx, formatter)  # type: ignore[misc]
        except SystemExit as e:
            if e.code != 1:
                raise
            _silence_closed_streams()
            raise SystemExit(EXIT_CLOSED_STDOUT) from None


class _Command(_FlagsTakeNoValue, TyperCommand):
    """Every mftg command (help rendering only; parsing is typer's)."""


class _Group(_FlagsTakeNoValue, TyperGroup):
    """Maps exceptions to exit codes, for the console script and CliRunner alike."""

    def parse_args(self, ctx: typer.Context, args: list[str]) -> list[str]:  # type: ignore[override]
        try:
            return super().parse_args(ctx, args)
        except NoArgsIsHelpError:
            raise
        except BrokenPipeError:  # `mftg -h | head -1`: help is printed while parsing
            _silence_closed_streams()
            ctx.exit(EXIT_CLOSED_STDOUT)
        except UsageError as e:
            typer.echo(_usage_line(e, ctx), err=True)
            ctx.exit(2)
        raise AssertionError("unreachable")

    def invoke(self, ctx: typer.Context) -> object:  # type: ignore[override]
        try:
            rv = super().invoke(ctx)
            interrupts.check()  # an interrupt swallowed by compiled code still exits 130
            sys.stdout.flush()  # a closed pipe shows here, not at the interpreter's exit
            return rv
        except NoArgsIsHelpError:
            raise
        except UsageError as e:
            typer.echo(_usage_line(e, ctx), err=True)
            ctx.exit(2)
        except (typer.TyperException, typer.Exit, typer.Abort):
            raise
        except UserError as e:
            if _STATE["debug"]:
                traceback.print_exc()
            for line in e.problems:
                typer.echo(line, err=True)
            ctx.exit(2)
        except interrupts.Terminated:
            typer.echo("terminated", err=True)
            ctx.exit(143)
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            ctx.exit(130)
        except BrokenPipeError:  # stdout closed under us (mftg ... | head): quietly, 141
            _silence_closed_streams()
            ctx.exit(EXIT_CLOSED_STDOUT)
        except Exception as e:
            if _STATE["debug"]:
                traceback.print_exc()
            if isinstance(e, OSError) and e.errno == errno.ENAMETOOLONG:
                # a path the user gave that no file system can hold: their input, exit 2
                typer.echo(f"{e.filename}: {e.strerror}", err=True)
                ctx.exit(2)
            elif not _STATE["debug"]:
                typer.echo(
                    f"internal error: {type(e).__name__}: {e} (run with --debug for a traceback)",
                    err=True,
                )
            ctx.exit(1)
        return None


class _App(typer.Typer):
    """The app whose commands are :class:`_Command`."""

    def command(self, *args: Any, **kwargs: Any) -> Any:
        kwargs.setdefault("cls", _Command)
        return super().command(*args, **kwargs)


app = _App(
    cls=_Group,
    add_completion=False,
    no_args_is_help=True,
    help="Zero-sum mean-field team games: solve the coordinator game, roll out finite teams, "
    "compute the finite game's value, measure the suboptimality gap, plot and sweep.",
    context_settings={"help_option_names": ["-h", "--help"]},
)


class _Console(Console):
    """A rich console whose write to a closed pipe raises :class:`BrokenPipeError` (mapped to
    :data:`EXIT_CLOSED_STDOUT` by the app) instead of rich's own ``SystemExit(1)``."""

    def on_broken_pipe(self) -> None:
        self.quiet = True  # nothing more is written to the closed stream
        raise BrokenPipeError(errno.EPIPE, os.strerror(errno.EPIPE))


out = _Console(soft_wrap=True)
err = _Console(stderr=True, soft_wrap=True)


def _show_version(value: bool) -> None:
    if value:
        from .._version import __version__

        typer.echo(f"mftg {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    debug: Annotated[
        bool, typer.Option("--debug", help="Show tracebacks for errors (for bug reports).")
    ] = False,
    version: Annotated[
        bool,
        typer.Option(
            "--version", help="Print the version and exit.", is_eager=True,
            callback=_show_version,
        ),
    ] = False,
) -> None:  # fmt: skip
    _STATE["debug"] = debug
    check_numba_threads()


def check_numba_threads() -> None:
    """``NUMBA_NUM_THREADS``, when set, must be a whole number of threads from 1 to the cores:
    numba reads it when first imported and fails deep inside a command otherwise (0 is a
    ValueError in numba's import; a value it cannot parse is silently replaced)."""
    import os

    raw = os.environ.get("NUMBA_NUM_THREADS")
    if raw is None:
        return
    cores = os.cpu_count() or 1
    text = raw.strip()
    if not (text.isdigit() and 1 <= int(text) <= cores):
        fail(
            f"NUMBA_NUM_THREADS: must be a whole number of threads from 1 to {cores} (the "
            f"cores of this machine), not {raw!r}; unset it to use every core"
        )


# ----------------------------------------------------------------------------- shared options
# One declaration per option that several commands take, so that its name, short form and help
# text are the same wherever it appears (tests/test_cli_help.py checks every command against
# every other). A command-specific effect belongs in the command's own help text.
JsonFlag = Annotated[
    bool, typer.Option("--json", help="Print one JSON object on stdout (no progress bar).")
]
QuietFlag = Annotated[
    bool,
    typer.Option(
        "--quiet", "-q", help="Print only the paths of the files written (no progress bar)."
    ),
]
MaxMemoryOpt = Annotated[
    str | None,
    typer.Option(
        "--max-memory",
        help="Memory limit, e.g. 512M or 8G (default: 80% of the free memory). Work estimated "
        "above it is refused before it starts (gap: done by Monte Carlo or skipped instead; "
        "sweep: per variant).",
    ),
]
SeedOpt = Annotated[
    int, typer.Option("--seed", help="Random seed of Monte Carlo values (same seed, same numbers).")
]
EpisodesOpt = Annotated[int, typer.Option("--episodes", help="Monte Carlo episodes per value.")]
NTotalOpt = Annotated[
    str | None,
    typer.Option(
        "--n",
        help="Total agents N; N1 = round(rho N), N2 = N - N1 (a team of sub-populations split "
        "by their shares); or every team's agents, e.g. blue.fast=3,blue.slow=7,red=6.",
    ),
]
NListOpt = Annotated[
    str | None,
    typer.Option(
        "--n",
        help="Total populations N, comma-separated; N1 = round(rho N), N2 = N - N1 (default: "
        "8,16,40,80,160,400,800, or smaller N where the exact best response would not fit).",
    ),
]
N1Opt = Annotated[
    str | None,
    typer.Option(
        "--n1",
        help="Blue agents N1 (with --n2); a team of sub-populations: N1 split by the largest "
        "remainder of share * N1 (ties to the first written), or the sizes, e.g. fast=3,slow=7.",
    ),
]
N2Opt = Annotated[
    str | None,
    typer.Option("--n2", help="Red agents N2 (with --n1); sub-populations as for --n1."),
]
Mu0Opt = Annotated[
    str | None,
    typer.Option(
        "--mu0",
        help="Blue's initial mean field, e.g. x1=0.5,x2=0.5 (unnamed states get 0; default: "
        "the game's blue.initial), rounded to counts by largest remainder.",
    ),
]
Nu0Opt = Annotated[
    str | None,
    typer.Option(
        "--nu0",
        help="Red's initial mean field, e.g. y1=1 (default: the game's red.initial), rounded "
        "to counts by largest remainder.",
    ),
]
MaxStatesOpt = Annotated[
    int,
    typer.Option(
        "--max-states",
        help="Largest number of joint count states an exact computation may visit (evaluate "
        "--exact: every count vector; finite: those reachable at a decision time).",
    ),
]
ToleranceOpt = Annotated[
    float | None,
    typer.Option(
        "--tolerance",
        help="Infinite horizon: stop when the certified bound on |J - J*| is at most EPS "
        "(default: 1e-9).",
        metavar="EPS",
    ),
]


def _max_iterations(value: int | None) -> int | None:
    """``--max-iterations`` bounded as it is parsed, for every command that takes it (a
    positive 64-bit integer: :func:`mftg_cli.runtime.jobs.check_max_iterations`)."""
    if value is None:
        return None
    from ..runtime.jobs import check_max_iterations

    return check_max_iterations(value)


MaxIterationsOpt = Annotated[
    int | None,
    typer.Option(
        "--max-iterations",
        help="Infinite horizon: most full iterations (default: what plain value iteration needs "
        "from the tolerance and gamma, twice over).",
        metavar="N",
        callback=_max_iterations,
    ),
]
StepsOpt = Annotated[
    int | None,
    typer.Option(
        "--steps",
        help="Infinite horizon: steps of the max-min and min-max trajectories (default: 10).",
        metavar="K",
    ),
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Run on the dask.distributed scheduler at ADDRESS, e.g. tcp://HEAD:8786 "
        "(default: $MFTG_SCHEDULER, else in-process or local processes).",
        metavar="ADDRESS",
    ),
]
PoliciesOpt = Annotated[
    str,
    typer.Option(
        "--policies",
        help="Policy tables to keep: full (targets and local policies), targets (target "
        "mean fields only) or none (value tables only; enough for evaluate and gap).",
    ),
]
ResultArg = Annotated[Path, typer.Argument(help="Results file written by `mftg solve`.")]
PlotOpt = Annotated[
    Path | None,
    typer.Option("--plot", help="Also write the figure to PATH (.png, .svg or .pdf)."),
]


def print_report(
    as_json: bool, quiet: bool, to_json: Callable[[], object], text: Callable[[], None],
    written: list[Path],
) -> None:  # fmt: skip
    """What a command that writes files prints: with ``--json`` the report's ``to_json()``,
    with ``--quiet`` only the files ``written`` (one a line), else ``text()``, all on stdout;
    then, but with ``--quiet``, ``wrote PATH`` per file on stderr."""
    import json

    if as_json:
        out.print_json(json.dumps(to_json()))
    elif quiet:
        for path in written:
            out.print(str(path), highlight=False, markup=False)
        return
    else:
        text()
    for path in written:
        err.print(f"wrote {path}", highlight=False, markup=False)


def fail(problems: list[str] | str) -> None:
    """Raise a user error from CLI option checks."""
    raise UserError(problems)


def parse_int_list(
    text: str, option: str, minimum: int = 1, what: str = "whole number", example: str = "8,16,40"
) -> list[int]:
    """A comma list of integers, strictly: ``"8,16,40"`` -> ``[8, 16, 40]``.

    The one list grammar of the command line (``gap --n``, and the items of ``sweep``'s
    lists): :func:`mftg_cli.lists.parse_int_list`, which the core's ``gap`` shares. An empty
    item (``8,,16``, a trailing comma), an item that is not an integer, one below ``minimum``
    or a repeated one is a :class:`UserError` naming ``option`` and the text typed.
    """
    from ..lists import parse_int_list as parse

    return parse(text, option, minimum, what, example)


def _number_or_items(
    text: str | None, option: str, not_positive: str
) -> int | list[tuple[str, str, str, str]] | None:
    """``text`` (an option's value about agents): None for None; one whole number, refused
    below 1 with ``option: not_positive, not V``; else its comma-separated items as ``(item,
    key, "=", value)``, stripped (``eq`` empty where an item has no ``=``)."""
    if text is None:
        return None
    t = text.strip()
    if t.lstrip("+-").isdigit():
        v = int(t)
        if v <= 0:
            fail(f"{option}: {not_positive}, not {v}")
        return v
    items = []
    for item in t.split(","):
        key, eq, value = (x.strip() for x in item.strip().partition("="))
        items.append((item.strip(), key, eq, value))
    return items


def _check_whole(option: str, item: str, value: str) -> None:
    """Refuse an item's ``value`` that is not a whole number of agents."""
    if not value.lstrip("+-").isdigit():
        fail(f"{option}: invalid value: {value!r} is not a whole number of agents in {item!r}")


def parse_agents(text: str | None, option: str) -> int | dict[str, int] | None:
    """``--n1 10`` -> 10; ``--n1 fast=3,slow=7`` -> ``{"fast": 3, "slow": 7}`` (the sizes of a
    team's sub-populations, checked against the team later); each number at least 1."""
    parsed = _number_or_items(text, option, "must be at least 1 (each team needs an agent)")
    if not isinstance(parsed, list):
        return parsed
    out: dict[str, int] = {}
    for item, name, eq, value in parsed:
        if not eq or not name or not value:
            fail(f"{option}: invalid value: {item!r} is not a number of agents or "
                 "SUBPOPULATION=K (e.g. 10, or fast=3,slow=7)")  # fmt: skip
        _check_whole(option, item, value)
        if int(value) < 1:
            fail(f"{option}: {name}={value}: every sub-population needs at least one agent")
        if name in out:
            fail(f"{option}: {name} is given twice")
        out[name] = int(value)
    return out


def parse_total(text: str | None, option: str = "--n") -> int | dict[str, Any] | None:
    """``--n 20`` -> 20; ``--n blue.fast=3,blue.slow=7,red=6`` -> ``{"blue": {"fast": 3,
    "slow": 7}, "red": 6}`` (items ``TEAM=N`` or ``TEAM.SUBPOPULATION=K``, as
    ``--resolution``)."""
    parsed = _number_or_items(text, option, "must be a positive number of agents")
    if not isinstance(parsed, list):
        return parsed
    out: dict[str, Any] = {}
    for item, key, eq, value in parsed:
        team, dot, pop = key.partition(".")
        if not eq or not key or not value or (dot and not pop):
            fail(f"{option}: invalid value: {item!r} is not N or TEAM[.SUBPOPULATION]=K "
                 "(e.g. 20, or blue.fast=3,blue.slow=7,red=6)")  # fmt: skip
        if team not in ("blue", "red"):
            fail(f"{option}: {team!r} is not a team (blue or red) in {item!r}")
        _check_whole(option, item, value)
        if int(value) < 1:
            fail(f"{option}: {key}={value}: needs at least one agent")
        if dot:
            per = out.setdefault(team, {})
            if not isinstance(per, dict):
                fail(f"{option}: {team} is given its agents twice")
            if pop in per:
                fail(f"{option}: {key} is given twice")
            per[pop] = int(value)
        else:
            if team in out:
                fail(f"{option}: {team} is given its agents twice")
            out[team] = int(value)
    return out


def parse_timeout(seconds: float | None, option: str, default: float | None) -> float | None:
    """``--task-timeout SECONDS``: None gives ``default``; 0 means no limit; else positive and
    finite."""
    if seconds is None:
        return default
    if not math.isfinite(seconds) or seconds < 0:
        fail(f"{option}: must be a number of seconds (0 for no limit), not {seconds!r}")
    return None if seconds == 0 else float(seconds)


def parse_bytes(text: str | None, option: str) -> int | None:
    """``--max-memory 8G`` / ``512M`` / ``1.5GiB`` / plain bytes."""
    if text is None:
        return None
    units = {"": 1, "b": 1, "k": 1024, "m": 1024**2, "g": 1024**3, "t": 1024**4}
    t = text.strip().lower().removesuffix("ib").removesuffix("b")
    num, unit = (t[:-1], t[-1]) if t and t[-1] in "kmgt" else (t, "")
    try:
        value = float(num) * units[unit]
    except ValueError:
        fail(f"{option}: not a size: {text!r} (use e.g. 512M or 8G)")
    if not math.isfinite(value):
        fail(f"{option}: not a size: {text!r} (use e.g. 512M or 8G)")
    if value <= 0:
        fail(f"{option}: must be positive, not {text!r}")
    return int(value)
