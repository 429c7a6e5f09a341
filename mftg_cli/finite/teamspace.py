"""One finite team's count space: the product of its sub-populations' count spaces (issue 18).

A finite team of ``N`` agents split into sub-populations of ``N_1, ..., N_P`` agents over their
own states (``S_p`` each; a plain team is one sub-population of ``N`` agents) is, under
count-based play, its count vector ``c: (X,)``, the concatenation of the sub-populations' count
vectors ``c^p: (S_p,)`` with ``sum c^p = N_p``. Agents never leave their sub-population (the
kernel is block-diagonal), so the team's count vectors are exactly the tuples of one count
vector per sub-population: ``C = C_1 ... C_P`` of them (``C_p = C(N_p + S_p - 1, S_p - 1)``),
listed in lexicographic order of the factor indices ``(i_1, ..., i_P)`` (the first slowest), each
factor in :func:`~mftg_cli.coordinator.simplex.grid_counts` order. The empirical mean field is
the block vector ``c^p / N_p`` (what ``game.kernel``, ``game.reward`` and the coordinator take).

This is the one place where sub-populations enter the count-space engine
(:mod:`mftg_cli.finite.engine`): given the joint count state, each sub-population's agents move
independently of the others' (block-diagonal kernel), so the next counts' law is the product of
the sub-populations' laws, their support the product of their supports (Gale's condition per
block), and their generating function on the product lattice ``prod_p {0..N_p}^(S_p - 1)`` the
product of theirs (:func:`~mftg_cli.finite.laws.product_lattice`). Everything the stage
operators do with a team (laws, supports, the Fourier-domain expectations, allocations per
state) goes through a :class:`TeamSpace`; a team of one sub-population gives the arrays of the
plain code path (the same count vectors, index, lattice and laws, bit for bit).

Sizes: ``N`` agents are split by :func:`split_by_shares` (largest remainder of ``share * N``
with the shares read as the decimals they are written as and scaled to sum to 1 exactly; exact
ties to the sub-population written first: the sizes always sum to ``N``) or given per
sub-population; each sub-population needs at least one agent.

Shapes: ``X = sum_p S_p`` the team's states, ``C`` its count vectors, ``B`` a batch, ``M``
multinomial terms (the states, or the (state, action) pairs in C order).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

import numpy as np

from ..arrays import BoolArray, FloatArray, IntArray
from ..coordinator.simplex import grid_counts, grid_index
from ..errors import UserError
from ..game.compiled import CompiledGame, Team
from .counts import n_count_states, round_to_counts
from .laws import (
    Lattice,
    grouped_pmf,
    lattice,
    lattice_bytes,
    product_lattice,
    product_lattice_bytes,
    product_lattice_size,
    support,
)

#: a team's population: ``N`` agents (split by the shares) or one size per sub-population (in
#: the order written, or a mapping by name)
Agents = int | Sequence[int] | Mapping[str, int]


#: Most agents per team: counts stay exact integers and ``k / N`` keeps full float precision.
MAX_AGENTS = 10**12


@dataclass(frozen=True, eq=False)
class TeamSpace:
    """The count vectors of one finite team (module docstring): ``sizes[p] = N_p`` agents over
    ``blocks[p] = S_p`` states of sub-population ``names[p]``."""

    sizes: tuple[int, ...]
    blocks: tuple[int, ...]
    names: tuple[str, ...]
    #: the team was written with ``populations:`` (messages name its sub-populations)
    written: bool = False

    @classmethod
    def of(cls, team: Team, n: Agents, option: str = "", hint: bool = True) -> TeamSpace:
        """``team``'s space for ``n`` agents split by the shares, or sizes per sub-population
        (:func:`team_sizes`, which refuses a sub-population without agents)."""
        return cls(team_sizes(team, n, option, hint), tuple(p.n_states for p in team.populations),
                   tuple(p.name for p in team.populations), team.written_populations)  # fmt: skip

    @classmethod
    def of_counts(cls, team: Team, counts: IntArray) -> TeamSpace:
        """The space a count vector ``counts: (X,)`` of ``team`` lives in (its block sums)."""
        c = np.asarray(counts, dtype=np.int64)
        sizes = tuple(int(c[p.states].sum()) for p in team.populations)
        return cls(sizes, tuple(p.n_states for p in team.populations),
                   tuple(p.name for p in team.populations), team.written_populations)  # fmt: skip

    # ------------------------------------------------------------------ sizes
    @property
    def n(self) -> int:
        """``N = sum_p N_p``."""
        return sum(self.sizes)

    @property
    def X(self) -> int:
        return sum(self.blocks)

    @property
    def is_product(self) -> bool:
        return len(self.sizes) > 1

    @cached_property
    def slices(self) -> tuple[slice, ...]:
        """Each sub-population's slice of the team's states."""
        out, s0 = [], 0
        for S in self.blocks:
            out.append(slice(s0, s0 + S))
            s0 += S
        return tuple(out)

    @property
    def factor_sizes(self) -> tuple[int, ...]:
        """``(C_1, ..., C_P)``."""
        return tuple(n_count_states(n, S) for n, S in zip(self.sizes, self.blocks, strict=True))

    @property
    def size(self) -> int:
        """``C = C_1 ... C_P`` (an exact integer, however large)."""
        return math.prod(self.factor_sizes)

    def describe(self) -> str:
        """``"10"``, or ``"10 (fast=3, slow=7)"`` for a team written with sub-populations."""
        if not self.written:
            return str(self.n)
        parts = ", ".join(f"{k}={v}" for k, v in zip(self.names, self.sizes, strict=True))
        return f"{self.n} ({parts})"

    def states_text(self) -> str:
        """How many agents over how many states, for refusals."""
        if not self.is_product:
            return f"{self.n:,} agents over {self.X} states"
        parts = zip(self.names, self.sizes, self.blocks, strict=True)
        return " x ".join(f"{k}: {n:,} agents over {S} states" for k, n, S in parts)

    def to_json(self) -> list[dict[str, object]]:
        """``[{name, agents}]`` in the order written (the ``populations`` of ``--json``)."""
        return [{"name": k, "agents": n} for k, n in zip(self.names, self.sizes, strict=True)]

    # ------------------------------------------------------------------ count vectors
    @cached_property
    def counts(self) -> IntArray:
        """``(C, X)``: every count vector, in the module docstring's order (callers check
        :attr:`size` first). One sub-population: ``grid_counts(X, N)`` itself."""
        factors = [grid_counts(S, n) for n, S in zip(self.sizes, self.blocks, strict=True)]
        if len(factors) == 1:
            return factors[0]
        idx = np.indices([f.shape[0] for f in factors]).reshape(len(factors), -1)
        out = np.concatenate([f[i] for f, i in zip(factors, idx, strict=True)], axis=1)
        out.setflags(write=False)
        return out

    @cached_property
    def divisor(self) -> FloatArray:
        """``(X,)``: ``N_p`` at each state of sub-population ``p``."""
        return np.concatenate([np.full(S, float(n)) for n, S in zip(self.sizes, self.blocks,
                                                                     strict=True)])  # fmt: skip

    def mean_field(self, counts: IntArray) -> FloatArray:
        """``counts: (..., X)`` -> the block vectors ``c^p / N_p``, ``(..., X)`` (one
        sub-population: ``c / N``, the same floats)."""
        if not self.is_product:
            return np.asarray(counts) / float(self.sizes[0])
        return np.asarray(counts) / self.divisor

    def index(self, counts: IntArray) -> IntArray:
        """Position of ``counts: (..., X)`` in :attr:`counts`, ``(...)``."""
        c = np.asarray(counts, dtype=np.int64)
        if not self.is_product:
            return grid_index(c, self.sizes[0])
        out = np.zeros(c.shape[:-1], dtype=np.int64)
        for sl, n, C in zip(self.slices, self.sizes, self.factor_sizes, strict=True):
            out = out * C + grid_index(c[..., sl], n)
        return out

    def factor_index(self, idx: IntArray) -> IntArray:
        """``(..., P)``: each sub-population's count index of team count indices ``idx``."""
        return np.stack(np.unravel_index(np.asarray(idx, dtype=np.int64), self.factor_sizes),
                        axis=-1)  # fmt: skip

    def contains(self, counts: IntArray) -> bool:
        """``counts: (X,)`` are non-negative and sum to ``N_p`` on each block."""
        c = np.asarray(counts)
        return bool(c.shape == (self.X,) and np.all(c >= 0) and all(
            int(c[sl].sum()) == n for sl, n in zip(self.slices, self.sizes, strict=True)))

    def round(self, p: FloatArray) -> IntArray:
        """Largest-remainder rounding of a block mean field ``p: (X,)`` to counts, within each
        block (:func:`~mftg_cli.finite.counts.round_to_counts`: ties to the state listed first)."""
        p = np.asarray(p, dtype=np.float64)
        if not self.is_product:
            return round_to_counts(p, self.sizes[0])
        return np.concatenate([round_to_counts(p[sl], n)
                               for sl, n in zip(self.slices, self.sizes, strict=True)])  # fmt: skip

    def coarser(self) -> TeamSpace:
        """The same team with ``max(1, floor(3 N_p / 4))`` agents per sub-population."""
        sizes = tuple(max(1, n * 3 // 4) for n in self.sizes)
        return TeamSpace(sizes, self.blocks, self.names, self.written)

    # ------------------------------------------------------------------ laws
    def _factors(self, M: int) -> list[tuple[slice, IntArray]]:
        """Per sub-population: its states and the terms (of ``M``: the states, or the (state,
        action) pairs in C order) whose agents are of it."""
        X = self.X
        per = 1 if M == X else M // X
        if per * X != M:
            raise ValueError(f"{M} terms are neither the {X} states nor (state, action) pairs")
        of_term = np.arange(M) // per
        return [(sl, np.flatnonzero((of_term >= sl.start) & (of_term < sl.stop)))
                for sl in self.slices]  # fmt: skip

    def law(self, sizes: IntArray, probs: FloatArray) -> FloatArray:
        """The law of ``sum_m Multinomial(sizes[:, m], probs[:, m])`` on :attr:`counts`:
        ``sizes: (B, M)``, ``probs: (B, M, X)`` -> ``(B, C)``. Terms of a sub-population land in
        its own states (block-diagonal kernel), so the law is the product of the
        sub-populations' laws (:func:`~mftg_cli.finite.laws.grouped_pmf` each)."""
        if not self.is_product:
            return grouped_pmf(sizes, probs)
        out: FloatArray | None = None
        for sl, terms in self._factors(sizes.shape[1]):
            part = grouped_pmf(sizes[:, terms], probs[:, terms][:, :, sl])
            out = part if out is None else _outer(out, part)
        assert out is not None
        return out

    def support(self, counts: IntArray, edges: BoolArray) -> BoolArray:
        """Which count vectors the team's next counts can take: ``counts: (B, X)`` agents now,
        ``edges: (B, X, X')`` where an agent may move -> ``(B, C)``: Gale's condition
        (:func:`~mftg_cli.finite.laws.support`) per sub-population, and their product (which is
        also Gale's condition over the union of the blocks, at ``2^S_1 + ... + 2^S_P`` subsets
        instead of ``2^X``)."""
        if not self.is_product:
            return support(counts, edges, self.counts)
        out: BoolArray | None = None
        for sl, n, S in zip(self.slices, self.sizes, self.blocks, strict=True):
            part = support(counts[:, sl], edges[:, sl, sl], grid_counts(S, n))
            out = part if out is None else (out[:, :, None] & part[:, None, :]).reshape(
                part.shape[0], -1)
        assert out is not None
        return out

    # ------------------------------------------------------------------ the lattice
    @property
    def lattice_size(self) -> int:
        """``M = prod_p (N_p + 1)^(S_p - 1)`` points of the count lattice."""
        return product_lattice_size(self.sizes, self.blocks)

    @property
    def lattice_bytes(self) -> int:
        if not self.is_product:
            return lattice_bytes(self.sizes[0], self.blocks[0])
        return product_lattice_bytes(self.sizes, self.blocks)

    def lattice_text(self) -> str:
        """``{0..N}^(S-1)``, or the product of the sub-populations' lattices."""
        parts = zip(self.sizes, self.blocks, strict=True)
        return " x ".join(f"{{0..{n}}}^{S - 1}" for n, S in parts if S > 1) or "{0}"

    @cached_property
    def lattice(self) -> Lattice:
        """The count lattice (callers check :attr:`lattice_bytes` against their memory)."""
        if not self.is_product:
            return lattice(self.sizes[0], self.blocks[0])
        return product_lattice(self.sizes, self.blocks, self.counts)


def _outer(a: FloatArray, b: FloatArray) -> FloatArray:
    """``(B, Ca)``, ``(B, Cb)`` -> ``(B, Ca Cb)``: the law of independent factors, the first
    slowest."""
    out: FloatArray = (a[:, :, None] * b[:, None, :]).reshape(a.shape[0], -1)
    return out


def empirical(team: Team, counts: IntArray) -> FloatArray:
    """``counts: (B, X)`` of one space (every row has the same block sums) -> the block mean
    fields ``(B, X)`` (a plain team: ``counts / N``)."""
    c = np.asarray(counts)
    if not team.is_product:
        return c / int(c[0].sum())
    return c / TeamSpace.of_counts(team, c[0]).divisor


def _decimal(x: float) -> Fraction:
    """A float as the decimal it prints as (the shortest text that reads back as it: ``0.3``
    for the double nearest 3/10), exactly: what a game file wrote."""
    return Fraction(float.__repr__(float(x)))


def split_population(rho: float, n: int) -> tuple[int, int]:
    """``N1 = round(rho N)`` (halves up), ``N2 = N - N1``; both must be >= 1. ``rho`` is read as
    the decimal it is written as (:func:`_decimal`) and the rounding is exact, so a half is a
    half at any ``N`` up to :data:`MAX_AGENTS` per team (a float product misrounds halves above
    about 1e11 agents)."""
    if n <= 0:
        raise UserError(f"--n: must be a positive number of agents, not {n}")
    if n > 2 * MAX_AGENTS:
        raise UserError(f"--n: {n} agents is too many (at most {MAX_AGENTS:,} per team)")
    n1 = math.floor(_decimal(rho) * n + Fraction(1, 2))
    n2 = n - n1
    if n1 < 1 or n2 < 1:
        raise UserError(
            f"--n {n}: gives N1={n1}, N2={n2} at rho={rho:g}; both teams need at least one agent "
            "(use a larger --n, or --n1 and --n2)"
        )
    return n1, n2


def split_by_shares(shares: Sequence[float], n: int) -> tuple[int, ...]:
    """``n`` agents split by ``shares`` (each > 0; they sum to 1 within the game format's
    1e-9): the largest remainder method in exact rational arithmetic. Each share is read as the
    decimal it is written as (:func:`_decimal`) and the shares are scaled to sum to 1 exactly,
    ``q_k = s_k / sum(s)``; sub-population ``k`` gets ``floor(q_k n)`` agents and the ``n -
    sum floor(q_k n)`` left over (fewer than the number of shares) go one each to the largest
    remainders ``q_k n - floor(q_k n)``, equal remainders to the one written first. So the sizes
    sum to ``n`` for any ``n`` (10^12 included: no float rounding), a size is within 1 of its
    quota, and ``0.5, 0.5`` splits 5 agents 3, 2."""
    d = [_decimal(x) for x in shares]
    if not d or any(x <= 0 for x in d):
        raise ValueError(f"shares must be positive, not {list(shares)}")
    total = sum(d)
    quota = [x * n / total for x in d]
    base = [math.floor(q) for q in quota]
    left = n - sum(base)  # 0 <= left < len(shares): the quotas sum to n
    order = sorted(range(len(d)), key=lambda k: (-(quota[k] - base[k]), k))
    for k in order[:left]:
        base[k] += 1
    return tuple(base)


def team_sizes(team: Team, n: Agents, option: str = "", hint: bool = True) -> tuple[int, ...]:
    """One size per sub-population of ``team``: ``n`` agents split by the shares
    (:func:`split_by_shares`), or the sizes given (a sequence in the order
    written or a mapping by name, every sub-population named). Refuses (:class:`UserError`
    naming ``option``, e.g. ``--n1``; ``hint``: say how to give the sizes instead) a
    sub-population without an agent."""
    lead = f"{option}: " if option else ""
    pops = team.populations
    if isinstance(n, Mapping):
        names = [p.name for p in pops]
        bad = [k for k in n if k not in names]
        if bad:
            raise UserError(f"{lead}{bad[0]!r} is not a sub-population of {team.name} "
                            f"({', '.join(names)})")  # fmt: skip
        missing = [k for k in names if k not in n]
        if missing:
            raise UserError(f"{lead}give every sub-population of {team.name} its agents "
                            f"({', '.join(missing)} missing)")  # fmt: skip
        sizes = tuple(_whole(n[k], f"{lead}{team.name}.{k}") for k in names)
    elif isinstance(n, Sequence) and not isinstance(n, str):
        if len(n) != len(pops):
            raise UserError(f"{lead}{len(n)} sizes for the {len(pops)} sub-populations of "
                            f"{team.name}")  # fmt: skip
        sizes = tuple(_whole(v, f"{lead}{team.name}.{p.name}")
                      for v, p in zip(n, pops, strict=True))  # fmt: skip
    else:
        total = _whole(n, f"{lead}{team.name}")
        if len(pops) == 1:
            if total < 1:
                raise UserError(f"{lead}{team.name} needs at least one agent, not {total}")
            return (total,)
        if total < 1:
            raise UserError(f"{lead}{team.name} needs at least one agent, not {total}")
        sizes = split_by_shares([p.share for p in pops], total)
        if min(sizes) < 1:
            parts = ", ".join(f"{p.name}={k}" for p, k in zip(pops, sizes, strict=True))
            how = (f" (give more agents, or the sizes: {','.join(f'{p.name}=K' for p in pops)})"
                   if hint else "")  # fmt: skip
            raise UserError(
                f"{lead}{total} {team.name} agent{'' if total == 1 else 's'} split by the shares "
                f"give {parts}; every "
                f"sub-population needs at least one agent{how}"
            )
        return sizes
    for p, k in zip(pops, sizes, strict=True):
        if k < 1:
            raise UserError(f"{lead}{team.name}.{p.name}: every sub-population needs at least "
                            f"one agent, not {k}")  # fmt: skip
    return sizes


def _whole(v: object, where: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int | np.integer):
        raise UserError(f"{where}: expected a whole number of agents, not {v!r}")
    return int(v)


def populations_json(
    teams: Sequence[tuple[Team, TeamSpace]],
) -> dict[str, list[dict[str, object]]]:
    """The sizes of the teams written with ``populations:``: per team a list of ``{name,
    share, states, agents}`` in the order written (empty: none), as ``mftg solve --json``
    lists its sub-populations."""
    out: dict[str, list[dict[str, object]]] = {}
    for team, ts in teams:
        if team.written_populations:
            out[team.name] = [
                {"name": p.name, "share": p.share, "states": list(team.states[p.states]),
                 "agents": n}
                for p, n in zip(team.populations, ts.sizes, strict=True)
            ]  # fmt: skip
    return out


def block_sums_problem(team: Team, p: FloatArray, tol: float = 1e-9) -> str | None:
    """Why ``p: (X,)`` is not a mean field of ``team`` (each sub-population's block sums to 1
    within ``tol``; a plain team: the whole vector), or None. Entries are assumed >= 0."""
    p = np.asarray(p, dtype=np.float64)
    if not team.is_product:
        total = float(p.sum())
        return None if abs(total - 1.0) <= tol else f"probabilities sum to {total:.12g}, not 1"
    bad = [(q.name, float(p[q.states].sum())) for q in team.populations
           if abs(float(p[q.states].sum()) - 1.0) > tol]  # fmt: skip
    if not bad:
        return None
    name, total = bad[0]
    return (f"sub-population {name}'s probabilities sum to {total:.12g}, not 1 (each "
            "sub-population's distribution sums to 1)")  # fmt: skip


def resolve_population(
    game: CompiledGame, n: int | Mapping[str, Agents] | None, n1: Agents | None,
    n2: Agents | None, names: tuple[str, str, str] = ("--n", "--n1", "--n2"),
) -> tuple[Agents, Agents]:  # fmt: skip
    """Each team's agents from a command's population options (``names``: how they are
    called in messages): ``n`` total agents (``N1 = round(rho N)``, halves up, ``N2 = N - N1``;
    each team then split by its shares), or ``n`` as ``{"blue": ..., "red": ...}`` (both teams;
    a team of sub-populations by ``{name: agents}`` or its total), or ``n1`` and ``n2`` (each an
    int, or ``{name: agents}`` for a team written with sub-populations). Every sub-population is
    checked to get an agent here, so a refusal names the option given."""
    on, o1, o2 = names
    if n is not None and (n1 is not None or n2 is not None):
        raise UserError(f"{on}: give either {on} or both {o1} and {o2}, not both")
    if n is None and (n1 is None or n2 is None):
        raise UserError(f"{on}: give the population size: {on} N, or {o1} N1 {o2} N2")
    if isinstance(n, Mapping):
        bad = [k for k in n if k not in ("blue", "red")]
        if bad:
            raise UserError(f"{on}: {bad[0]!r} is not a team (blue or red)")
        missing = [k for k in ("blue", "red") if k not in n]
        if missing:
            raise UserError(f"{on}: give both teams' agents ({' and '.join(missing)} missing), "
                            "e.g. blue.A=3,blue.B=7,red=6")  # fmt: skip
        got: list[Agents] = [n["blue"], n["red"]]
        opts = (on, on)
    elif n is not None:
        got = list(split_population(game.rho, n))
        opts = (f"{on} {n} (N1 = {got[0]}, N2 = {got[1]})",) * 2
    else:
        assert n1 is not None and n2 is not None
        got, opts = [n1, n2], (o1, o2)
    for team, v, opt in ((game.blue, got[0], opts[0]), (game.red, got[1], opts[1])):
        if isinstance(v, Mapping) and not team.written_populations:
            raise UserError(f"{opt}: {team.name} has no sub-populations (give its number of "
                            "agents)")  # fmt: skip
        team_sizes(team, v, opt)
    return got[0], got[1]
