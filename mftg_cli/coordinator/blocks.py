"""The blocks of a coordinator solve, shared by the finite-horizon DP
(:mod:`mftg_cli.coordinator.solver`) and the stationary solve
(:mod:`mftg_cli.coordinator.stationary`), which both sit on top of this module and never
import each other's internals.

A team's side at a block of grid points (its reachable sets, their vertices, Kuhn stencils and
local policies, for one population or a product of sub-populations), the blocks ``[k0, k1)`` of
joint grid points of one ``t``, the one-step max-min of a block (:func:`solve_block`), the
warm-started sweep blocks of the stationary solve (:class:`SweepBlock`, :func:`sweep_block`),
the in-process engine over blocks (:class:`LocalEngine`) and the engine protocol that the dask
engine implements. Shapes as in :mod:`mftg_cli.coordinator.solver`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import numba
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from .._version import __version__
from ..arrays import FloatArray, IntArray
from ..game.compiled import CompiledGame, Team, TeamResolution
from . import product
from .dpkernel import Tables, maxmin, maxmin_independent, prepare
from .policies import REPRODUCE_TOL, decompose, local_policies_checked, target_points
from .reachable import ReachableSets, reachable_sets
from .simplex import kuhn_weights, simplex_grid
from .solution import PolicyTable, Solution

T_ = TypeVar("T_")
#: A team's resolution as the solver passes it: an int for a team of one population, a tuple
#: (one per sub-population, in the order written) for a product team
Res = TeamResolution

#: ``progress(stage, done, total)``: called as blocks of grid points finish.
ProgressFn = Callable[[str, int, int], None]

#: Joint grid points per block: bounds the working memory of coupled reachable sets.
BLOCK = 1 << 16
#: Blocks per t when the grid has enough points (enough tasks for 64 workers).
MIN_BLOCKS = 64


# ----------------------------------------------------------------------------- one team's sets
@dataclass
class _Side:
    """One team's candidate sets at one ``t``: ``n`` sets with kernels ``P: (n, S, A, S')`` and
    own mean fields ``m: (n, S)``; ``vidx, vw: (n, V, S)`` interpolate the vertices."""

    sets: ReachableSets
    vidx: IntArray
    vw: FloatArray
    P: FloatArray
    m: FloatArray
    available: NDArray[np.bool_]

    @property
    def nbytes(self) -> int:
        s = self.sets
        return sum(int(a.nbytes) for a in (s.runs, s.n_vertices, s.vertices, self.vidx, self.vw,
                                           self.P, self.m))  # fmt: skip

    def packed(self) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
        s = self.sets
        return (
            np.ascontiguousarray(s.runs, dtype=np.int64),
            np.ascontiguousarray(s.n_vertices, dtype=np.int64),
            np.ascontiguousarray(self.vidx, dtype=np.int64),
            np.ascontiguousarray(self.vw, dtype=np.float64),
        )


def _side(game: CompiledGame, team: Team, t: int, mu: FloatArray, nu: FloatArray,
          R: TeamResolution) -> AnySide:  # fmt: skip
    """The team's candidate sets at the ``n`` pairs ``(mu, nu)`` (a product of its
    sub-populations' sets for a team of several)."""
    if team.is_product:
        return _product_side(game, team, t, mu, nu, R)
    assert isinstance(R, int)
    P = game.kernel(team, t, mu, nu, check=True)
    m = mu if team is game.blue else nu
    sets = reachable_sets(P, m, team.available, R)
    vidx, vw = _vertex_weights(sets, R)
    return _Side(sets, vidx, vw, P, np.asarray(m), team.available)


def _side_shared(
    game: CompiledGame, team: Team, t: int, mu: FloatArray, nu: FloatArray, R: TeamResolution
) -> tuple[AnySide, IntArray]:
    """:func:`_side` at ``n`` points with one set per distinct input: returns the side over the
    distinct ``(P, m)`` rows and ``ids: (n,)``, the set of each point.

    A kernel often depends on the opponent's mean field through a few of its coordinates, so
    many joint points share a team's kernel and own mean field, hence its reachable set. Rows
    are shared only when their bytes are equal (hashed, then verified), and a set is a function
    of its own row alone (3 states: the compiled per-set kernel), so every number is the one
    the unshared computation gives. Other state counts are not shared (a product team shares
    its sub-populations' sets in :func:`_product_side_shared`)."""
    if team.is_product:
        return _product_side_shared(game, team, t, mu, nu, R)
    assert isinstance(R, int)
    P = game.kernel(team, t, mu, nu, check=True)
    m = np.ascontiguousarray(mu if team is game.blue else nu, dtype=np.float64)
    n = m.shape[0]
    ids = np.arange(n)
    if team.n_states == 3 and n > 1:
        P = np.ascontiguousarray(P, dtype=np.float64)
        rows = np.concatenate([P.reshape(n, -1), m], axis=1).view(np.uint64)
        # a multiply-xor hash of each row's bits, then exact verification
        mult = (np.arange(rows.shape[1], dtype=np.uint64) * np.uint64(2) + np.uint64(1)) * (
            np.uint64(0x9E3779B97F4A7C15)
        )
        h = np.zeros(n, dtype=np.uint64)
        with np.errstate(over="ignore"):
            for c in range(rows.shape[1]):
                h ^= rows[:, c] * mult[c]
        _, first, inv = np.unique(h, return_index=True, return_inverse=True)
        if first.size < n and np.array_equal(rows[first][inv], rows):
            P, m, ids = P[first], m[first], inv.ravel().astype(np.int64)
    sets = reachable_sets(P, m, team.available, R)
    vidx, vw = _vertex_weights(sets, R)
    return _Side(sets, vidx, vw, P, m, team.available), ids


