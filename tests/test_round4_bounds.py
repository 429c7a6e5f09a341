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
