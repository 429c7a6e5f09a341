"""``mftg validate GAME``: check a game file and print its summary."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .app import app, out


@app.command(
    short_help="Check a game file and print a summary (or one line per problem, exit 2).",
)
def validate(
    game: Annotated[Path, typer.Argument(help="Game file (YAML), see docs/game-format.md.")],
) -> None:
    """Check a game file and print a summary of the game (or one line per problem, exit 2)."""
    from ..game.compile import load_game
    from ..runtime.summary import game_summary
    from .linear_quadratic import is_lq_game_file, lq_validate

    if is_lq_game_file(game):
        lq_validate(game)
        return
    g = load_game(game)
    # The summary is plain text: state lists like [x1, x2] must not be read as rich markup.
    out.print(game_summary(g), markup=False, highlight=False, soft_wrap=True)
