"""Linear-quadratic teams (issue 30): the Riccati solve, the exact evaluation and Monte Carlo.

- solve: 10-dimensional states and controls of 5 per team (d = 20), T = 100 (target <= 1 s);
- exact evaluate of games/lq_pursuit.yaml at N = 10^6 (target <= 1 s);
- Monte Carlo of games/lq_pursuit.yaml with N = 1000 (500 + 500 agents), 1000 episodes of 30
  steps (target <= 10 s).

Best of 2 runs each, in-process. Run alone: ``.venv/bin/python bench/bench_lq.py`` (prints the
three numbers; ``bench/run.py`` adds them to the table).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mftg_cli.linear_quadratic import (  # noqa: E402
    exact_return,
    load_lq,
    make_game,
    monte_carlo,
    solve,
)
from mftg_cli.linear_quadratic.model import LQGame  # noqa: E402


def game_10d(T: int = 100) -> LQGame:
    """A random game with n1 = n2 = 10, p1 = p2 = 5: stable-ish dynamics, small couplings and
    mean rewards (so the mean game has a saddle point, as the solver checks)."""
    rng = np.random.default_rng(30)
    n, p = 10, 5

    def psd(k: int, s: float) -> np.ndarray:
        a = rng.normal(size=(k, k))
        return s * (a @ a.T / k + np.eye(k))

    def team() -> dict[str, object]:
        return {
            "A": 0.9 * np.eye(n) + 0.05 * rng.normal(size=(n, n)),
            "A_mean": 0.02 * rng.normal(size=(n, n)),
            "B": 0.3 * rng.normal(size=(n, p)),
            "coupling": 0.02 * rng.normal(size=(n, n)),
            "noise": psd(n, 0.01),
            "initial": {"mean": rng.normal(size=n), "covariance": psd(n, 0.1)},
            "state_cost": psd(n, 0.1),
            "control_cost": psd(p, 1.0),
            "terminal_cost": psd(n, 0.2),
        }

    M = 0.01 * rng.normal(size=(2 * n, 2 * n))
    return make_game(team(), team(), T, 0.99, mean_reward=M + M.T, name="lq_10d")


def _best(f: Callable[[], object], repeat: int = 2) -> float:
    f()  # warm-up (imports, BLAS threads)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def bench() -> dict[str, float]:
    big = game_10d()
    path = ROOT / "games" / "lq_pursuit.yaml"
    game = load_lq(path.read_text(), str(path))
    sol = solve(game)
    return {
        "lq_solve_10d_t100_s": _best(lambda: solve(big)),
        "lq_exact_n1e6_s": _best(lambda: exact_return(game, sol.blue, sol.red, 500_000,
                                                      500_000)),
        "lq_monte_carlo_n1000_s": _best(lambda: monte_carlo(game, sol.blue, sol.red, 500, 500,
                                                            1000, 0)),
    }  # fmt: skip


if __name__ == "__main__":
    for key, value in bench().items():
        print(f"{key}: {value:.3f} s")
