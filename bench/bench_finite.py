"""Benchmark of `mftg finite` and `mftg gap --reference finite` (issue 12).

- ``finite_example1_n40_s``: the finite game's three values in Example 1 at N = 40 (24 Blue,
  16 Red agents; 425 joint count states at t = 1 and 2, up to 169 x 81 allocations per state,
  one LP). Target: under 10 s.
- ``gap_finite_example2_s``: ``mftg gap --reference finite`` on Example 2 (solved at its
  resolution, solve not timed) for N = 8, 16, 40, 80, Blue's side: every row against J^{N*}.
  Target: under 60 s. ``gap_finite_example2_rows``: rows measured against the finite value (4).
- ``finite_example1_discounted_n20_s`` (issue 17): the three values of the discounted infinite
  horizon (games/example1_discounted.yaml, gamma = 0.9) at N = 20 (12 Blue, 8 Red agents; a
  closed set of 117 joint count states), certified to 1e-9, in-process; the target (<= 10 s) is
  on the command, timed by bench/run.py. ``..._iterations``: the full backups it took.
- ``best_response_example1_discounted_n20_s``: Red's stationary best response to Blue's uniform
  policy there, certified to 1e-9.

Run: ``.venv/bin/python bench/bench_finite.py``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from mftg_cli.coordinator.solver import solve
from mftg_cli.finite.best_response import best_response
from mftg_cli.finite.gap import gap_study
from mftg_cli.finite.strategies import make_strategy
from mftg_cli.finite.value import finite_value
from mftg_cli.game.compile import load_game

GAMES = Path(__file__).resolve().parent.parent / "games"


def bench(repeat: int = 2) -> dict[str, float]:
    """Seconds of the finite-value benchmarks, best of ``repeat`` (see the module docstring)."""
    out: dict[str, float] = {}
    ex1 = load_game(GAMES / "example1.yaml")
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        finite_value(ex1, 24, 16)
        best = min(best, time.perf_counter() - t0)
    out["finite_example1_n40_s"] = best

    ex2 = load_game(GAMES / "example2.yaml")
    rb, rr = ex2.default_resolution or (100, 100)
    sol2 = solve(ex2, rb, rr)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        rep = gap_study(ex2, sol2, [8, 16, 40, 80], reference="finite")
        best = min(best, time.perf_counter() - t0)
    out["gap_finite_example2_s"] = best
    out["gap_finite_example2_rows"] = float(
        sum(1 for r in rep.rows if r.reference_kind == "finite")
    )

    disc = load_game(GAMES / "example1_discounted.yaml")
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fv = finite_value(disc, 12, 8)
        best = min(best, time.perf_counter() - t0)
    out["finite_example1_discounted_n20_s"] = best
    out["finite_example1_discounted_n20_iterations"] = float(fv.iterations or 0)
    uniform = make_strategy("uniform", "blue", disc, None)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        best_response(disc, uniform, "red", 12, 8)
        best = min(best, time.perf_counter() - t0)
    out["best_response_example1_discounted_n20_s"] = best
    return out


if __name__ == "__main__":
    print(json.dumps(bench(), indent=2))
