"""The ``mftg`` command line: thin typer wrappers over plain functions.

Exit codes: 0 success, 2 invalid input (game files, options, results files), 1 internal error,
130 interrupted. A user mistake never shows a traceback unless ``--debug`` is given.
Every command's work is done by a plain function elsewhere; here we parse options and render.
"""

from __future__ import annotations

import sys
import traceback
from pathlib import Path
from typing import Annotated

import click
import typer
from rich.console import Console
from typer.core import TyperGroup

from .errors import UserError

_STATE = {"debug": False}


class _Group(TyperGroup):
    """Maps exceptions to exit codes, for the console script and CliRunner alike."""

    def invoke(self, ctx: click.Context) -> object:
        try:
            return super().invoke(ctx)
        except (click.ClickException, click.exceptions.Exit, click.Abort):
            raise
        except UserError as e:
            if _STATE["debug"]:
                traceback.print_exc()
            for line in e.problems:
                click.echo(line, err=True)
            ctx.exit(2)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            ctx.exit(130)
        except Exception as e:  # noqa: BLE001 - the one place internal errors become exit code 1
            if _STATE["debug"]:
                traceback.print_exc()
            else:
                click.echo(
                    f"internal error: {type(e).__name__}: {e} (run with --debug for a traceback)",
                    err=True,
                )
            ctx.exit(1)
        return None


app = typer.Typer(
    cls=_Group,
    add_completion=False,
    no_args_is_help=True,
    help="Zero-sum mean-field team games: solve the coordinator game, roll out finite teams, "
    "and measure the suboptimality gap.",
    context_settings={"help_option_names": ["-h", "--help"]},
)

out = Console()
err = Console(stderr=True)


@app.callback()
def _root(
    debug: Annotated[
        bool, typer.Option("--debug", help="Show tracebacks for errors (for bug reports).")
    ] = False,
) -> None:
    _STATE["debug"] = debug


def fail(problems: list[str] | str) -> None:
    """Raise a user error from CLI option checks."""
    raise UserError(problems)


# --------------------------------------------------------------------------- validate
@app.command()
def validate(
    game: Annotated[Path, typer.Argument(help="Game file (YAML), see docs/game-format.md.")],
) -> None:
    """Check a game file and print a summary of the game (or one line per problem, exit 2)."""
    from .compile import load_game
    from .summary import game_summary

    g = load_game(game)
    # The summary is plain text: state lists like [x1, x2] must not be read as rich markup.
    out.print(game_summary(g), markup=False, highlight=False, soft_wrap=True)


# --------------------------------------------------------------------------- solve
# (added by the solver work)


# --------------------------------------------------------------------------- evaluate
# (added by the rollouts work)


# --------------------------------------------------------------------------- gap
# (added by the gap work)


# --------------------------------------------------------------------------- inspect
# (added by the reliability work)


def main() -> None:
    """Console-script entry point."""
    app(prog_name="mftg")


if __name__ == "__main__":  # pragma: no cover
    main()
