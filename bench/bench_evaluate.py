"""Benchmark of `mftg evaluate` (issue 4): finite-population rollouts by counts.

- ``evaluate_example1_s``: 10^5 episodes of Example 1 (games/example1.yaml, solved at its
  resolution) at N = 10^4 (N1 = 6000, N2 = 4000) with the default strategies, Blue maxmin
  against Red minmax: every distinct empirical pair gets its own one-step max-min / min-max
  (``one_step_batch``, cached per (t, count pair)). Target: at most 10 s on 2 cores.
- ``evaluate_uniform_n1e2_s`` / ``evaluate_uniform_n1e6_s``: the same episodes with uniform
  strategies at N = 10^2 and N = 10^6: the cost of a step does not depend on N.

Run: ``.venv/bin/python bench/bench_evaluate.py`` (prints the numbers as JSON).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from mftg_cli.coordinator.solver import solve
from mftg_cli.finite.rollouts import evaluate
from mftg_cli.finite.teamspace import split_population
from mftg_cli.game.compile import load_game

GAME = Path(__file__).resolve().parent.parent / "games" / "example1.yaml"
EPISODES = 100_000


def bench() -> dict[str, float]:
    """Seconds (and counts) of the evaluate benchmarks; the solve is timed separately."""
    game = load_game(GAME)
    rb, rr = game.default_resolution or (100, 100)
    t0 = time.perf_counter()
    sol = solve(game, rb, rr)
    solve_s = time.perf_counter() - t0

    n1, n2 = split_population(game.rho, 10_000)
    t0 = time.perf_counter()
    res = evaluate(game, sol, n1, n2, "maxmin", "minmax", episodes=EPISODES, seed=0)
    main_s = time.perf_counter() - t0

    out = {
        "evaluate_example1_s": main_s,
        "evaluate_example1_one_step_calls": float(res.one_step_calls),
        "evaluate_example1_mean": res.mean,
        "evaluate_example1_solve_s": solve_s,
    }
    for n in (10**2, 10**6):
        m1, m2 = split_population(game.rho, n)
        t0 = time.perf_counter()
        evaluate(game, sol, m1, m2, "uniform", "uniform", episodes=EPISODES, seed=0)
        out[f"evaluate_uniform_n1e{len(str(n)) - 1}_s"] = time.perf_counter() - t0
    return out


if __name__ == "__main__":
    print(json.dumps(bench(), indent=2))
