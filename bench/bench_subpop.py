"""Benchmarks of teams of several sub-populations (issue 18).

Each row is the best of ``repeat`` in-process solves (both tables, every ``t``, all four
policies) after a warm-up that compiles the kernels. The bench game has two 2-state
sub-populations per team with 3 actions each and mean-field-coupled kernels: a 4-dimensional
pair grid, as a 3-state game's, with 441 x 441 pairs at R = 20 (a 3-state game has 231 x 231).

Run alone: ``.venv/bin/python bench/bench_subpop.py``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mftg_cli.coordinator.solver import solve  # noqa: E402
from mftg_cli.game.compile import load_game  # noqa: E402

BGAMES = ROOT / "bench" / "games"


def _best(path: Path, R: int, repeat: int) -> float:
    game = load_game(path)
    solve(game, 2, 2)  # compile / load the kernels for this game's shapes
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        solve(game, R, R)
        best = min(best, time.perf_counter() - t0)
    return best


def bench(repeat: int = 2) -> dict[str, float]:
    return {"two_by_two_coupled_r20_s": _best(BGAMES / "two_by_two_coupled.yaml", 20, repeat)}


if __name__ == "__main__":
    for key, value in bench().items():
        print(f"{key}: {value:.3f}")
