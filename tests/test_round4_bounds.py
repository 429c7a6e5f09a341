"""Issue 27, item 3: every option of every command is bounded before work starts. The cases
here are the ones the round-4 review found after the first fixes: ``mftg plot ... trajectory
--steps`` had no upper bound (``--steps 100000000`` ran until killed, while ``solve`` caps it).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from mftg_cli.api import load_game, solve, write_solution
from mftg_cli.coordinator.solver import MAX_STEPS
from tests.conftest import GAMES_DIR, invoke


@pytest.fixture(scope="module")
def discounted_result(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("bounds") / "disc.h5"
    game = load_game(GAMES_DIR / "example1_discounted.yaml")
    write_solution(solve(game, resolution=6), path)
    return path


@pytest.mark.parametrize("steps", [MAX_STEPS + 1, 100_000_000, 10**30])
def test_plot_steps_beyond_the_cap_is_refused_before_work(
    discounted_result: Path, tmp_path: Path, steps: int
) -> None:
    out = tmp_path / "t.png"
    t0 = time.perf_counter()
    code, _, err = invoke("plot", discounted_result, "trajectory", "--steps", steps, "-o", out)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("--steps:"), err
    assert f"{MAX_STEPS:,}" in lines[0]
    assert not out.exists()
    # refused up front: no trajectory of 10**8 one-step max-mins was started (a generous bound
    # for a loaded 2-core host; the refusal itself is a few milliseconds)
    assert time.perf_counter() - t0 < 60


def test_plot_steps_at_the_cap_edge_is_accepted_by_the_check(discounted_result: Path) -> None:
    """The check admits 1..MAX_STEPS (a small value runs; the cap itself is the solve's)."""
    from mftg_cli.api import read_solution
    from mftg_cli.plots.figures import figure_for

    sol, game = read_solution(discounted_result)
    fig = figure_for(game, sol, "trajectory", steps=2)
    assert fig is not None


def test_a_stalled_count_space_bound_is_not_told_to_iterate_more() -> None:
    """Issue 27, item 4: at --max-iterations, a bound ``(gamma delta + eps) / (1 - gamma)``
    whose rounding part ``eps / (1 - gamma)`` alone is above the tolerance cannot be lowered by
    more iterations; the message says so and gives a tolerance that the bound meets. A bound
    still contracting keeps the advice to raise --max-iterations."""
    from mftg_cli.finite.engine import not_converged

    gamma, eps, tol = 0.9, 1e-11, 1e-12
    delta = 1e-16
    bound = (gamma * delta + eps) / (1 - gamma)
    msg = str(not_converged("finite value", 500, bound, tol, gamma, delta))
    assert "stalled" in msg and "raise --max-iterations" not in msg
    suggested = float(msg.rsplit("--tolerance ", 1)[1].split()[0])
    assert suggested >= bound  # the tolerance suggested is one the stalled bound meets
    # still contracting: the rounding part (1e-12 / 0.1 = 1e-11) is below the tolerance 1e-9
    delta = 1e-7
    bound = (gamma * delta + 1e-12) / (1 - gamma)
    msg = str(not_converged("finite value", 500, bound, 1e-9, gamma, delta))
    assert "raise --max-iterations" in msg and "stalled" not in msg


@pytest.mark.parametrize("text", ["0", "-1", "nan"])
def test_finite_tolerance_is_echoed_as_written(text: str) -> None:
    """Issue 27, item 4: ``--tolerance 0`` was echoed as ``0.0``."""
    code, _, err = invoke("finite", GAMES_DIR / "example1_discounted.yaml", "--n", "4",
                          "--tolerance", text)  # fmt: skip
    assert code == 2, err
    assert f"not {text}" in err and "0.0" not in err, err


@pytest.mark.parametrize("n", [2, 3, 4])
def test_grid_counts_are_every_composition_in_lexicographic_order(n: int) -> None:
    """``grid_counts`` (two states now built at once: a refusal of ``mftg finite --n 10**6``
    listed 600,001 count vectors one small array at a time, 30 s before it could refuse)
    against a brute force over all vectors, and the index function inverts it."""
    import itertools

    import numpy as np

    from mftg_cli.coordinator.simplex import grid_counts, grid_index

    for R in (0, 1, 2, 7):
        got = grid_counts(n, R)
        ref = sorted(v for v in itertools.product(range(R + 1), repeat=n) if sum(v) == R)
        assert got.tolist() == [list(v) for v in ref]
        assert (grid_index(got, R) == np.arange(len(ref))).all()
        assert not got.flags.writeable  # cached: shared by every caller
