"""``mftg learn``'s job: train both teams' strategies (:mod:`mftg_cli.learned.training`),
certify them (:mod:`mftg_cli.certificates`: exact on a grid where the best-responder's side fits
one, a search bound elsewhere), and write the learned results file."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..certificates import certify_pair
from ..errors import UserError
from ..finite.strategies import learned_strategy
from ..game.compiled import CompiledGame
from ..learned.solution import LearnedSolution
from ..learned.training import (
    LearnOptions,
    LearnProgress,
    default_iterations,
    learn,
    sized_options,
)

#: the default wall-clock cap (seconds): the issue's 20 minutes for games of more than 8
#: states in all, 10 minutes below
BUDGET_LARGE, BUDGET_SMALL = 1200.0, 600.0


def default_output(game: CompiledGame) -> Path:
    """``results/<name>-learned.h5``."""
    return Path("results") / f"{game.name}-learned.h5"


def default_budget(game: CompiledGame) -> float:
    return BUDGET_LARGE if game.blue.n_states + game.red.n_states > 8 else BUDGET_SMALL


def learn_options(game: CompiledGame, *, iterations: int | None = None, seed: int = 0,
                  budget: float | None = None, **more: Any) -> LearnOptions:  # fmt: skip
    """The options of a learn run: ``iterations`` default sized to the game
    (:func:`~mftg_cli.learned.training.default_iterations`), ``budget`` default
    :func:`default_budget`, the rest sized to it
    (:func:`~mftg_cli.learned.training.sized_options`) unless given, ``scale`` (the soft
    minimum's unit) the return's range
    (:func:`~mftg_cli.certificates.dynamics.return_range`)."""
    if seed < 0:
        raise UserError(f"--seed: must be a non-negative integer, not {seed}")
    if budget is not None and not budget > 0:
        raise UserError(f"--budget: must be a positive number of seconds, not {budget}")
    it = default_iterations(game) if iterations is None else iterations
    if it < 1:
        raise UserError(f"--iterations: must be at least 1, not {it}")
    from ..certificates.dynamics import return_range

    more = {**sized_options(game), **more}
    more.setdefault("scale", return_range(game))
    return LearnOptions(iterations=it, seed=seed,
                        budget=default_budget(game) if budget is None else budget, **more)


def certify_learned(
    game: CompiledGame, sol: LearnedSolution,
    progress: Callable[[str, int, int], None] | None = None, **options: Any,
) -> dict[str, Any]:  # fmt: skip
    """Both learned strategies' certificates from the game's initial pair (``method`` auto:
    the grid where it fits at the game's resolution, else the search, which also starts from
    the other team's learned strategy: trained to exploit, a strong response to begin with),
    as JSON; stored in ``sol.certificates``."""
    assert game.blue.initial is not None and game.red.initial is not None
    strategies: dict[str, Any] = {s: learned_strategy(sol, s) for s in ("blue", "red")}
    warm = {"blue": [strategies["red"]], "red": [strategies["blue"]]}
    rep = certify_pair(game, strategies, game.blue.initial, game.red.initial,
                       progress=progress, warm=warm, **options)  # fmt: skip
    sol.certificates = rep.to_json()
    return sol.certificates


def run_learn(
    game: CompiledGame, options: LearnOptions, output: Path, *, certify: bool = True,
    progress: LearnProgress | None = None,
    certify_progress: Callable[[str, int, int], None] | None = None,
) -> LearnedSolution:  # fmt: skip
    """Train, certify (unless ``certify=False``) and write ``output`` atomically."""
    from .results_file import write_learned_solution

    for team in (game.blue, game.red):
        if team.initial is None:
            raise UserError(f"{team.name}.initial: learn needs the game's initial mean fields")
    sol = learn(game, options, progress)
    if certify:
        certify_learned(game, sol, certify_progress)
    write_learned_solution(sol, game, output)
    return sol
