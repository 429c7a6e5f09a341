"""Linear-quadratic mean-field team games in closed form (issue 30; docs/game-format.md,
"Extension: linear-quadratic teams").

- :mod:`.model`: the game's matrices, read from a file and validated (``load_lq``, ``is_lq``);
- :mod:`.riccati`: the coordinator game's feedback saddle point (``solve``);
- :mod:`.finite`: exact returns, moments (for figures) and exact best responses with N1, N2
  agents, for any N;
- :mod:`.montecarlo`: Monte Carlo of the N-agent linear system.
"""

from .finite import BestResponse, Moments, best_response, exact_return, moments
from .model import LQGame, LQTeam, is_lq, load_lq, make_game
from .montecarlo import MonteCarlo, monte_carlo
from .riccati import LinearStrategy, LQSolution, solve

__all__ = [
    "BestResponse",
    "LQGame",
    "LQSolution",
    "LQTeam",
    "LinearStrategy",
    "Moments",
    "MonteCarlo",
    "best_response",
    "exact_return",
    "is_lq",
    "load_lq",
    "make_game",
    "moments",
    "monte_carlo",
    "solve",
]
