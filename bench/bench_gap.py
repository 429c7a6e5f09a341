"""Benchmark of `mftg gap` (issue 5): the suboptimality study and the exact best response.

- ``gap_example2_sweep_s``: the default 7-point sweep N = 8, 16, 40, 80, 160, 400, 800 on
  Example 2 (games/example2.yaml, solved at its resolution), Blue's side: Blue's maxmin against
  Red's minmax, response and exact best response at every N (rollouts exact up to the default
  20,000 joint count states, Monte Carlo with 10^4 episodes above; the best response is exact at
  every N since only a few states are reachable at decision times). Target: under 60 s.
- ``gap_example2_slope``: the fitted log-log slope of that sweep (paper: -0.5 or steeper).
- ``best_response_example1_n40_s``: Red's exact best response to Blue's maxmin in Example 1
  at N = 40 (N1 = 24, N2 = 16; 425 joint count states), including Blue's one-step max-min at
  every reachable state. Target: under 60 s. ``..._blue_n40_s``: Blue's best response to Red's
  minmax, the mirror.
- ``best_response_example2_n800_s``: Red's best response to Blue's maxmin at N = 800
  (N1 = 300, N2 = 500) alone.

The solves are timed separately (``*_solve_s``). Run: ``.venv/bin/python bench/bench_gap.py``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from mftg_cli.coordinator.solver import solve
from mftg_cli.finite.best_response import best_response
from mftg_cli.finite.gap import DEFAULT_NS, gap_study
from mftg_cli.finite.strategies import StepCache, make_strategy
from mftg_cli.game.compile import load_game

GAMES = Path(__file__).resolve().parent.parent / "games"


def bench() -> dict[str, float]:
    """Seconds of the gap benchmarks (see the module docstring)."""
    out: dict[str, float] = {}
    ex2 = load_game(GAMES / "example2.yaml")
    rb, rr = ex2.default_resolution or (100, 100)
    t0 = time.perf_counter()
    sol2 = solve(ex2, rb, rr)
    out["gap_example2_solve_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    rep = gap_study(ex2, sol2, DEFAULT_NS)
    out["gap_example2_sweep_s"] = time.perf_counter() - t0
    slope = rep.slopes["blue"][0]
    out["gap_example2_slope"] = float("nan") if slope is None else slope
    out["gap_example2_best_response_rows"] = float(
        sum(1 for r in rep.rows if "best-response" in r.values)
    )

    t0 = time.perf_counter()
    blue = make_strategy("maxmin", "blue", ex2, sol2, cache=StepCache(ex2, sol2))
    best_response(ex2, blue, "red", 300, 500)
    out["best_response_example2_n800_s"] = time.perf_counter() - t0

    ex1 = load_game(GAMES / "example1.yaml")
    rb, rr = ex1.default_resolution or (100, 100)
    t0 = time.perf_counter()
    sol1 = solve(ex1, rb, rr)
    out["best_response_example1_solve_s"] = time.perf_counter() - t0
    for side, deployed, other in (("red", "maxmin", "blue"), ("blue", "minmax", "red")):
        t0 = time.perf_counter()
        strat = make_strategy(deployed, other, ex1, sol1, cache=StepCache(ex1, sol1))
        best_response(ex1, strat, side, 24, 16)
        key = (
            "best_response_example1_n40_s" if side == "red" else "best_response_example1_blue_n40_s"
        )
        out[key] = time.perf_counter() - t0
    return out


if __name__ == "__main__":
    print(json.dumps(bench(), indent=2))
