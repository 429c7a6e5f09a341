"""The finite-population computations whose numbers ``tests/data/finite_equivalence.npz`` pins
(see tests/test_finite_equivalence.py): exact evaluation, both exact best responses and the
three finite values, on random small games (tests/randgames.py, tests/test_finite_value.py's
rough games), the shipped Examples 1 and 2, and the coordinator strategies of a solved random
game.

``python -m tests.finite_cases`` regenerates the fixture. It was generated ONCE from the
pre-engine code (commit 49b2e55: ``finite/rollouts.py`` forward law propagation,
``finite/best_response.py`` Fourier-domain DP, ``finite/value.py`` backward induction) before
the three became one count-space engine (``finite/engine.py``, issue 17), and must not be
regenerated to make a changed engine pass.

Each case is ``(what, game spec, n1, n2, extra)``; its arrays go under ``name/...``:

- ``eval``: ``value`` and ``support`` of ``rollouts.exact_expectation`` for two fixed strategies
  (random per-step local policies, seeded), or the coordinator's ``maxmin`` vs ``minmax``;
- ``br``: ``value`` and the tables ``values`` ``(T + 1, C_opp, C_own)`` (NaN where unreachable)
  and ``allocations`` ``(T, C_opp, C_own, S, A)`` (-1 there) of ``best_response``;
- ``fv``: the three values, the tables ``values`` ``(3, T + 1, C1, C2)``, the first allocations
  and the number of LPs of ``finite_value``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mftg_cli.coordinator.solution import Solution
from mftg_cli.coordinator.solver import solve
from mftg_cli.finite.best_response import best_response
from mftg_cli.finite.rollouts import exact_expectation
from mftg_cli.finite.strategies import FixedStrategy, Strategy, make_strategy
from mftg_cli.finite.value import finite_value
from mftg_cli.game.compile import load_game
from mftg_cli.game.compiled import CompiledGame
from tests.randgames import random_game

ROOT = Path(__file__).resolve().parent.parent
FIXTURE = ROOT / "tests" / "data" / "finite_equivalence.npz"

#: name -> (what, game spec, n1, n2, strategy seed or "coord", side for br)
CASES: dict[str, tuple[str, str, int, int, str]] = {
    # exact evaluation of fixed strategies
    "eval_r22_s0": ("eval", "rand:0:2:2:2:2:2", 3, 4, "fixed:1"),
    "eval_r32_s1": ("eval", "rand:1:3:2:2:3:3", 3, 2, "fixed:2"),
    "eval_r23_s2": ("eval", "rand:2:2:3:3:2:2:restrict", 2, 3, "fixed:3"),
    "eval_rough_s3": ("eval", "rough:3:3", 4, 3, "fixed:4"),
    "eval_ex1": ("eval", "example1", 6, 4, "fixed:5"),
    "eval_coord": ("eval", "solved:5", 3, 3, "coord"),
    # exact best responses
    "br_r22_s0_red": ("br", "rand:0:2:2:2:2:2", 3, 4, "red"),
    "br_r22_s0_blue": ("br", "rand:0:2:2:2:2:2", 3, 4, "blue"),
    "br_r32_s1_red": ("br", "rand:1:3:2:2:3:3", 3, 2, "red"),
    "br_r23_s2_blue": ("br", "rand:2:2:3:3:2:2:restrict", 2, 3, "blue"),
    "br_rough_s4_red": ("br", "rough:4:3", 3, 4, "red"),
    "br_ex2_red": ("br", "example2", 6, 10, "red"),
    "br_ex1_blue": ("br", "example1", 12, 8, "blue"),
    "br_coord_red": ("br", "solved:5", 3, 3, "red"),
    "br_coord_blue": ("br", "solved:5", 3, 3, "blue"),
    # the finite game's three values
    "fv_r22_s0": ("fv", "rand:0:2:2:2:2:2", 3, 2, ""),
    "fv_r32_s1": ("fv", "rand:1:3:2:2:3:2", 2, 2, ""),
    "fv_r23_s2": ("fv", "rand:2:2:3:3:2:2:restrict", 2, 2, ""),
    "fv_rough_s1": ("fv", "rough:1:2", 3, 2, ""),
    "fv_rough_s3": ("fv", "rough:3:3", 2, 3, ""),
    "fv_rough_s6": ("fv", "rough:6:2", 4, 3, ""),
    "fv_ex1": ("fv", "example1", 12, 8, ""),
    "fv_ex2": ("fv", "example2", 3, 5, ""),
}


def rough_game(seed: int, horizon: int = 2) -> CompiledGame:
    """tests/test_finite_value.py's rough game (stage games often without a pure saddle)."""
    from tests.test_finite_value import rough_game as rough

    return rough(seed, horizon)


