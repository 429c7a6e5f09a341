"""The fast coupled solve is bit-for-bit the solver it replaced (issue 13, 3-state R = 40).

``tests/data/perf_equivalence.npz`` holds every table (lower and upper values, the four
policies' targets and local policies) of the solves in :data:`tests.perf_cases.CASES`, generated
ONCE from the solver at commit 01d4c62, before the max-min warm start and the faster 3-state
sets: the bench 3-state coupled game at R = 12, random coupled 2- and 3-state games (some with
unequal resolutions) and two games whose rewards are rounded to 0.5 so that many candidates tie
and the documented tie rule decides. Comparison is exact (``np.array_equal``, no tolerance): the
changes reorder work only, never arithmetic. A second test checks the kernel against the
independent plain numpy reference ``maxmin_numpy`` on the same sets: the same choices, values
to 1e-14 (the reference sums vertex interpolations in another order, so rounding differs).
"""

from __future__ import annotations

import numpy as np
import pytest

from mftg_cli.coordinator.dpkernel import maxmin, maxmin_numpy
from mftg_cli.coordinator.solver import _grids, _side
from tests.perf_cases import CASES, FIXTURE, game_of, solve_case


@pytest.fixture(scope="module")
def fixture() -> dict[str, np.ndarray]:
    with np.load(FIXTURE) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("name", list(CASES))
def test_solve_matches_pinned_tables(name: str, fixture: dict[str, np.ndarray]) -> None:
    got = solve_case(name)
    want = {k.split("/", 1)[1]: v for k, v in fixture.items() if k.startswith(name + "/")}
    assert sorted(got) == sorted(want)
    for key, table in want.items():
        assert got[key].shape == table.shape, key
        diff = np.flatnonzero(got[key] != table)
        assert diff.size == 0, f"{name} {key}: {diff.size} entries differ, first at {diff[0]}"


@pytest.mark.parametrize(
    "name", [pytest.param("bench3_r12", marks=pytest.mark.slow), "ties3_s7_r8", "rand32_s4_r8x20"]
)
def test_kernel_matches_numpy_reference(name: str, fixture: dict[str, np.ndarray]) -> None:
    """Both passes of t = T-1 at every joint point against :func:`maxmin_numpy`."""
    spec, rb, rr = CASES[name]
    game = game_of(spec)
    gb, gr = _grids(game, rb, rr)
    i, j = np.divmod(np.arange(gb.shape[0] * gr.shape[0]), gr.shape[0])
    t = game.horizon - 1
    sb = _side(game, game.blue, t, gb[i], gr[j], rb)
    sr = _side(game, game.red, t, gb[i], gr[j], rr)
    ids = np.arange(i.size)
    J = np.ascontiguousarray(fixture[name + "/lower"][t + 1])
    JU = np.ascontiguousarray(-fixture[name + "/upper"][t + 1].T)
    for Jx, A, B in ((J, sb, sr), (JU, sr, sb)):
        fast = maxmin(Jx, ids, ids, A.packed(), B.packed())
        ref = maxmin_numpy(Jx, ids, ids, A.packed(), B.packed())
        # the reference sums vertex interpolations in another order: values agree to rounding
        np.testing.assert_allclose(fast[0], ref[0], rtol=0, atol=1e-14)
        np.testing.assert_array_equal(fast[1], ref[1])
        np.testing.assert_array_equal(fast[2], ref[2])


def test_coupled_sets_shared_between_equal_rows() -> None:
    """The bench game's kernels see the opponent through one coordinate (``w_blue`` uses
    ``nu[y1]``), so joint points share sets: the shared side has far fewer sets than points,
    and each point's set (vertices, vertex policies, runs) is the one computed for it alone."""
    from mftg_cli.coordinator.blocks import _side_shared

    game = game_of("bench")
    R = 12
    gb, gr = _grids(game, R, R)
    i, j = np.divmod(np.arange(gb.shape[0] * gr.shape[0]), gr.shape[0])
    for team in (game.blue, game.red):
        shared, ids = _side_shared(game, team, 0, gb[i], gr[j], R)
        alone = _side(game, team, 0, gb[i], gr[j], R)
        assert len(shared.sets) < i.size // 4
        assert np.array_equal(shared.sets.n_vertices[ids], alone.sets.n_vertices)
        for a, b in ((shared.sets.vertices, alone.sets.vertices),
                     (shared.sets.vertex_policy, alone.sets.vertex_policy),
                     (shared.sets.runs, alone.sets.runs), (shared.vidx, alone.vidx),
                     (shared.vw, alone.vw), (shared.P, alone.P), (shared.m, alone.m)):  # fmt: skip
            assert np.array_equal(a[ids], b)