def _vertex_weights(sets: ReachableSets, R: int) -> tuple[IntArray, FloatArray]:
    """Kuhn interpolation of the vertices ``(n, V, S)`` (compiled for 3 or more states; padded
    slots repeat vertex 0 and so get its weights)."""
    if sets.vertices.shape[-1] >= 3:
        return kuhn_compiled(sets.vertices, R)
    return kuhn_weights(sets.vertices, R)


def _policy(
    side: _Side, ids: IntArray, codes: IntArray, grid: FloatArray, pure: IntArray, n_actions: int
) -> tuple[FloatArray, FloatArray]:
    """Targets ``(N, S)`` and local policies ``(N, S, A)`` for candidate ``codes`` of sets ``ids``.

    Each must reproduce its target in L1 within ``10 * REPRODUCE_TOL``: exact targets are met to
    rounding (tests check :data:`REPRODUCE_TOL`), and the slack covers grid points admitted within
    the 1e-9 tolerance just outside a set."""
    target = target_points(side.sets, ids, codes, grid)
    pol, wt = decompose(side.sets, ids, codes, grid, (side.P, side.m, side.available))
    local, err = local_policies_checked(pure, pol, wt, side.P, side.m, ids, target, n_actions)
    # a grid point admitted within the 1e-9 tolerance can sit that far outside the set
    if err.size and err.max() > 10 * REPRODUCE_TOL:
        b = int(np.argmax(err))
        raise RuntimeError(f"local policy misses its target by {err[b]:.3g} (L1) at {target[b]}")
    return target, local


# ----------------------------------------------------------------------------- product teams
@dataclass
class ProductSide:
    """A team of several sub-populations' candidate sets at ``n`` points: the product of its
    sub-populations' sets (:mod:`mftg_cli.coordinator.product`). ``factors[p]``: sub-population
    ``p``'s distinct sets (a :class:`_Side` on its own block), ``fids: (n, P)`` the factor set of
    each product set; ``runs, nv, vidx, vw``: the product sets in the kernel's layout;
    ``pairs``: the slots' factor codes per combination; ``sizes``, ``resolutions``: the factor
    grids'."""

    factors: list[_Side]
    fids: IntArray
    runs: IntArray
    nv: IntArray
    vidx: IntArray
    vw: FloatArray
    pairs: list[IntArray]
    sizes: tuple[int, ...]
    resolutions: tuple[int, ...]

    def packed(self) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
        return self.runs, self.nv, self.vidx, self.vw

    def take(self, rows: IntArray) -> ProductSide:
        """The product sets ``rows`` (in that order; the factor sets stay shared)."""
        return ProductSide(
            self.factors, self.fids[rows], self.runs[rows], self.nv[rows], self.vidx[rows],
            self.vw[rows], [p[rows] for p in self.pairs], self.sizes, self.resolutions,
        )  # fmt: skip

    @property
    def nbytes(self) -> int:
        own = sum(int(a.nbytes) for a in (self.fids, self.runs, self.nv, self.vidx, self.vw))
        return own + sum(int(p.nbytes) for p in self.pairs) + sum(f.nbytes for f in self.factors)


#: a team's candidate sets: one simplex, or a product of sub-populations' simplices
AnySide = _Side | ProductSide


def _distinct_rows(rows: NDArray[np.generic]) -> tuple[IntArray, IntArray]:
    """``(first, inv)``: a row of each distinct row of ``rows: (n, w)`` (64-bit entries,
    compared as bits) and which distinct row every row is (``rows[first][inv] == rows``): a
    multiply-xor hash of each row, then exact verification (a collision falls back to sorting
    the rows themselves)."""
    n = rows.shape[0]
    if n <= 1:
        return np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    bits = np.ascontiguousarray(rows).view(np.uint64).reshape(n, -1)
    mult = (np.arange(bits.shape[1], dtype=np.uint64) * np.uint64(2) + np.uint64(1)) * (
        np.uint64(0x9E3779B97F4A7C15)
    )
    h = np.zeros(n, dtype=np.uint64)
    with np.errstate(over="ignore"):
        for c in range(bits.shape[1]):
            h ^= (bits[:, c] + np.uint64(c)) * mult[c]
            h ^= h >> np.uint64(29)
    _, first, inv = np.unique(h, return_index=True, return_inverse=True)
    inv = inv.ravel()
    if not np.array_equal(bits[first][inv], bits):
        _, first, inv = np.unique(bits, axis=0, return_index=True, return_inverse=True)
        inv = inv.ravel()
    return first.astype(np.int64), inv.astype(np.int64)


def _float_rows(*arrays: FloatArray) -> NDArray[np.uint64]:
    """The arrays side by side, one row per point, as their bits (equal rows: equal bytes)."""
    n = arrays[0].shape[0]
    flat = [np.asarray(a, dtype=np.float64).reshape(n, -1) for a in arrays]
    return np.ascontiguousarray(np.concatenate(flat, axis=1)).view(np.uint64)