def game_of(spec: str) -> CompiledGame:
    kind, *rest = spec.split(":")
    if kind in ("example1", "example2"):
        return load_game(ROOT / "games" / f"{kind}.yaml")
    if kind == "rough":
        return rough_game(int(rest[0]), int(rest[1]))
    if kind == "solved":
        return random_game(int(rest[0]), horizon=2)
    seed, nx, nu_, ny, nv, T, *flags = rest
    return random_game(int(seed), int(nx), int(nu_), int(ny), int(nv), horizon=int(T),
                       restrict_actions="restrict" in flags)  # fmt: skip


def _fixed(game: CompiledGame, side: str, seed: int) -> FixedStrategy:
    team = game.blue if side == "blue" else game.red
    assert game.horizon is not None
    rng = np.random.default_rng(seed)
    pol = rng.random((game.horizon, team.n_states, team.n_actions)) * team.available
    pol /= pol.sum(axis=-1, keepdims=True)
    return FixedStrategy(f"fixed{seed}", side, pol)


_SOLVED: dict[str, Solution] = {}


def _solution(spec: str, game: CompiledGame) -> Solution:
    if spec not in _SOLVED:
        _SOLVED[spec] = solve(game, 8, 8)
    return _SOLVED[spec]


def compute_case(name: str) -> dict[str, np.ndarray]:
    what, spec, n1, n2, extra = CASES[name]
    game = game_of(spec)
    out: dict[str, Any] = {}
    if what == "eval":
        if extra == "coord":
            sol = _solution(spec, game)
            blue: Strategy = make_strategy("maxmin", "blue", game, sol)
            red: Strategy = make_strategy("minmax", "red", game, sol)
        else:
            seed = int(extra.split(":")[1])
            blue, red = _fixed(game, "blue", seed), _fixed(game, "red", seed + 100)
        k0 = _counts(game.blue.initial, n1)
        l0 = _counts(game.red.initial, n2)
        value, support = exact_expectation(game, blue, red, k0, l0)
        out["value"], out["support"] = value, support
    elif what == "br":
        side = extra
        if spec.startswith("solved"):
            opponent: Any = _solution(spec, game)
        else:
            other = "red" if side == "blue" else "blue"
            opponent = _fixed(game, other, 7)
        res = best_response(game, opponent, side, n1, n2)
        out["value"] = res.value
        out["values"] = np.stack(res.values)
        out["allocations"] = np.stack(res.allocations)
        out["reachable"] = np.array(res.reachable)
    else:
        fv = finite_value(game, n1, n2)
        out["value"] = np.array([fv.pure_lower, fv.value, fv.pure_upper])
        out["values"] = fv.values
        out["blue_first"], out["red_first"] = fv.blue_first, fv.red_first
        out["lps"] = fv.lps
        out["reachable"] = np.array(fv.reachable)
    return {k: np.asarray(v) for k, v in out.items()}


def _counts(p: np.ndarray | None, n: int) -> np.ndarray:
    from mftg_cli.finite.counts import round_to_counts

    assert p is not None
    return round_to_counts(p, n)


def main() -> None:
    data = {f"{name}/{k}": v for name in CASES for k, v in compute_case(name).items()}
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(FIXTURE, **data)
    print(FIXTURE, FIXTURE.stat().st_size)


if __name__ == "__main__":
    main()
