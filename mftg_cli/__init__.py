"""mftg: zero-sum mean-field team games, solved by dynamic programming over reachable sets.

The documented entry point for scripts and notebooks::

    import mftg_cli as mftg
    game = mftg.load_game("games/example1.yaml")
    sol = mftg.solve(game, resolution=100)
    step = mftg.one_step(game, sol, t=0, mu=[0.96, 0.04], nu=[0.04, 0.96], kind="lower")

Subpackages follow the paper's layers (arrows point one way: finite -> coordinator -> game):
:mod:`~mftg_cli.game` (the game file and its compiled kernels), :mod:`~mftg_cli.coordinator`
(the infinite-population coordinator game: grids, reachable sets, DP, policies),
:mod:`~mftg_cli.finite` (finite populations: counts, strategies, rollouts, best response, gap),
:mod:`~mftg_cli.runtime` (results file, outputs, interrupts, jobs), :mod:`~mftg_cli.plots`
(figures) and :mod:`~mftg_cli.cli` (the ``mftg`` command). The names below are imported on
first use, so ``mftg --help`` does not pay for numba.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

from ._version import __version__

if TYPE_CHECKING:
    from .api import (
        ReachableSet,
        compile_game,
        evaluate,
        finite_value,
        gap_study,
        load_game,
        one_step,
        plot,
        plot_data,
        reachable_set,
        read_solution,
        solve,
        sweep,
        trajectory,
        value_at,
        write_solution,
    )
    from .coordinator.solution import Solution
    from .coordinator.solver import Step
    from .errors import GameError, ResourceError, UserError
    from .finite.best_response import best_response
    from .finite.gap import GapReport
    from .finite.rollouts import EvalResult
    from .finite.value import FiniteValue
    from .game.compiled import CompiledGame, Team
    from .plots.common import FigureData

#: public name -> module that defines it
_WHERE = {
    "load_game": ".api",
    "compile_game": ".api",
    "solve": ".api",
    "sweep": ".api",
    "write_solution": ".api",
    "read_solution": ".api",
    "one_step": ".api",
    "trajectory": ".api",
    "evaluate": ".api",
    "finite_value": ".api",
    "gap_study": ".api",
    "value_at": ".api",
    "reachable_set": ".api",
    "ReachableSet": ".api",
    "plot": ".api",
    "plot_data": ".api",
    "FigureData": ".plots.common",
    "best_response": ".finite.best_response",
    "CompiledGame": ".game.compiled",
    "Team": ".game.compiled",
    "Solution": ".coordinator.solution",
    "Step": ".coordinator.solver",
    "EvalResult": ".finite.rollouts",
    "GapReport": ".finite.gap",
    "FiniteValue": ".finite.value",
    "UserError": ".errors",
    "GameError": ".errors",
    "ResourceError": ".errors",
}

__all__ = [
    "CompiledGame",
    "EvalResult",
    "FigureData",
    "FiniteValue",
    "GameError",
    "GapReport",
    "ReachableSet",
    "ResourceError",
    "Solution",
    "Step",
    "Team",
    "UserError",
    "__version__",
    "best_response",
    "compile_game",
    "evaluate",
    "finite_value",
    "gap_study",
    "load_game",
    "one_step",
    "plot",
    "plot_data",
    "reachable_set",
    "read_solution",
    "solve",
    "sweep",
    "trajectory",
    "value_at",
    "write_solution",
]


def __getattr__(name: str) -> object:
    if name in _WHERE:
        value = getattr(import_module(_WHERE[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
