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

from ._version import __version__ as __version__

if TYPE_CHECKING:  # `import X as X` marks a re-export
    from .api import ReachableSet as ReachableSet
    from .api import compile_game as compile_game
    from .api import evaluate as evaluate
    from .api import finite_value as finite_value
    from .api import gap_study as gap_study
    from .api import load_game as load_game
    from .api import one_step as one_step
    from .api import plot as plot
    from .api import plot_data as plot_data
    from .api import reachable_set as reachable_set
    from .api import read_solution as read_solution
    from .api import solve as solve
    from .api import sweep as sweep
    from .api import trajectory as trajectory
    from .api import value_at as value_at
    from .api import write_solution as write_solution
    from .coordinator.solution import Solution as Solution
    from .coordinator.solver import Step as Step
    from .errors import GameError as GameError
    from .errors import ResourceError as ResourceError
    from .errors import UserError as UserError
    from .finite.best_response import best_response as best_response
    from .finite.gap import GapReport as GapReport
    from .finite.rollouts import EvalResult as EvalResult
    from .finite.value import FiniteValue as FiniteValue
    from .game.compiled import CompiledGame as CompiledGame
    from .game.compiled import Team as Team
    from .linear_quadratic.model import LQGame as LQGame
    from .linear_quadratic.riccati import LinearStrategy as LinearStrategy
    from .linear_quadratic.riccati import LQSolution as LQSolution
    from .linear_quadratic.study import LQEvaluation as LQEvaluation
    from .plots.common import FigureData as FigureData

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
    "local_policy": ".api",
    "learn": ".api",
    "certify": ".api",
    "Certificate": ".certificates",
    "FigureData": ".plots.common",
    "best_response": ".finite.best_response",
    "CompiledGame": ".game.compiled",
    "Team": ".game.compiled",
    "Solution": ".coordinator.solution",
    "Step": ".coordinator.solver",
    "EvalResult": ".finite.rollouts",
    "GapReport": ".finite.gap",
    "FiniteValue": ".finite.value",
    "LQGame": ".linear_quadratic.model",
    "LQSolution": ".linear_quadratic.riccati",
    "LinearStrategy": ".linear_quadratic.riccati",
    "LQEvaluation": ".linear_quadratic.study",
    "UserError": ".errors",
    "GameError": ".errors",
    "ResourceError": ".errors",
}

#: every name of :data:`_WHERE` and the version, sorted
__all__ = sorted([*_WHERE, "__version__"])


def __getattr__(name: str) -> object:
    if name in _WHERE:
        value = getattr(import_module(_WHERE[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