def _product_side_shared(
    game: CompiledGame, team: Team, t: int, mu: FloatArray, nu: FloatArray, R: TeamResolution
) -> tuple[ProductSide, IntArray]:
    """The sets of a team of several sub-populations at the ``n`` pairs ``(mu, nu)``: each
    sub-population's set from its own kernel (evaluated at everyone's mean fields) and its own
    distribution, once per distinct value of what they read (the mean-field coordinates its
    kernel reads, :meth:`~mftg_cli.game.compiled.CompiledGame.block_inputs`, and its block; when
    unknown, per distinct block kernel and block); then one product per distinct tuple of
    factor sets. Returns the side over those products and ``ids: (n,)``, each point's product.
    Sets are shared only between equal inputs (bits), so every number is the one the unshared
    computation gives."""
    blue = team is game.blue
    mu, nu = np.atleast_2d(np.asarray(mu, dtype=np.float64)), np.atleast_2d(np.asarray(nu))
    n = max(mu.shape[0], nu.shape[0])
    mu = np.broadcast_to(mu, (n, mu.shape[1]))
    nu = np.broadcast_to(np.asarray(nu, dtype=np.float64), (n, nu.shape[1]))
    m = mu if blue else nu
    Rs = product.resolutions(team, R)
    factors: list[_Side] = []
    fids = np.empty((m.shape[0], len(team.populations)), dtype=np.int64)
    for k, (pop, r) in enumerate(zip(team.populations, Rs, strict=True)):
        inputs = game.block_inputs(team, k)
        if inputs is None:
            Pk = game.block_kernel(team, k, t, mu, nu, check=True)
            first, fids[:, k] = _distinct_rows(_float_rows(Pk, m[:, pop.states]))
            Pk = Pk[first]
        else:
            mc, nc = inputs
            key = _float_rows(mu[:, list(mc)], nu[:, list(nc)], m[:, pop.states])
            first, fids[:, k] = _distinct_rows(key)
            Pk = game.block_kernel(team, k, t, mu[first], nu[first])
        mk = np.ascontiguousarray(m[first][:, pop.states])
        Pk = np.ascontiguousarray(Pk)
        avail = team.population_available(k)
        sets = reachable_sets(Pk, mk, avail, r)
        vidx, vw = _vertex_weights(sets, r)
        factors.append(_Side(sets, vidx, vw, Pk, mk, avail))
    sizes = product.factor_sizes(team, Rs)
    first, inv = _distinct_rows(fids)
    (runs, nv, vidx, vw), pairs = product.product_sets(
        [f.packed() for f in factors], fids[first], sizes
    )
    return ProductSide(factors, fids[first], runs, nv, vidx, vw, pairs, sizes, Rs), inv


def _product_side(
    game: CompiledGame, team: Team, t: int, mu: FloatArray, nu: FloatArray, R: TeamResolution
) -> ProductSide:
    """:func:`_product_side_shared` with one product set per point (set ``k`` of point ``k``)."""
    side, ids = _product_side_shared(game, team, t, mu, nu, R)
    return side.take(ids)


def side_targets(side: AnySide, ids: IntArray, codes: IntArray, grid: FloatArray) -> FloatArray:
    """``(N, S)``: the candidates ``codes`` of sets ``ids`` as mean fields (block vectors)."""
    if isinstance(side, _Side):
        return target_points(side.sets, ids, codes, grid)
    fc = product.factor_codes(codes, ids, side.pairs, side.sizes)
    parts = [
        target_points(f.sets, side.fids[ids, k], fc[:, k], simplex_grid(f.m.shape[1], r))
        for k, (f, r) in enumerate(zip(side.factors, side.resolutions, strict=True))
    ]
    return np.concatenate(parts, axis=1)


def side_policy(
    side: AnySide, ids: IntArray, codes: IntArray, grid: FloatArray, team: Team
) -> tuple[FloatArray, FloatArray]:
    """Targets ``(N, X)`` and local policies ``(N, X, U)`` of candidates ``codes``: for a
    product team the block local policy, one local policy per sub-population reaching its
    block of the target (each checked as :func:`_policy` checks)."""
    if isinstance(side, _Side):
        return _policy(side, ids, codes, grid, team.pure_policies, team.n_actions)
    fc = product.factor_codes(codes, ids, side.pairs, side.sizes)
    N = codes.shape[0]
    target = np.empty((N, team.n_states))
    local = np.zeros((N, team.n_states, team.n_actions))
    for k, (f, pop) in enumerate(zip(side.factors, team.populations, strict=True)):
        fgrid = simplex_grid(pop.n_states, side.resolutions[k])
        tg, loc = _policy(f, side.fids[ids, k], fc[:, k], fgrid,
                          team.population_pure_policies[k], pop.n_actions)  # fmt: skip
        target[:, pop.states] = tg
        local[:, pop.states, pop.actions] = loc
    return target, local


# ----------------------------------------------------------------------------- the DP
#: what ``--policies`` keeps: every table, the targets only, or no policy table
POLICY_MODES = ("full", "targets", "none")


