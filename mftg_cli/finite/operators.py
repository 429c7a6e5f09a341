"""The three stage operators of the count-space engine (:mod:`mftg_cli.finite.engine`).

At a joint count state ``s = (m, n)`` each team either plays a fixed strategy (one law of its
next counts) or chooses an allocation (one law per allocation); the stage's values under a
continuation table ``J'`` are

- :class:`EvaluationOperator` (both fixed: exact evaluation): ``r + gamma p_A J' p_B^T``;
- :class:`ResponseOperator` (one side chooses: the exact best response): ``r + gamma
  opt_k E_k[J']``, the expectation under every allocation taken in the Fourier domain of the
  responding team's count lattice (:func:`~mftg_cli.finite.laws.expectations`), after the
  opponent's law has been contracted with ``J'`` in the count domain;
- :class:`GameOperator` (both choose: the finite game): the stage matrices ``M = r + gamma P_A
  J' P_B^T`` of three tables at once, reduced by max-min (``pure_lower``), the matrix-game
  value (``value``) and min-max (``pure_upper``).

Each implements :class:`~mftg_cli.finite.engine.StageOperator`. For the infinite horizon the
stage data (laws, supports, positions of the next states) are built once and every backup only
gathers the table and contracts; the finite horizon builds one ``t`` at a time.

A fixed team is played by a :class:`~mftg_cli.finite.strategies.Strategy`: identical local
policies (``batch``: agents at ``s`` land by ``q = pi . f``) or count allocations
(``allocate_batch``, e.g. a best response), whose law is a sum of multinomials
(:func:`~mftg_cli.finite.laws.grouped_pmf`). Work estimates are in "operations" (the unit of
each command's work limit: complex multiply-adds for the best response, stage and law entries
for the finite game) plus a fixed cost per state and step for the Python work around them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..arrays import BoolArray, ComplexArray, FloatArray, IntArray
from ..coordinator.simplex import grid_counts
from ..game.compiled import CompiledGame, Team
from .counts import next_state_probs
from .engine import (
    BLOCK,
    Backup,
    CountSpace,
    Expansion,
    StateSet,
    csr,
    pad_columns,
    padded_indices,
    pair_keys,
    transition_matrix,
)
from .laws import (
    Lattice,
    allocation_laws,
    allocation_matrix,
    classes,
    expectations,
    merge_actions,
    n_allocations,
    n_allocations_batch,
    pgf_laws,
)
from .matrixgame import SADDLE_TOL, CertifiedGame, MatrixGame, certified_game, matrix_game
from .teamspace import TeamSpace

#: A fixed team's law comes from its generating function on the count lattice unless the lattice
#: has more than this many points per count vector (many states, few agents: 12 states and 4
#: agents give 5^11 points for 1365 count vectors); then multinomials are convolved directly.
LATTICE_FACTOR = 16


# --------------------------------------------------------------------------- fixed teams
def strategy_moves(
    strategy: Any, t: int, K: IntArray, L: IntArray, own: IntArray, P: FloatArray,
    mu: FloatArray, nu: FloatArray,
) -> tuple[IntArray, FloatArray]:  # fmt: skip
    """How a team playing ``strategy`` moves at count pairs ``K: (B, X)``, ``L: (B, Y)`` (their
    empirical mean fields ``mu: (B, X)``, ``nu: (B, Y)``; its own counts ``own``, its kernel
    ``P: (B, S, A, S')``): ``(sizes: (B, M), probs: (B, M, S'))``, the next counts being
    ``sum_m Multinomial(sizes[:, m], probs[:, m])``. An identical local policy ``pi`` gives the
    states as terms (``sizes = own``, ``probs = pi . P``), an allocation strategy the (state,
    action) pairs in C order (``sizes = k[s, a]``, ``probs = P[s, a]``)."""
    nb, ns, na, nz = P.shape
    if getattr(strategy, "allocation", False):
        alloc = np.asarray(strategy.allocate_batch(t, K, L), dtype=np.int64)  # (B, S, A)
        return alloc.reshape(nb, ns * na), P.reshape(nb, ns * na, nz)
    pi = strategy.batch(t, mu, nu)  # (B, S, A)
    return own, next_state_probs(pi, P)


def _law_on_support(law: FloatArray) -> tuple[IntArray, FloatArray]:
    """``law: (B, C)`` -> its positive entries as padded indices ``(B, w)`` and values."""
    idx = padded_indices(law > 0)
    vals = np.take_along_axis(law, np.maximum(idx, 0), axis=1)
    return idx, np.where(idx >= 0, vals, 0.0)


def _fixed_laws(
    game: CompiledGame, space: CountSpace, t: int, states: StateSet, blue: Any, red: Any,
    which: tuple[bool, bool], chunk: int,
) -> tuple[list[tuple[IntArray, FloatArray]], list[tuple[IntArray, FloatArray]], FloatArray,
           FloatArray]:  # fmt: skip
    """The laws of the fixed teams (``which``: blue, red) at the states, chunk by chunk, on their
    supports; and the kernels ``F, G`` at the states."""
    mu, nu = space.pairs(states.ib, states.ir)
    tk = 0 if game.horizon is None else t  # stationary kernels; the strategies at the true t
    F = game.blue_kernel(tk, mu, nu)  # (B, X, U, X')
    G = game.red_kernel(tk, mu, nu)  # (B, Y, V, Y')
    out_b: list[tuple[IntArray, FloatArray]] = []
    out_r: list[tuple[IntArray, FloatArray]] = []
    for lo in range(0, states.size, chunk):
        sl = slice(lo, lo + chunk)
        K, L = space.blue[states.ib[sl]], space.red[states.ir[sl]]
        if which[0]:
            sb, pb = strategy_moves(blue, t, K, L, K, F[sl], mu[sl], nu[sl])
            out_b.append(_law_on_support(space.teams[0].law(sb, pb)))
        if which[1]:
            sr, pr = strategy_moves(red, t, K, L, L, G[sl], mu[sl], nu[sl])
            out_r.append(_law_on_support(space.teams[1].law(sr, pr)))
    return out_b, out_r, F, G


def _cat_padded(parts: list[tuple[IntArray, FloatArray]]) -> tuple[IntArray, FloatArray]:
    w = max(p[0].shape[1] for p in parts)
    idx = np.concatenate([pad_columns(i, w, -1) for i, _ in parts])
    val = np.concatenate([pad_columns(v, w, 0.0) for _, v in parts])
    return idx, val


def _chunks(n: int, per: int) -> range:
    return range(0, n, max(1, BLOCK // max(1, per)))


# --------------------------------------------------------------------------- evaluation
@dataclass
class _EvalStage:
    exp: Expansion
    nxt: StateSet
    pos: IntArray | None  # (B, nb, nr) positions, precomputed for repeated backups


class EvaluationOperator:
    """Both teams play strategies: ``J = r + gamma p_A J' p_B^T`` (exact evaluation).

    ``blue``, ``red``: strategies (``batch`` / ``allocate_batch``); laws by direct convolution,
    ``chunk`` states at a time."""

    K = 1
    #: fixed cost per state and step, in operations (multiply-adds)
    overhead = 200.0

    def __init__(self, game: CompiledGame, blue: Any, red: Any, label: str = "--exact",
                 chunk: int = 2048) -> None:  # fmt: skip
        self.game, self.blue, self.red, self.label, self.chunk = game, blue, red, label, chunk
        self.space: CountSpace | None = None

    def expand(self, t: int, space: CountSpace, states: StateSet) -> Expansion:
        self.space = space
        pb, pr, _, _ = _fixed_laws(self.game, space, t, states, self.blue, self.red,
                                   (True, True), self.chunk)  # fmt: skip
        bi, bl = _cat_padded(pb)
        ri, rl = _cat_padded(pr)
        return Expansion(bi, ri, bl, rl)

    def work(self, exp: Expansion) -> float:
        return float(exp.size) * (2.0 * exp.blue.shape[1] * exp.red.shape[1] + self.overhead)

    def setup_work(self, exp: Expansion) -> float:
        return 0.0

    def memory(self, exp: Expansion) -> float:
        return 24.0 * exp.size * exp.blue.shape[1] * exp.red.shape[1]

    def describe(self, exp: Expansion | None) -> str:
        return ""

    def prepare(self, t: int, exp: Expansion, nxt: StateSet) -> _EvalStage:
        return _EvalStage(exp, nxt, None)

    def _pos(self, stage: _EvalStage, sl: slice) -> IntArray:
        assert self.space is not None
        if stage.pos is not None:
            return stage.pos[sl]
        return stage.nxt.find(pair_keys(self.space, stage.exp.blue[sl], stage.exp.red[sl]))

    def backup(self, stage: object, r: FloatArray, gamma: float, J: FloatArray) -> Backup:
        assert isinstance(stage, _EvalStage)
        exp = stage.exp
        assert exp.blue_law is not None and exp.red_law is not None
        v = np.empty(exp.size)
        for lo in _chunks(exp.size, exp.blue.shape[1] * exp.red.shape[1]):
            sl = slice(lo, lo + max(1, BLOCK // max(1, exp.blue.shape[1] * exp.red.shape[1])))
            Jx = J[0][self._pos(stage, sl)]  # (B, nb, nr)
            v[sl] = np.einsum("bi,bij,bj->b", exp.blue_law[sl], Jx, exp.red_law[sl])
        return Backup((r + gamma * v)[None, :])

    def matrix(self, stage: _EvalStage) -> Any:
        """``P: (n, n)`` sparse, row-stochastic: the joint law of the next state from each state
        of a closed set (``stage.nxt`` is the set itself)."""
        import scipy.sparse as sp

        exp = stage.exp
        assert exp.blue_law is not None and exp.red_law is not None
        rows, cols, vals = [], [], []
        per = exp.blue.shape[1] * exp.red.shape[1]
        for lo in _chunks(exp.size, per):
            sl = slice(lo, lo + max(1, BLOCK // max(1, per)))
            pos = self._pos(stage, sl)
            w = exp.blue_law[sl][:, :, None] * exp.red_law[sl][:, None, :]
            ok = (pos < stage.nxt.size) & (w > 0)
            b = np.broadcast_to(np.arange(sl.start, sl.start + pos.shape[0])[:, None, None],
                                pos.shape)  # fmt: skip
            rows.append(b[ok])
            cols.append(pos[ok])
            vals.append(w[ok])
        n = stage.nxt.size
        return sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        )


# --------------------------------------------------------------------------- best response
def _team(game: CompiledGame, side: str) -> Team:
    return game.blue if side == "blue" else game.red


def _other(side: str) -> str:
    return "red" if side == "blue" else "blue"


def response_work(own_counts: IntArray, rep: IntArray, m_own: int, m_opp: int) -> float:
    """Estimated complex multiply-adds of one backward step of the best response over these
    joint states: ``sum m_own * (allocations + m_opp)`` (``own_counts: (B, S)``, ``rep: (B, S,
    A)`` from :func:`~mftg_cli.finite.laws.merge_actions`, ``m_own`` the responding team's half
    spectrum, ``m_opp`` a cost per state on the opponent's side, 0 for none)."""
    key = np.concatenate([own_counts, rep.reshape(rep.shape[0], -1)], axis=1)
    if key.shape[0] == 0:
        return 0.0
    rows, mult = np.unique(key, axis=0, return_counts=True)
    S = own_counts.shape[1]
    total = 0.0
    for row, k in zip(rows, mult, strict=True):
        n_alloc = n_allocations(row[:S], classes(row[S:].reshape(rep.shape[1:])))
        total += float(k) * m_own * (n_alloc + m_opp)
    return total


@dataclass
class _Group:
    """States sharing own counts and merged-action pattern (so the same allocations)."""

    sel: IntArray
    cls: list[IntArray]
    comps: list[IntArray]
    n_alloc: int
    step: int


@dataclass
class _ResponseStage:
    exp: Expansion
    nxt: StateSet
    groups: list[_Group]
    place: IntArray  # (B, n_own) own lattice index of each own next count (-1 pads)
    pos: IntArray | None
    choice: IntArray | None = None  # the last backup's allocations (B, S, A)


class ResponseOperator:
    """Team ``side`` chooses allocations against the other team's fixed ``opponent`` strategy:
    ``J = r + gamma opt_k E_k[J']`` (``opt``: max for Blue, min for Red; ties to the first
    allocation in order). ``choice``: the optimal allocations ``(B, S, A)``."""

    K = 1
    #: fixed cost per state and step (Python work per group and chunk), in complex
    #: multiply-adds: a state-step costs at least this whatever its allocations
    overhead = 5e4

    def __init__(self, game: CompiledGame, side: str, opponent: Any, label: str,
                 block: int = BLOCK) -> None:  # fmt: skip
        self.game, self.side, self.opponent, self.label, self.block = (
            game, side, opponent, label, block)  # fmt: skip
        self.own, self.opp = _team(game, side), _team(game, _other(side))
        self.sign = 1.0 if side == "blue" else -1.0
        self.space: CountSpace | None = None
        self._lat: Lattice | None = None
        self._opp_lat: Lattice | None = None
        self.m_opp = 1
        #: allocations evaluated over all backups, and the work estimated for the expansions
        self.evaluated = 0
        self.work_done = 0.0

    def lattices(self, space: CountSpace) -> Lattice:
        """The responding team's count lattice (callers check its size first)."""
        if self._lat is None or self.space is not space:
            self._lat = space.team(self.side).lattice
            self.m_opp = space.team(_other(self.side)).lattice_size
        self.space = space
        return self._lat

    def _own_counts(self, space: CountSpace, states: StateSet) -> IntArray:
        return space.blue[states.ib] if self.side == "blue" else space.red[states.ir]

    def expand(self, t: int, space: CountSpace, states: StateSet) -> Expansion:
        self.lattices(space)  # before the work estimate, which reads the lattice
        mu, nu = space.pairs(states.ib, states.ir)
        own = self.own
        K_own = self.game.kernel(own, t, mu, nu)  # (B, S, A, S)
        rep = merge_actions(K_own, own.available)
        counts = self._own_counts(space, states)
        e_own = np.any((K_own > 0) & own.available[None, :, :, None], axis=2)
        own_idx = padded_indices(space.team(self.side).support(counts, e_own))
        opp_idx, opp_law = self._opponent_law(t, space, states, mu, nu)
        data = {"K": K_own, "rep": rep, "own": states.ib if self.side == "blue" else states.ir}
        if self.side == "blue":
            exp = Expansion(own_idx, opp_idx, None, opp_law, data)
        else:
            exp = Expansion(opp_idx, own_idx, opp_law, None, data)
        self.work_done += self.work(exp)
        return exp

    def _opponent_law(self, t: int, space: CountSpace, states: StateSet, mu: FloatArray,
                      nu: FloatArray) -> tuple[IntArray, FloatArray]:  # fmt: skip
        """The deployed team's next-count law on its support (Gale's condition on where its
        agents may land under ``q = pi . f``), from its generating function on its lattice (the
        states' counts differ, so one FFT each beats convolving multinomials)."""
        opp = self.opp
        ts = space.team(_other(self.side))
        counts = space.red[states.ir] if self.side == "blue" else space.blue[states.ib]
        P = self.game.kernel(opp, t, mu, nu)  # (B, S_opp, A_opp, S_opp)
        pi = np.asarray(self.opponent.batch(t, mu, nu), dtype=np.float64)
        q = next_state_probs(pi, P)  # (B, S_opp, S_opp)
        c_opp = counts_size = ts.size
        if ts.lattice_size > LATTICE_FACTOR * counts_size:
            # many states and few agents: the lattice dwarfs the count vectors, convolve instead
            law_full = np.concatenate([ts.law(counts[lo : lo + 2048], q[lo : lo + 2048])
                                       for lo in range(0, states.size, 2048)])  # fmt: skip
            return _law_on_support(law_full)
        L = ts.lattice
        idx = padded_indices(ts.support(counts, q > 0))
        law = np.zeros(idx.shape)
        step = max(1, BLOCK // max(1, opp.n_states * L.size + c_opp))
        for lo in range(0, states.size, step):
            sl = slice(lo, lo + step)
            full = pgf_laws(q[sl], counts[sl], L)  # (b, C_opp)
            law[sl] = np.take_along_axis(full, np.maximum(idx[sl], 0), axis=1)
        return idx, np.where(idx >= 0, law, 0.0)

    def _own_idx(self, exp: Expansion) -> IntArray:
        return exp.blue if self.side == "blue" else exp.red

    def work(self, exp: Expansion) -> float:
        """Per state: the allocations' expectations ``H_own * allocations`` (complex
        multiply-adds), the opponent's contraction on the supports ``nb * nr``, the FFT of the
        result ``M_own log2 M_own``, and :attr:`overhead`."""
        if exp.size == 0:
            return self.overhead
        assert self.space is not None and self._lat is not None
        lat = self._lat
        counts = lat.counts[self._own_counts_of(exp)]
        w = response_work(counts, exp.data["rep"], lat.half.size, 0)
        per = exp.blue.shape[1] * exp.red.shape[1] + lat.size * np.log2(lat.size + 1.0)
        return w + (per + self.overhead) * exp.size

    def _own_counts_of(self, exp: Expansion) -> IntArray:
        return exp.data["own"] if "own" in exp.data else np.zeros(0, np.int64)

    def setup_work(self, exp: Expansion) -> float:
        return 0.0

    def memory(self, exp: Expansion) -> float:
        assert self._lat is not None
        per = exp.blue.shape[1] * exp.red.shape[1]
        return 8.0 * exp.size * (per + 3 * self._lat.size) + 16.0 * self.block

    def describe(self, exp: Expansion | None) -> str:
        return ""

    def prepare(self, t: int, exp: Expansion, nxt: StateSet) -> _ResponseStage:
        assert self._lat is not None
        lat = self._lat
        own_idx = self._own_idx(exp)
        counts_idx = exp.data["own"]
        rep = exp.data["rep"]
        key = np.concatenate([counts_idx[:, None], rep.reshape(rep.shape[0], -1)], axis=1)
        _, group = np.unique(key, axis=0, return_inverse=True)
        group = group.reshape(-1)
        order = np.argsort(group, kind="stable")
        cuts = np.flatnonzero(np.diff(group[order])) + 1
        groups = []
        for sel in np.split(order, cuts):
            c = lat.counts[counts_idx[sel[0]]]
            cls = classes(rep[sel[0]])
            comps = [grid_counts(len(cl), int(c[s])) for s, cl in enumerate(cls)]
            n_alloc = int(np.prod([x.shape[0] for x in comps]))
            per_b = lat.half.size * (n_alloc + 2 * sum(x.shape[0] for x in comps))
            groups.append(_Group(sel, cls, comps, n_alloc, max(1, self.block // max(1, per_b))))
        place = np.where(own_idx >= 0, lat.index[np.maximum(own_idx, 0)], -1)
        stage = _ResponseStage(exp, nxt, groups, place, None)
        if self.game.kind.infinite:  # repeated backups: find the next states once
            self.precompute(stage)
        return stage

    def precompute(self, stage: _ResponseStage) -> None:
        """Positions of every state's next states, kept for repeated backups."""
        assert self.space is not None
        stage.pos = stage.nxt.find(pair_keys(self.space, stage.exp.blue, stage.exp.red))

    def backup(self, stage: object, r: FloatArray, gamma: float, J: FloatArray) -> Backup:
        assert isinstance(stage, _ResponseStage) and self.space is not None
        assert self._lat is not None
        lat, exp = self._lat, stage.exp
        B = exp.size
        what = self._spectrum(stage, J[0])  # (B, H)
        best = np.empty(B)
        S, A = self.own.n_states, self.own.n_actions
        alloc = np.empty((B, S, A), dtype=np.int64)
        K_own = exp.data["K"]
        for g in stage.groups:
            for lo in range(0, g.sel.size, g.step):
                b = g.sel[lo : lo + g.step]
                e = expectations(K_own[b], g.cls, g.comps, what[b], lat)  # (Bc, n_alloc)
                k = np.argmax(self.sign * e, axis=1)
                best[b] = e[np.arange(b.size), k]
                alloc[b] = allocation_matrix(k, g.cls, g.comps, S, A)
            self.evaluated += g.n_alloc * g.sel.size
        stage.choice = alloc
        return Backup((r + gamma * best)[None, :], alloc)

    def policy_matrices(self, stage: object) -> list[Any]:
        """The transition matrix of the closed set under the last backup's allocations (the
        responding team's law of each chosen allocation from its generating function)."""
        assert isinstance(stage, _ResponseStage) and stage.choice is not None
        assert self._lat is not None and self.space is not None
        lat, exp = self._lat, stage.exp
        S, A = self.own.n_states, self.own.n_actions
        K = exp.data["K"].reshape(exp.size, S * A, -1)
        own_idx = self._own_idx(exp)
        law = np.zeros(own_idx.shape)
        step = max(1, BLOCK // max(1, S * A * lat.size))
        for lo in range(0, exp.size, step):
            sl = slice(lo, lo + step)
            full = pgf_laws(K[sl], stage.choice[sl].reshape(-1, S * A), lat)
            law[sl] = np.take_along_axis(full, np.maximum(own_idx[sl], 0), axis=1)
        law = np.where(own_idx >= 0, law, 0.0)
        if stage.pos is None:
            self.precompute(stage)
        assert stage.pos is not None
        opp_law = exp.blue_law if self.side == "red" else exp.red_law
        assert opp_law is not None
        pa, pb = (opp_law, law) if self.side == "red" else (law, opp_law)
        n = stage.nxt.size
        return [csr(n, [transition_matrix(n, stage.pos, pa, pb)])]

    def _spectrum(self, stage: _ResponseStage, J: FloatArray) -> ComplexArray:
        """``(B, H)``: per state the FFT, on the responding team's half spectrum, of
        ``w(c') = E_opp[J'(opp', c')]`` over its next counts ``c'``."""
        assert self._lat is not None and self.space is not None
        lat, exp = self._lat, stage.exp
        B = exp.size
        what = np.empty((B, lat.half.size), dtype=np.complex128)
        per = exp.blue.shape[1] * exp.red.shape[1] + lat.size
        step = max(1, BLOCK // max(1, per))
        for lo in range(0, B, step):
            sl = slice(lo, lo + step)
            if stage.pos is not None:
                pos = stage.pos[sl]
            else:
                pos = stage.nxt.find(pair_keys(self.space, exp.blue[sl], exp.red[sl]))
            Jx = J[pos]  # (b, nb, nr)
            if self.side == "red":
                assert exp.blue_law is not None
                w = np.einsum("bi,bij->bj", exp.blue_law[sl], Jx)
            else:
                assert exp.red_law is not None
                w = np.einsum("bij,bj->bi", Jx, exp.red_law[sl])
            place = stage.place[sl]
            arr = np.zeros((w.shape[0], lat.size + 1))
            np.put_along_axis(arr, np.where(place >= 0, place, lat.size), w, axis=1)
            arr = arr[:, : lat.size]
            if lat.ndim == 0:
                what[sl] = arr
            else:
                axes = tuple(range(1, lat.ndim + 1))
                spec = np.fft.fftn(arr.reshape(-1, *lat.shape), axes=axes)
                what[sl] = spec.reshape(-1, lat.size)[:, lat.half]
        return what


# --------------------------------------------------------------------------- the finite game
#: Which of the three tables: max-min over deterministic allocations, the matrix-game value over
#: mixed allocations, min-max.
KINDS = ("pure_lower", "value", "pure_upper")


@dataclass
class Stage:
    """The stage game at one joint count state.

    ``blue_alloc: (nA, X, U)``, ``red_alloc: (nB, Y, V)``: one representative allocation per
    distinct next-count law, in allocation order; ``P_A: (nA, C1)``, ``P_B: (nB, C2)`` their laws;
    ``M: (K, nA, nB)`` the stage matrices ``r_t + gamma P_A J_{t+1}[k] P_B^T`` for the ``K``
    given continuation tables.
    """

    blue_alloc: IntArray
    red_alloc: IntArray
    P_A: FloatArray
    P_B: FloatArray
    M: FloatArray


def stage_matrices(
    game: CompiledGame,
    m: IntArray,
    n: IntArray,
    F: FloatArray,
    G: FloatArray,
    r: float,
    gamma: float,
    J: FloatArray,
    L1: Lattice,
    L2: Lattice,
    sup: tuple[BoolArray, BoolArray] | None = None,
) -> tuple[Stage, IntArray, IntArray]:
    """The stage game at ``(m, n)``: ``F: (X, U, X')``, ``G: (Y, V, Y')`` the kernels there,
    ``r`` the reward, ``J``: a function ``(sup_a, sup_b) -> (K, |sup_a|, |sup_b|)`` continuation
    values on the supports (a callable), or an array ``(K, C1, C2)``. Returns the stage and the
    supports' indices."""
    rep_a = merge_actions(F[None], game.blue.available)[0]
    rep_b = merge_actions(G[None], game.red.available)[0]
    if sup is None:
        e_a = np.any((F > 0) & game.blue.available[:, :, None], axis=1)
        e_b = np.any((G > 0) & game.red.available[:, :, None], axis=1)
        sup = (TeamSpace.of_counts(game.blue, m).support(m[None], e_a[None])[0],
               TeamSpace.of_counts(game.red, n).support(n[None], e_b[None])[0])  # fmt: skip
    sup_a, sup_b = sup
    alloc_a, P_A = allocation_laws(F, m, rep_a, L1, sup_a)
    alloc_b, P_B = allocation_laws(G, n, rep_b, L2, sup_b)
    ia, ib = np.flatnonzero(sup_a), np.flatnonzero(sup_b)
    Jsub = J(ia, ib) if callable(J) else np.nan_to_num(J[:, sup_a][:, :, sup_b], nan=0.0)
    M = r + gamma * np.matmul(np.matmul(P_A[:, sup_a], Jsub), P_B[:, sup_b].T)  # (K, nA, nB)
    return Stage(alloc_a, alloc_b, P_A, P_B, M), ia, ib


@dataclass
class GameDetail:
    """The stage game at one state with its reductions: Blue's first max-min row ``i_lo``, Red's
    first min-max column ``j_up`` and the matrix game of the ``value`` table."""

    stage: Stage
    i_lo: int
    j_up: int
    game: MatrixGame | CertifiedGame


@dataclass
class _Chunk:
    """Consecutive states of a closed set, from ``lo``, padded to common sizes: ``P_A: (B, nA,
    nb)``, ``P_BT: (B, nr, nB)``, ``pos: (B, nb, nr)``, ``n_rows, n_cols: (B,)`` the real
    allocations. Padded next counts have zero probability (and the appended zero state); padded
    allocations repeat the first one, so a stage matrix's padded rows and columns are copies of
    real ones, which change none of max-min, value and min-max."""

    lo: int
    P_A: FloatArray
    P_BT: FloatArray
    pos: IntArray
    n_rows: IntArray
    n_cols: IntArray
    buffers: tuple[FloatArray, FloatArray, FloatArray] | None = None
    #: the last backup's selections per table: next-count laws ``(3, B, nb)``, ``(3, B, nr)``
    policy: tuple[FloatArray, FloatArray] | None = None


def _pad_chunk(laws: list[tuple[FloatArray, FloatArray, IntArray]], peak: tuple[int, int, int, int],
               sentinel: int, lo: int) -> _Chunk:  # fmt: skip
    nA, nb, nB, nr = peak
    B = len(laws)
    P_A, P_BT = np.zeros((B, nA, nb)), np.zeros((B, nr, nB))
    pos = np.full((B, nb, nr), sentinel, dtype=np.int64)
    n_rows, n_cols = np.empty(B, dtype=np.int64), np.empty(B, dtype=np.int64)
    for k, (a, b, p) in enumerate(laws):
        P_A[k, : a.shape[0], : a.shape[1]] = a
        P_A[k, a.shape[0] :, : a.shape[1]] = a[0]
        P_BT[k, : b.shape[1], : b.shape[0]] = b.T
        P_BT[k, : b.shape[1], b.shape[0] :] = b[0][:, None]
        pos[k, : p.shape[0], : p.shape[1]] = p
        n_rows[k], n_cols[k] = a.shape[0], b.shape[0]
    return _Chunk(lo, P_A, P_BT, pos, n_rows, n_cols)


@dataclass
class _GameStage:
    t: int
    exp: Expansion
    nxt: StateSet
    # infinite horizon: every state's laws, padded in chunks, and the matrix games' warm starts
    chunks: list[_Chunk] | None = None
    warm: list[tuple[IntArray, IntArray] | None] | None = None


class GameOperator:
    """Both teams choose allocations: the three tables of :data:`KINDS` (``K = 3``).

    A finite horizon builds each state's stage when it is backed up (laws by the generating
    function, :func:`stage_matrices`) and reduces it exactly as the finite value always has (one
    LP per stage without a pure saddle, :func:`~mftg_cli.finite.matrixgame.matrix_game`). The
    infinite horizon builds every stage's laws once and solves the value table's matrix games
    with certified errors, warm-started from the previous iteration's supports
    (:func:`~mftg_cli.finite.matrixgame.certified_game`)."""

    K = 3
    #: fixed cost per state and step (one stage game built and reduced in Python), in the
    #: finite game's operations (stage and law entries): about 0.2 ms at ~3e7 per second
    overhead = 5000.0
    #: the same for one state of an infinite-horizon iteration (laws built once)
    iteration_overhead = 300.0

    def __init__(self, game: CompiledGame, label: str, describe: Any = None) -> None:
        self.game, self.label = game, label
        self._describe = describe
        self.lats: tuple[Lattice, Lattice] | None = None
        self.space: CountSpace | None = None
        self.detail: GameDetail | None = None
        #: stage games solved by an LP; allocation pairs and work of the expansions
        self.lps = 0
        self.pairs = 0.0
        self.work_done = 0.0

    def lattices(self, space: CountSpace) -> tuple[Lattice, Lattice]:
        if self.lats is None or self.space is not space:
            self.lats = (space.teams[0].lattice, space.teams[1].lattice)
        self.space = space
        return self.lats

    def expand(self, t: int, space: CountSpace, states: StateSet) -> Expansion:
        L1, L2 = self.lattices(space)
        mu, nu = space.pairs(states.ib, states.ir)
        F = self.game.kernel(self.game.blue, t, mu, nu)  # (B, X, U, X')
        G = self.game.kernel(self.game.red, t, mu, nu)  # (B, Y, V, Y')
        n_a = n_allocations_batch(L1.counts[states.ib], merge_actions(F, self.game.blue.available))
        n_b = n_allocations_batch(L2.counts[states.ir], merge_actions(G, self.game.red.available))
        e_a = np.any((F > 0) & self.game.blue.available[None, :, :, None], axis=2)
        e_b = np.any((G > 0) & self.game.red.available[None, :, :, None], axis=2)
        sup_a = space.teams[0].support(L1.counts[states.ib], e_a)
        sup_b = space.teams[1].support(L2.counts[states.ir], e_b)
        data = {"F": F, "G": G, "n_a": n_a, "n_b": n_b, "ib": states.ib, "ir": states.ir}
        exp = Expansion(padded_indices(sup_a), padded_indices(sup_b), None, None, data)
        self.pairs += float(np.sum(n_a * n_b))
        self.work_done += self.work(exp)
        return exp

    def _law_work(self, exp: Expansion) -> float:
        assert self.lats is not None
        L1, L2 = self.lats
        n_a, n_b = exp.data["n_a"], exp.data["n_b"]
        return float(np.sum(n_a * n_b + n_a * L1.size + n_b * L2.size))

    def work(self, exp: Expansion) -> float:
        """Finite horizon: stage entries ``nA nB`` plus law entries ``nA M1 + nB M2`` per state;
        an infinite-horizon iteration: the stage entries (laws are built once)."""
        if exp.size == 0:
            return self.overhead
        if self.game.kind.infinite:
            n_a, n_b = exp.data["n_a"], exp.data["n_b"]
            return float(np.sum(3 * n_a * n_b)) + self.iteration_overhead * exp.size
        return self._law_work(exp) + self.overhead * exp.size

    def setup_work(self, exp: Expansion) -> float:
        return self._law_work(exp) + self.overhead * exp.size

    def memory(self, exp: Expansion) -> float:
        """Bytes of the largest stage (finite: three matrices and an LP copy, the PGFs, their FFT
        and the laws), or of every stage's laws on their supports (infinite)."""
        assert self.lats is not None
        L1, L2 = self.lats
        n_a, n_b = exp.data["n_a"], exp.data["n_b"]
        peak = float(np.max(stage_memory(n_a, n_b, L1.size, L2.size))) if exp.size else 0.0
        if not self.game.kind.infinite:
            return peak
        nb, nr = exp.blue.shape[1], exp.red.shape[1]
        return peak + 8.0 * float(np.sum(n_a * nb + n_b * nr + nb * nr + 3 * n_a * n_b))

    def describe(self, exp: Expansion | None) -> str:
        est = "" if self._describe is None else f" ({self._describe})"
        if exp is None or exp.size == 0:
            return est
        return (
            f"; {int(np.max(exp.data['n_a'])):,} x {int(np.max(exp.data['n_b'])):,} allocations "
            f"at most per state{est}"
        )

    def prepare(self, t: int, exp: Expansion, nxt: StateSet) -> _GameStage:
        st = _GameStage(t, exp, nxt)
        if not self.game.kind.infinite:
            return st
        # Infinite horizon: the laws do not change between iterations (stationary kernels), so
        # every state's are built once, padded into chunks of states that are backed up as one
        # batch: P_A (B, nA, nb), P_B^T (B, nr, nB), positions (B, nb, nr) of the next states
        # (pads: zero laws, the appended zero state), and the number of real rows and columns.
        assert self.space is not None and self.lats is not None
        L1, L2 = self.lats
        F, G = exp.data["F"], exp.data["G"]
        laws: list[tuple[FloatArray, FloatArray, IntArray]] = []
        for b in range(exp.size):
            ia, ib = exp.blue[b][exp.blue[b] >= 0], exp.red[b][exp.red[b] >= 0]
            sup_a = np.zeros(L1.counts.shape[0], dtype=bool)
            sup_b = np.zeros(L2.counts.shape[0], dtype=bool)
            sup_a[ia], sup_b[ib] = True, True
            m, n = L1.counts[exp.data["ib"][b]], L2.counts[exp.data["ir"][b]]
            rep_a = merge_actions(F[b][None], self.game.blue.available)[0]
            rep_b = merge_actions(G[b][None], self.game.red.available)[0]
            _, P_A = allocation_laws(F[b], m, rep_a, L1, sup_a)
            _, P_B = allocation_laws(G[b], n, rep_b, L2, sup_b)
            pos = nxt.find(ia[:, None] * self.space.C2 + ib[None, :])
            laws.append((P_A[:, ia], P_B[:, ib], pos))
        st.chunks = []
        lo = 0
        while lo < exp.size:
            hi, peak = lo, (0, 0, 0, 0)
            while hi < exp.size:
                P_A, P_B, _ = laws[hi]
                cand = (max(peak[0], P_A.shape[0]), max(peak[1], P_A.shape[1]),
                        max(peak[2], P_B.shape[0]), max(peak[3], P_B.shape[1]))  # fmt: skip
                size = (hi - lo + 1) * (3 * cand[0] * cand[2] + cand[0] * cand[1]
                                        + cand[2] * cand[3] + 3 * cand[1] * cand[3])  # fmt: skip
                if hi > lo and size > BLOCK:
                    break
                peak, hi = cand, hi + 1
            st.chunks.append(_pad_chunk(laws[lo:hi], peak, nxt.size, lo))
            lo = hi
        st.warm = [None] * exp.size
        return st

    def _sub(self, nxt: StateSet, J: FloatArray) -> Any:
        assert self.space is not None
        C2 = self.space.C2

        def sub(ia: IntArray, ib: IntArray) -> FloatArray:
            out: FloatArray = J[:, nxt.find(ia[:, None] * C2 + ib[None, :])]
            return out

        return sub

    def backup(self, stage: object, r: FloatArray, gamma: float, J: FloatArray) -> Backup:
        assert isinstance(stage, _GameStage)
        if stage.chunks is not None:
            return self._backup_stationary(stage, r, gamma, J)
        assert self.lats is not None
        L1, L2 = self.lats
        exp = stage.exp
        F, G = exp.data["F"], exp.data["G"]
        ib, ir = exp.data["ib"], exp.data["ir"]
        out = np.empty((3, exp.size))
        sub = self._sub(stage.nxt, J)
        for b in range(exp.size):
            sup_a = np.zeros(L1.counts.shape[0], dtype=bool)
            sup_b = np.zeros(L2.counts.shape[0], dtype=bool)
            sup_a[exp.blue[b][exp.blue[b] >= 0]] = True
            sup_b[exp.red[b][exp.red[b] >= 0]] = True
            st, _, _ = stage_matrices(self.game, L1.counts[ib[b]], L2.counts[ir[b]], F[b], G[b],
                                      float(r[b]), gamma, sub, L1, L2, (sup_a, sup_b))  # fmt: skip
            lo_m, val_m, up_m = st.M[0], st.M[1], st.M[2]
            i_lo = int(np.argmax(lo_m.min(axis=1)))
            j_up = int(np.argmin(up_m.max(axis=0)))
            mg = matrix_game(val_m)
            self.lps += int(mg.lp)
            out[0, b] = lo_m[i_lo].min()
            out[1, b] = mg.value
            out[2, b] = up_m[:, j_up].max()
            if exp.size == 1 and stage.t == 0:
                self.detail = GameDetail(st, i_lo, j_up, mg)
        return Backup(out)

    def _backup_stationary(self, st: _GameStage, r: FloatArray, gamma: float,
                           J: FloatArray) -> Backup:  # fmt: skip
        """One Shapley iteration of all three tables, chunk by chunk: the stage matrices of a
        chunk at once, the pure max-min and min-max by masked reductions, the value by the pure
        saddle where there is one and :func:`certified_game` (warm-started) elsewhere."""
        assert st.chunks is not None and st.warm is not None
        out = np.empty((3, st.exp.size))
        err = 0.0
        for c in st.chunks:
            sl = slice(c.lo, c.lo + c.n_rows.size)
            B, nA, nb = c.P_A.shape
            nr, nB = c.P_BT.shape[1:]
            if c.buffers is None:  # reused every iteration: fresh large arrays cost page faults
                c.buffers = (np.empty((3, B, nb, nr)), np.empty((B, 3, nA, nr)),
                             np.empty((B, 3, nA, nB)))  # fmt: skip
            bJ, bA, M = c.buffers
            np.take(J, c.pos, axis=1, out=bJ)
            np.matmul(c.P_A[:, None], np.moveaxis(bJ, 0, 1), out=bA)
            np.matmul(bA, c.P_BT[:, None], out=M)  # (B, 3, nA, nB)
            M *= gamma
            M += r[sl, None, None, None]
            # padded rows and columns repeat the first: plain reductions
            rowmin = M[:, :2].min(axis=3)  # (B, 2, nA): tables 0, 1
            colmax = M[:, 1:].max(axis=2)  # (B, 2, nB): tables 1, 2
            i_lo, j_up = rowmin.argmax(axis=2), colmax.argmin(axis=2)  # first maximin / minimax
            ar = np.arange(B)
            lo = rowmin[ar[:, None], np.arange(2)[None, :], i_lo]  # (B, 2)
            hi = colmax[ar[:, None], np.arange(2)[None, :], j_up]
            out[0, sl], out[2, sl] = lo[:, 0], hi[:, 1]
            # the selections (policy evaluation): table 0 Blue's max-min row and Red's reply to
            # it, table 2 Red's min-max column and Blue's reply, table 1 the saddle or mixtures
            i0 = i_lo[:, 0]
            j0 = M[ar, 0, i0, :].argmin(axis=1)
            j2 = j_up[:, 1]
            i2 = M[ar, 2, :, j2].argmax(axis=1)
            pa = np.stack([c.P_A[ar, i0], c.P_A[ar, i_lo[:, 1]], c.P_A[ar, i2]])  # (3, B, nb)
            pb = np.stack([c.P_BT[ar, :, j0], c.P_BT[ar, :, j_up[:, 0]], c.P_BT[ar, :, j2]])
            scale = 1.0 + np.abs(M[:, 1]).max(axis=(1, 2))
            v_lo, v_hi = lo[:, 1], hi[:, 0]
            gap = v_hi - v_lo
            saddle = gap <= SADDLE_TOL * scale
            out[1, sl] = v_lo
            if saddle.any():
                err = max(err, float(np.max(gap[saddle])))
            for b in np.flatnonzero(~saddle):
                i = c.lo + int(b)
                na, nb_ = int(c.n_rows[b]), int(c.n_cols[b])
                cg = certified_game(M[b, 1, :na, :nb_], st.warm[i])
                st.warm[i] = (cg.rows, cg.cols)
                self.lps += int(cg.lp)
                out[1, i] = cg.value
                err = max(err, cg.error)
                pa[1, b] = cg.x @ c.P_A[b, :na]
                pb[1, b] = c.P_BT[b, :, :nb_] @ cg.y
            c.policy = (pa, pb)
        return Backup(out, eps=np.array([0.0, err, 0.0]))

    def policy_matrices(self, stage: object) -> list[Any]:
        """Per table, the transition matrix of the closed set under the last backup's
        selections (:func:`~mftg_cli.finite.engine.value_iteration`'s acceleration)."""
        assert isinstance(stage, _GameStage) and stage.chunks is not None
        n = stage.nxt.size
        mats = []
        for k in range(3):
            parts = []
            for c in stage.chunks:
                assert c.policy is not None
                parts.append(transition_matrix(n, c.pos, c.policy[0][k], c.policy[1][k], c.lo))
            mats.append(csr(n, parts))
        return mats

    def stationary_detail(self, st: _GameStage, i: int, r: float, gamma: float,
                          J: FloatArray) -> GameDetail:  # fmt: skip
        """The stage game at state ``i`` of a closed set under the final table ``J: (3, n)``."""
        assert self.lats is not None and self.space is not None
        L1, L2 = self.lats
        exp = st.exp
        sup_a = np.zeros(L1.counts.shape[0], dtype=bool)
        sup_b = np.zeros(L2.counts.shape[0], dtype=bool)
        sup_a[exp.blue[i][exp.blue[i] >= 0]] = True
        sup_b[exp.red[i][exp.red[i] >= 0]] = True
        m, n = L1.counts[exp.data["ib"][i]], L2.counts[exp.data["ir"][i]]
        sub = self._sub(st.nxt, np.concatenate([J, np.zeros((3, 1))], axis=1))
        stage, _, _ = stage_matrices(self.game, m, n, exp.data["F"][i], exp.data["G"][i], r,
                                     gamma, sub, L1, L2, (sup_a, sup_b))  # fmt: skip
        i_lo = int(np.argmax(stage.M[0].min(axis=1)))
        j_up = int(np.argmin(stage.M[2].max(axis=0)))
        warm = None if st.warm is None else st.warm[i]
        return GameDetail(stage, i_lo, j_up, certified_game(stage.M[1], warm))


def stage_memory(n_a: FloatArray, n_b: FloatArray, m1: int, m2: int) -> FloatArray:
    """Peak bytes of one stage: three matrices and an LP copy ``(nA, nB)``, and the complex PGFs,
    their FFT and the laws of each team's allocations ``(nA, M1)``, ``(nB, M2)``."""
    out: FloatArray = 8.0 * 4 * n_a * n_b + 40.0 * (n_a * m1 + n_b * m2)
    return out
