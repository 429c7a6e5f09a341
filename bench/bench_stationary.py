"""Benchmarks of the stationary solve (issue 17): discounted infinite-horizon games.

Each row is the best of ``repeat`` in-process solves after a warm-up (kernels compiled), at the
default tolerance 1e-9. ``first_over_later`` is the first full sweep's seconds (it computes the
reachable sets) over the slowest later full sweep's (the issue's target: at least 5). The solve
is deterministic, so every repeat runs the same sweeps on the same tables: each sweep's seconds
are its best over the repeats, as for the totals, which keeps a busy host's spikes out of the
ratio.

Run alone: ``.venv/bin/python bench/bench_stationary.py``.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mftg_cli.coordinator.solution import Solution  # noqa: E402
from mftg_cli.coordinator.solver import solve  # noqa: E402
from mftg_cli.game.compile import load_game  # noqa: E402

GAMES = ROOT / "games"
BGAMES = ROOT / "bench" / "games"

#: (key, game file, resolution, discount or None for the file's)
CASES = (
    ("example1_discounted_r200", GAMES / "example1_discounted.yaml", 200, None),
    ("example1_discounted_r500_g095", GAMES / "example1_discounted.yaml", 500, 0.95),
    ("three_state_coupled_discounted_r20", BGAMES / "three_state_coupled_discounted.yaml", 20,
     None),
)  # fmt: skip


def _one(
    path: Path, R: int, gamma: float | None, repeat: int
) -> tuple[float, Solution, np.ndarray]:
    """Best seconds of ``repeat`` solves, that solve, and every full sweep's best seconds."""
    game = load_game(path)
    if gamma is not None:
        game = dataclasses.replace(game, discount=gamma)
    solve(game, 2, 2)  # compile / load the kernels for this game's shapes
    best, sol = float("inf"), None
    sweeps: list[np.ndarray] = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        s = solve(game, R, R)
        dt = time.perf_counter() - t0
        assert s.convergence is not None
        sweeps.append(s.convergence.history[:, 3])
        if dt < best:
            best, sol = dt, s
    assert sol is not None
    assert all(len(h) == len(sweeps[0]) for h in sweeps)  # the same sweeps every time
    return best, sol, np.min(sweeps, axis=0)


def bench(repeat: int = 3) -> dict[str, float]:
    out: dict[str, float] = {}
    for key, path, R, gamma in CASES:
        seconds, sol, sweep_s = _one(path, R, gamma, repeat)
        conv = sol.convergence
        assert conv is not None and conv.error_bound <= 1e-9
        first = float(sweep_s[0])
        later = float(sweep_s[1:].max()) if len(sweep_s) > 1 else 0.0
        out[f"{key}_s"] = seconds
        out[f"{key}_iterations"] = conv.iterations
        out[f"{key}_evaluations"] = conv.evaluations
        out[f"{key}_first_s"] = first
        out[f"{key}_later_s"] = later
        out[f"{key}_first_over_later"] = first / max(later, 1e-9)
    return out


if __name__ == "__main__":
    for k, v in bench().items():
        print(f"{k}: {v:.4g}")
