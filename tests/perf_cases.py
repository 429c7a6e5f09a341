"""The solves whose tables ``tests/data/perf_equivalence.npz`` pins (see
tests/test_perf_equivalence.py): the bench 3-state coupled game at R = 12 and random coupled
2- and 3-state games (tests/randgames.py). ``python -m tests.perf_cases`` regenerates the
fixture; it was generated ONCE from the solver before the issue-13 3-state speed-up (commit
01d4c62) and must not be regenerated to make a changed solver pass."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from mftg_cli.coordinator.solution import Solution
from mftg_cli.coordinator.solver import solve
from mftg_cli.game.compile import load_game
from mftg_cli.game.compiled import CompiledGame
from tests.randgames import random_game

ROOT = Path(__file__).resolve().parent.parent
FIXTURE = ROOT / "tests" / "data" / "perf_equivalence.npz"

#: name -> (game factory, resolution blue, resolution red)
CASES: dict[str, tuple[str, int, int]] = {
    "bench3_r12": ("bench", 12, 12),
    "rand3_s1_r7": ("rand:1:3:3:3:3", 7, 7),
    "rand3_s2_r6x8": ("rand:2:3:2:3:3", 6, 8),
    "rand3_s3_r9": ("rand:3:3:3:3:2", 9, 9),
    "rand32_s4_r8x20": ("rand:4:3:3:2:2", 8, 20),
    "rand2_s5_r30": ("rand:5:2:3:2:3", 30, 30),
    "rand2_s6_r25x17": ("rand:6:2:2:2:2", 25, 17),
    # rewards rounded to 0.5: many equal values, so the tie rule decides the policies
    "ties3_s7_r8": ("rand:7:3:3:3:3:ties", 8, 8),
    "ties2_s8_r16": ("rand:8:2:2:2:3:ties", 16, 16),
}


def game_of(spec: str) -> CompiledGame:
    if spec == "bench":
        return load_game(ROOT / "bench" / "games" / "three_state_coupled.yaml")
    _, seed, nx, nu_, ny, nv, *ties = spec.split(":")
    game = random_game(int(seed), int(nx), int(nu_), int(ny), int(nv), horizon=2, coupled=True)
    if ties:
        fn = game.reward_fn
        game = replace(game, reward_fn=lambda t, mu, nu: np.round(2 * fn(t, mu, nu)) / 2)
    return game


def tables(sol: Solution) -> dict[str, np.ndarray]:
    """Every table a solve produces: values, and each policy's targets and local policies."""
    out = {"lower": sol.lower, "upper": sol.upper}
    for name, tab in sol.policies.items():
        out[f"{name}.target"] = tab.target
        assert tab.local is not None
        out[f"{name}.local"] = tab.local
    return out


def solve_case(name: str) -> dict[str, np.ndarray]:
    spec, rb, rr = CASES[name]
    return tables(solve(game_of(spec), rb, rr))


def main() -> None:
    data = {f"{name}/{k}": v for name in CASES for k, v in solve_case(name).items()}
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(FIXTURE, **data)
    print(FIXTURE, FIXTURE.stat().st_size)


if __name__ == "__main__":
    main()
