"""Issue 10: the cost of reading a results file as untrusted input (every check of
``runtime/results_file.py``: attributes, hash, sizes, shapes, grids, finite tables).

``bench()`` solves Example 1 at R = 500, writes it, and times ``read_solution`` (every table,
as the Python API reads by default), ``read_solution(load_policies=False)`` (the read of
``mftg evaluate``/``gap``/``finite``/``plot``: the value tables, the policy tables' layout only)
and ``describe`` (``mftg inspect``, which reads every table to check it), best of 3 in-process,
plus the share of the full read spent in the content checks.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from mftg_cli.coordinator.solver import solve
from mftg_cli.game.compile import load_game
from mftg_cli.runtime import results_file as rf

ROOT = Path(__file__).resolve().parent.parent


def _best(fn: object, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        best = min(best, time.perf_counter() - t0)
    return best


def bench() -> dict[str, float]:
    game = load_game(ROOT / "games" / "example1.yaml")
    sol = solve(game, 500, 500)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ex1.h5"
        rf.write_solution(sol, game, path)
        rf.read_solution(path)
        read = _best(lambda: rf.read_solution(path))
        read_values = _best(lambda: rf.read_solution(path, load_policies=False))
        describe = _best(lambda: rf.describe(path))
        back, _ = rf.read_solution(path)
    T, X, Y = game.horizon, game.blue.n_states, game.red.n_states
    specs = rf.table_specs(X, 2, Y, 2, T, back.lower.shape[1], back.lower.shape[2])
    tables = {"grid/blue": back.grid_blue, "grid/red": back.grid_red,
              "values/lower": back.lower, "values/upper": back.upper}  # fmt: skip
    for name, pol in back.policies.items():
        tables[f"policies/{name}/target"], tables[f"policies/{name}/local"] = pol.target, pol.local
    grids: dict[str, rf.Factors] = {"blue": [(X, 500)], "red": [(Y, 500)]}
    bound = rf.value_bound(T, game.discount)

    def checks() -> None:
        for spec in specs:
            data = np.asarray(tables[spec.name])
            assert rf._check_contents(spec, data, grids, bound, path) is None

    return {
        "read_example1_r500_s": read,
        "read_values_example1_r500_s": read_values,
        "describe_example1_r500_s": describe,
        "read_checks_example1_r500_s": _best(checks),
    }


if __name__ == "__main__":
    for k, v in bench().items():
        print(f"{k}: {v:.3f} s")