def block_bounds(npts: int, block: int = BLOCK) -> list[tuple[int, int]]:
    """The blocks ``[k0, k1)`` of joint grid points of one ``t``: at least :data:`MIN_BLOCKS`
    blocks when the grid allows (so threads and workers share the work), at most ``block``
    points, at least 1024. A function of the grid size alone, so every engine computes the same
    blocks."""
    size = max(1, min(block, max(1024, -(-npts // MIN_BLOCKS))))
    return [(k0, min(npts, k0 + size)) for k0 in range(0, npts, size)]


@dataclass
class StepInput:
    """What every block of one ``t`` needs: ``J_{t+1}`` for both passes (``lower[t+1]`` and
    ``-upper[t+1].T``) and, for games whose kernels ignore the opponent, the shared sets and the
    whole-grid max-min (``prep``)."""

    t: int
    J_lower: FloatArray
    J_upper_T: FloatArray
    prep: IndependentStep | None = None


@dataclass
class IndependentStep:
    """Sets shared across the opponent's grid and the max-min at every joint point (flat)."""

    side_b: AnySide
    side_r: AnySide
    choices: Choices


@dataclass
class BlockResult:
    """One block's values ``(n,)`` and policy tables (targets ``(n, S)``, locals ``(n, S, A)``;
    absent according to the policies mode)."""

    k0: int
    k1: int
    lower: FloatArray
    upper: FloatArray
    targets: dict[str, FloatArray]
    locals: dict[str, FloatArray]


def _grids(game: CompiledGame, Rb: Res, Rr: Res) -> tuple[FloatArray, FloatArray]:
    """Both teams' grids (products of simplex grids for teams of several sub-populations)."""
    if not (game.blue.is_product or game.red.is_product):
        assert isinstance(Rb, int) and isinstance(Rr, int)
        return simplex_grid(game.blue.n_states, Rb), simplex_grid(game.red.n_states, Rr)
    return product.team_grid(game.blue, Rb), product.team_grid(game.red, Rr)


def independent_sides(game: CompiledGame, Rb: Res, Rr: Res, t: int) -> tuple[AnySide, AnySide]:
    """Each team's sets at every own grid point, for kernels that ignore the opponent."""
    grid_b, grid_r = _grids(game, Rb, Rr)
    sb = _side(game, game.blue, t, grid_b, grid_r[:1], Rb)
    sr = _side(game, game.red, t, grid_b[:1], grid_r, Rr)
    return sb, sr


def independent_step(game: CompiledGame, Rb: Res, Rr: Res, t: int, J_lower: FloatArray,
                     J_upper_T: FloatArray) -> IndependentStep | None:  # fmt: skip
    """The whole-grid part of step ``t`` when neither kernel depends on the opponent, else None."""
    if game.blue.uses_nu or game.red.uses_mu:
        return None
    return independent_maxmin(independent_sides(game, Rb, Rr, t), J_lower, J_upper_T)


def independent_maxmin(
    sides: tuple[AnySide, AnySide], J_lower: FloatArray, J_upper_T: FloatArray
) -> IndependentStep:
    """Both passes at every joint point from the whole-grid sides (:func:`independent_sides`)."""
    sb, sr = sides
    v, ca, cb = maxmin_independent(J_lower, sb.packed(), sr.packed())
    w, cr, cbl = maxmin_independent(J_upper_T, sr.packed(), sb.packed())
    # the upper pass is indexed (red point, blue point): back to joint-point order
    return IndependentStep(sb, sr, Choices(v.ravel(), ca.ravel(), cb.ravel(),
                                           w.T.ravel(), cr.T.ravel(), cbl.T.ravel()))  # fmt: skip


@dataclass
class BlockSets:
    """The candidate sets of the joint grid points ``k0..k1-1`` at one ``t``: each team's sets
    (:class:`_Side`) and which set each point has (``bid, rid: (n,)``), and the rewards
    ``r: (n,)``. A stationary solve computes them once and reuses them every iteration."""

    k0: int
    k1: int
    sb: AnySide
    bid: IntArray
    sr: AnySide
    rid: IntArray
    r: FloatArray

    @property
    def nbytes(self) -> int:
        return (self.sb.nbytes + self.sr.nbytes
                + int(self.bid.nbytes + self.rid.nbytes + self.r.nbytes))  # fmt: skip


def block_sets(
    game: CompiledGame, Rb: Res, Rr: Res, t: int, k0: int, k1: int,
    prep: IndependentStep | None = None,
) -> BlockSets:  # fmt: skip
    """The sets of block ``k0..k1-1`` at ``t`` (a pure function of its inputs). With ``prep``
    (kernels that ignore the opponent) the whole-grid sides are shared, indexed by own point."""
    blue, red = game.blue, game.red
    grid_b, grid_r = _grids(game, Rb, Rr)
    Gn = grid_r.shape[0]
    i, j = np.divmod(np.arange(k0, k1), Gn)
    mu, nu = grid_b[i], grid_r[j]
    r = game.reward(t, mu, nu)
    if prep is not None:
        return BlockSets(k0, k1, prep.side_b, i, prep.side_r, j, r)
    # a team whose kernel ignores the opponent: its sets at this block's own points only
    if blue.uses_nu:
        sb, bid = _side_shared(game, blue, t, mu, nu, Rb)
    else:
        ub, inv = np.unique(i, return_inverse=True)
        sb, bid = _side(game, blue, t, grid_b[ub], grid_r[:1].repeat(ub.size, 0), Rb), inv
    if red.uses_mu:
        sr, rid = _side_shared(game, red, t, mu, nu, Rr)
    else:
        ur, inv = np.unique(j, return_inverse=True)
        sr, rid = _side(game, red, t, grid_b[:1].repeat(ur.size, 0), grid_r[ur], Rr), inv
    return BlockSets(k0, k1, sb, bid, sr, rid, r)


@dataclass
class Choices:
    """One block's max-min (``v``; Blue's target ``ca``, Red's reply ``cb``) and min-max pass
    (``w`` of ``-J^T``; Red's target ``cr``, Blue's reply ``cbl``): ``(n,)`` each, candidate
    codes as in :mod:`mftg_cli.coordinator.dpkernel`."""

    v: FloatArray
    ca: IntArray
    cb: IntArray
    w: FloatArray
    cr: IntArray
    cbl: IntArray

    def block(self, k0: int, k1: int) -> Choices:
        """The choices of points ``k0..k1-1`` (views)."""
        return Choices(self.v[k0:k1], self.ca[k0:k1], self.cb[k0:k1], self.w[k0:k1],
                       self.cr[k0:k1], self.cbl[k0:k1])  # fmt: skip

    def codes(self) -> IntArray:
        """``(2, n)``: both passes' targets (``ca``, ``cr``): what warm-starts the next sweep
        and says whether the choices have settled."""
        return np.stack([self.ca, self.cr])


def block_maxmin(
    bs: BlockSets, J_lower: FloatArray, J_upper_T: FloatArray, tables: tuple[Tables, Tables],
    init: IntArray | None = None,
) -> Choices:  # fmt: skip
    """Both passes of the one-step max-min at the block's points; ``init: (2, n)`` optional warm
    starts (a previous iteration's :meth:`Choices.codes`; only the work depends on them)."""
    sb, sr = bs.sb.packed(), bs.sr.packed()
    ia = None if init is None else init[0]
    ir = None if init is None else init[1]
    v, ca, cb = maxmin(J_lower, bs.bid, bs.rid, sb, sr, tables[0], ia)
    w, cr, cbl = maxmin(J_upper_T, bs.rid, bs.bid, sr, sb, tables[1], ir)
    return Choices(v, ca, cb, w, cr, cbl)


def block_policies(
    game: CompiledGame, Rb: Res, Rr: Res, bs: BlockSets, ch: Choices, policies: str
) -> tuple[dict[str, FloatArray], dict[str, FloatArray]]:
    """Targets ``(n, S)`` and local policies ``(n, S, A)`` of the four coordination policies
    (those ``policies`` keeps)."""
    blue, red = game.blue, game.red
    grid_b, grid_r = _grids(game, Rb, Rr)
    targets: dict[str, FloatArray] = {}
    locs: dict[str, FloatArray] = {}
    if policies == "none":
        return targets, locs
    for name, side, ids, codes, grid, team in (
        ("blue_maxmin", bs.sb, bs.bid, ch.ca, grid_b, blue),
        ("red_maxmin_reply", bs.sr, bs.rid, ch.cb, grid_r, red),
        ("red_minmax", bs.sr, bs.rid, ch.cr, grid_r, red),
        ("blue_minmax_reply", bs.sb, bs.bid, ch.cbl, grid_b, blue),
    ):
        if policies == "targets":
            targets[name] = side_targets(side, ids, codes, grid)
        else:
            targets[name], locs[name] = side_policy(side, ids, codes, grid, team)
    return targets, locs


def discounted(r: FloatArray, gamma: float, v: FloatArray, sign: float = 1.0) -> FloatArray:
    """``r + sign * gamma * v`` (exactly ``r + sign * v`` when undiscounted)."""
    gv = v if gamma == 1.0 else gamma * v
    out: FloatArray = r + gv if sign > 0 else r - gv
    return out


def solve_block(
    game: CompiledGame,
    Rb: Res,
    Rr: Res,
    step: StepInput,
    k0: int,
    k1: int,
    tables: tuple[Tables, Tables] | None = None,
    policies: str = "full",
) -> BlockResult:
    """Values and policies of the joint grid points ``k0..k1-1`` at ``step.t`` (a pure function
    of its inputs: the same numbers wherever it runs). ``tables``: ``prepare`` of the two
    ``J`` (computed here when not given; unused for independent games)."""
    prep = step.prep
    bs = block_sets(game, Rb, Rr, step.t, k0, k1, prep)
    if prep is not None:
        ch = prep.choices.block(k0, k1)
    else:
        if tables is None:
            tables = (prepare(step.J_lower), prepare(step.J_upper_T))
        ch = block_maxmin(bs, step.J_lower, step.J_upper_T, tables)
    targets, locs = block_policies(game, Rb, Rr, bs, ch, policies)
    g = game.discount
    return BlockResult(k0, k1, discounted(bs.r, g, ch.v), discounted(bs.r, g, ch.w, -1.0),
                       targets, locs)  # fmt: skip


@dataclass
class SweepBlock:
    """One block's result of a stationary sweep (:meth:`LocalEngine.run_sweep`): the
    :class:`Choices`, the stencils of the chosen pairs for the evaluation sweeps
    (:func:`mftg_cli.coordinator.stationary.evaluate_sweep`): ``lower = (ia, wa, ib, wb)`` with
    ``Jhat(ca, cb) = sum_i wa[:, i] sum_j wb[:, j] J[ia[:, i], ib[:, j]]`` on the lower table, and
    ``upper`` likewise for ``Uhat(cbl, cr)`` on the upper table (Blue's reply first); and, on the
    final sweep, the policy tables. A local sweep leaves the stencils out (None) and keeps
    ``later``, which computes them from the block's sets when :meth:`stencils` asks (most full
    sweeps are followed by no evaluation sweep)."""

    k0: int
    k1: int
    r: FloatArray
    choices: Choices
    lower: Stencils | None
    upper: Stencils | None
    targets: dict[str, FloatArray]
    locals: dict[str, FloatArray]
    later: Callable[[], tuple[Stencils, Stencils]] | None = None

    def stencils(self) -> tuple[Stencils, Stencils]:
        """``(lower, upper)``, computed now if they were left out."""
        if self.lower is None or self.upper is None:
            assert self.later is not None
            self.lower, self.upper = self.later()
        return self.lower, self.upper


#: the stencils of one pass's chosen pairs, ``(ia, wa, ib, wb)`` (:class:`SweepBlock`)
Stencils = tuple[IntArray, FloatArray, IntArray, FloatArray]


def stencil(side: AnySide, ids: IntArray, codes: IntArray, G: int) -> tuple[IntArray, FloatArray]:
    """Interpolation points ``(n, S)`` and weights ``(n, S)`` of candidates ``codes`` of sets
    ``ids``: a grid point is itself (weight 1, the other slots 0), a vertex its Kuhn weights."""
    S = side.vidx.shape[2]
    n = codes.shape[0]
    idx = np.empty((n, S), dtype=np.int64)
    w = np.empty((n, S))
    _stencil_kernel(side.vidx, side.vw, np.ascontiguousarray(ids, dtype=np.int64),
                    np.ascontiguousarray(codes, dtype=np.int64), G, idx, w)  # fmt: skip
    return idx, w


@njit(cache=True, nogil=True)
def _stencil_kernel(vidx, vw, ids, codes, G, idx, w):  # type: ignore[no-untyped-def]
    for k in range(codes.shape[0]):
        c = codes[k]
        if c < G:
            idx[k, 0] = c
            w[k, 0] = 1.0
            for q in range(1, vidx.shape[2]):
                idx[k, q] = 0
                w[k, q] = 0.0
        else:
            for q in range(vidx.shape[2]):
                idx[k, q] = vidx[ids[k], c - G, q]
                w[k, q] = vw[ids[k], c - G, q]


class Engine(Protocol):
    """Runs the blocks of one ``t`` (and, for independent games, :func:`independent_step`
    first); yields each block's result, in any order. ``run_sweep`` is the same for the
    stationary solve, with the sets of every block kept between sweeps."""

    def run_step(
        self, game: CompiledGame, Rb: Res, Rr: Res, t: int, J_lower: FloatArray,
        J_upper_T: FloatArray, blocks: list[tuple[int, int]], policies: str,
    ) -> Iterator[BlockResult]: ...  # fmt: skip

    def run_sweep(
        self, game: CompiledGame, Rb: Res, Rr: Res, J_lower: FloatArray, J_upper_T: FloatArray,
        blocks: list[tuple[int, int]], init: dict[int, IntArray] | None,
        policies: str | None,
    ) -> Iterator[SweepBlock]: ...  # fmt: skip

    def describe(self) -> dict[str, object]: ...


class LocalEngine:
    """In-process: blocks on a pool of ``threads`` threads (the numba kernels release the GIL;
    each block's kernels then run on one thread), or one after another with the numba kernels
    on every core when ``threads == 1``."""

    def __init__(self, threads: int | None = None) -> None:
        self.threads = max(1, threads or os.cpu_count() or 1)
        self.tasks = 0
        #: the stationary solve's sets, per block (computed on its first sweep)
        self._sets: dict[int, BlockSets] = {}
        self._sets_of: tuple[int, Res, Res] | None = None
        self._sides: tuple[AnySide, AnySide] | None = None
        #: the last sweep's lookup tables, filled again in place by the next sweep
        self._tables: tuple[Tables, Tables] | None = None

    def describe(self) -> dict[str, object]:
        return {"kind": "local", "threads": self.threads}

    def _map(self, fn: Callable[[int, int], T_], blocks: list[tuple[int, int]]) -> Iterator[T_]:
        """``fn(k0, k1)`` for every block: the first in this thread (it also starts numba's
        threading layer, and only the omp and tbb layers take parallel kernels from several
        threads at once), the rest on the pool."""
        self.tasks += len(blocks)
        yield fn(*blocks[0])
        rest = blocks[1:]
        if self.threads == 1 or not rest or _threading_layer() not in ("omp", "tbb"):
            for k0, k1 in rest:
                yield fn(k0, k1)
            return
        from concurrent.futures import ThreadPoolExecutor

        def one(kk: tuple[int, int]) -> T_:
            numba.set_num_threads(1)  # thread-local: this pool thread's kernels
            return fn(kk[0], kk[1])

        with ThreadPoolExecutor(self.threads) as pool:
            yield from pool.map(one, rest)

    def run_step(
        self, game: CompiledGame, Rb: Res, Rr: Res, t: int, J_lower: FloatArray,
        J_upper_T: FloatArray, blocks: list[tuple[int, int]], policies: str,
    ) -> Iterator[BlockResult]:  # fmt: skip
        step = StepInput(
            t, J_lower, J_upper_T, independent_step(game, Rb, Rr, t, J_lower, J_upper_T)
        )
        tables = None
        if step.prep is None:
            tables = (prepare(step.J_lower), prepare(step.J_upper_T))

        def one(k0: int, k1: int) -> BlockResult:
            return solve_block(game, Rb, Rr, step, k0, k1, tables, policies)

        yield from self._map(one, blocks)

    def run_sweep(
        self, game: CompiledGame, Rb: Res, Rr: Res, J_lower: FloatArray, J_upper_T: FloatArray,
        blocks: list[tuple[int, int]], init: dict[int, IntArray] | None,
        policies: str | None,
    ) -> Iterator[SweepBlock]:  # fmt: skip
        key = (id(game), Rb, Rr)
        if self._sets_of != key:
            self._sets, self._sets_of, self._sides, self._tables = {}, key, None, None
        shared = self._sweep_tables(game, Rb, Rr, J_lower, J_upper_T)

        def one(k0: int, k1: int) -> SweepBlock:
            return sweep_block(
                game, Rb, Rr, J_lower, J_upper_T, k0, k1, self._sets, init, policies, shared,
                stencils=False,  # computed here when an evaluation round asks for them
            )

        yield from self._map(one, blocks)

    def _sweep_tables(
        self, game: CompiledGame, Rb: Res, Rr: Res, J_lower: FloatArray, J_upper_T: FloatArray
    ) -> SweepTables:
        """What every block of one sweep shares: the lookup tables of both ``J`` (coupled
        kernels), or the whole-grid sides and max-min (kernels that ignore the opponent)."""
        if game.blue.uses_nu or game.red.uses_mu:
            # the previous sweep is over (its blocks have all been returned): its tables are
            # free to be filled again
            old = self._tables
            self._tables = (prepare(J_lower, None if old is None else old[0]),
                            prepare(J_upper_T, None if old is None else old[1]))  # fmt: skip
            return SweepTables(self._tables, None)
        if self._sides is None:
            self._sides = independent_sides(game, Rb, Rr, 0)
        return SweepTables(None, independent_maxmin(self._sides, J_lower, J_upper_T))

    def release(self) -> None:
        """Drop the stationary solve's cached sets and tables."""
        self._sets, self._sets_of, self._sides, self._tables = {}, None, None, None


@dataclass
class SweepTables:
    """Shared by the blocks of one stationary sweep (see :meth:`LocalEngine._sweep_tables`)."""

    tables: tuple[Tables, Tables] | None
    prep: IndependentStep | None


def sweep_block(
    game: CompiledGame, Rb: Res, Rr: Res, J_lower: FloatArray, J_upper_T: FloatArray,
    k0: int, k1: int, cache: dict[int, BlockSets], init: dict[int, IntArray] | None,
    policies: str | None, shared: SweepTables, stencils: bool = True,
) -> SweepBlock:  # fmt: skip
    """One block of a stationary sweep: its sets from ``cache`` (computed and stored on the
    first sweep), both passes of the max-min warm-started from ``init[k0]``, the stencils of
    the choices (``stencils=False``: left to :meth:`SweepBlock.stencils`) and, with
    ``policies``, the policy tables. A pure function of its inputs."""
    prep = shared.prep
    bs = cache.get(k0)
    if bs is None:  # (dict insertion from pool threads is atomic under the GIL)
        bs = block_sets(game, Rb, Rr, 0, k0, k1, prep)
        cache[k0] = bs
    if prep is not None:
        ch = prep.choices.block(k0, k1)
    else:
        assert shared.tables is not None
        ch = block_maxmin(bs, J_lower, J_upper_T, shared.tables,
                          None if init is None else init.get(k0))  # fmt: skip
    Gm, Gn = J_lower.shape
    targets: dict[str, FloatArray] = {}
    locs: dict[str, FloatArray] = {}
    if policies is not None:
        targets, locs = block_policies(game, Rb, Rr, bs, ch, policies)

    def later() -> tuple[Stencils, Stencils]:
        ia, wa = stencil(bs.sb, bs.bid, ch.ca, Gm)
        ib, wb = stencil(bs.sr, bs.rid, ch.cb, Gn)
        ua, uwa = stencil(bs.sb, bs.bid, ch.cbl, Gm)
        ub, uwb = stencil(bs.sr, bs.rid, ch.cr, Gn)
        return (ia, wa, ib, wb), (ua, uwa, ub, uwb)

    if not stencils:
        return SweepBlock(k0, k1, bs.r, ch, None, None, targets, locs, later)
    low, up = later()
    return SweepBlock(k0, k1, bs.r, ch, low, up, targets, locs)


def solver_resolutions(
    game: CompiledGame, Rb: Res, Rr: Res
) -> tuple[TeamResolution, TeamResolution]:
    """Both teams' resolutions as the solver passes them (:func:`product.solver_resolution`):
    an int for a team of one population, a tuple per sub-population otherwise."""
    return product.solver_resolution(game.blue, Rb), product.solver_resolution(game.red, Rr)


def new_solution(
    game: CompiledGame, Rb: Res, Rr: Res, grids: tuple[FloatArray, FloatArray],
    tables: tuple[FloatArray, FloatArray], policies: dict[str, PolicyTable], seconds: float,
    engine: dict[str, object], mode: str, **extra: Any,
) -> Solution:  # fmt: skip
    """The :class:`Solution` of either solve: the game's text, the resolutions, the grids, the
    ``(lower, upper)`` tables, the policies (computed in mode ``mode``), the wall time and the
    engine's description in its ``meta``; ``extra``: the solve's own fields."""
    return Solution(
        game_yaml=game.source_text,
        **solution_resolutions(game, Rb, Rr),  # type: ignore[arg-type]
        grid_blue=grids[0], grid_red=grids[1], lower=tables[0], upper=tables[1],
        policies=policies, solve_seconds=seconds,
        meta={"mftg_version": __version__, "engine": engine, "policies": mode}, **extra,
    )  # fmt: skip


def solution_resolutions(
    game: CompiledGame, Rb: Res, Rr: Res
) -> dict[str, int | tuple[int, ...] | None]:
    """The :class:`Solution` fields of the resolutions (``Solution(**...)``): each team's one
    number and, for a team written with sub-populations, theirs (None for the others)."""
    out: dict[str, int | tuple[int, ...] | None] = {}
    for side, team, R in (("blue", game.blue, Rb), ("red", game.red, Rr)):
        out[f"resolution_{side}"] = product.team_resolution(team, R)
        out[f"resolutions_{side}"] = (
            product.resolutions(team, R) if team.written_populations else None
        )
    return out


def _threading_layer() -> str | None:
    """numba's threading layer, once a parallel kernel has run (else None)."""
    try:
        return str(numba.threading_layer())
    except ValueError:
        return None


def _tables(sol: Solution, t: int, kind: str) -> tuple[FloatArray, Tables]:
    """``J_{t+1}`` as the kernel wants it, and its lookup tables, cached on the solution."""
    cache: dict[tuple[int, str], tuple[FloatArray, Tables]]
    cache = sol.cache.setdefault("tables", {})  # type: ignore[assignment]
    key = (0 if sol.stationary else t, kind)
    if key not in cache:
        J = sol.next_table(kind, t)
        J = np.ascontiguousarray(J if kind == "lower" else -J.T)
        cache[key] = (J, prepare(J))
    return cache[key]


# ----------------------------------------------------------------------------- compiled Kuhn
#: points per chunk of :func:`_kuhn_kernel`'s parallel loop (scratch arrays per chunk)
KUHN_CHUNK = 512


@njit(cache=True, parallel=True, nogil=True)
def _kuhn_kernel(p, R, F, out_idx, out_w):  # type: ignore[no-untyped-def]
    N, n = p.shape
    d = n - 1
    n_chunks = (N + KUHN_CHUNK - 1) // KUHN_CHUNK
    for ch in prange(n_chunks):
        c = np.empty(d)
        base = np.empty(d, dtype=np.int64)
        frac = np.empty(d)
        order = np.empty(d, dtype=np.int64)
        cur = np.empty(d, dtype=np.int64)
        for r in range(ch * KUHN_CHUNK, min(N, (ch + 1) * KUHN_CHUNK)):
            _kuhn_one(p, R, F, out_idx, out_w, r, c, base, frac, order, cur)


@njit(cache=True, inline="always")
def _kuhn_one(p, R, F, out_idx, out_w, r, c, base, frac, order, cur):  # type: ignore[no-untyped-def]
    """Point ``r`` of :func:`_kuhn_kernel` (the rest: scratch arrays)."""
    n = p.shape[1]
    d = n - 1
    acc = 0.0
    for q in range(d):
        acc += p[r, q]
        c[q] = acc * R
    prev = 0.0
    for q in range(d):
        v = min(max(c[q], 0.0), float(R))
        v = max(v, prev)
        c[q] = v
        prev = v
    for q in range(d):
        bl = min(np.floor(c[q]), float(R - 1))
        base[q] = int(bl)
        frac[q] = c[q] - bl
    # decreasing fractional parts, ties to the higher coordinate first (stable insertion)
    for qq in range(d):
        q = d - 1 - qq
        j = qq
        while j > 0 and frac[order[j - 1]] < frac[q]:
            order[j] = order[j - 1]
            j -= 1
        order[j] = q
    out_w[r, 0] = 1.0 - frac[order[0]]
    for a in range(1, d):
        out_w[r, a] = frac[order[a - 1]] - frac[order[a]]
    out_w[r, d] = frac[order[d - 1]]
    for q in range(d):
        cur[q] = base[q]
    for a in range(n):
        if a > 0:
            cur[order[a - 1]] += 1
        # cumulative coordinates -> counts -> lexicographic index
        idx = 0
        rem = R
        last = 0
        for pos in range(d):
            k = cur[pos] - last
            last = cur[pos]
            mm = n - 1 - pos
            idx += F[mm, rem + 1] - F[mm, rem - k + 1]
            rem -= k
        out_idx[r, a] = idx


def kuhn_compiled(points: FloatArray, R: int) -> tuple[IntArray, FloatArray]:
    """Compiled, parallel twin of :func:`mftg_cli.coordinator.simplex.kuhn_weights` for 3 or
    more states (the same indices and weights): ``points: (..., n)``."""
    from .simplex import _count_table

    p = np.ascontiguousarray(points, dtype=np.float64)
    n = p.shape[-1]
    flat = p.reshape(-1, n)
    table = _count_table(n, R)
    F = np.concatenate([np.zeros((n + 1, 1), dtype=np.int64), np.cumsum(table, axis=1)], axis=1)
    idx = np.empty(flat.shape, dtype=np.int64)
    w = np.empty(flat.shape)
    if flat.shape[0]:
        _kuhn_kernel(flat, R, F, idx, w)
    return idx.reshape(p.shape), w.reshape(p.shape)
