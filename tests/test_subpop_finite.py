"""Finite populations of teams of sub-populations (issue 18, item 3): the count-space engine on
product count spaces (:mod:`mftg_cli.finite.teamspace`).

References (each independent of the product code path):

- (c) the same finite game written as one population over the union of the sub-populations'
  states with a block kernel, started in the block sizes (the plain engine on the union's count
  space and lattice), on random small games and on ``games/two_kinds.yaml`` through ``mftg
  finite``;
- (d) brute force over individual agents (every agent's state enumerated, labelled, with the
  per-agent transitions multiplied out), for exact evaluation and both best responses;
- the sum of the separate finite games of two sub-populations whose dynamics and reward
  separate, against a team that cannot act (derived below);
- Monte Carlo against ``--exact`` (its 95% confidence interval).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mftg_cli.errors import ResourceError, UserError
from mftg_cli.finite.best_response import best_response
from mftg_cli.finite.engine import CountSpace
from mftg_cli.finite.rollouts import evaluate, exact_cost, exact_evaluation
from mftg_cli.finite.strategies import FixedStrategy, Strategy
from mftg_cli.finite.teamspace import TeamSpace, team_sizes
from mftg_cli.finite.value import estimate, finite_value
from mftg_cli.game.compile import compile_game, load_game
from mftg_cli.game.compiled import CompiledGame, Team

from .conftest import invoke, invoke_json
from .randgames import random_product_game
from .test_subpopulations import SEPARABLE, _alone

ROOT = Path(__file__).resolve().parents[1]
TWO_KINDS = ROOT / "games" / "two_kinds.yaml"
#: values agree to rounding: the same expectations summed in another order (module docstring)
TOL = 1e-12

FloatArray = np.ndarray


# --------------------------------------------------------------------------- strategies
class MeanFieldPolicy(Strategy):
    """A state-dependent identical strategy: ``pi_t(a|s) ∝ avail (1 + W[s, a] mu^p(s) + V[s, a]
    nu(first state))`` on block mean fields; ``to_block`` maps the mean fields the game passes
    to the block ones (the identity for a product game, ``mu / share`` for its union form)."""

    def __init__(self, team: Team, seed: int, side: str,
                 to_block: Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]],
                 stationary: bool = False) -> None:  # fmt: skip
        rng = np.random.default_rng(seed)
        self.name, self.side, self.team, self.to_block = "mf", side, team, to_block
        self.W = rng.random(team.available.shape)
        self.V = rng.random(team.available.shape)
        self.stationary = stationary  # read t = 0 at every t

    def ignores_t(self) -> bool:
        return self.stationary

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        t = 0 if self.stationary else t
        m, n = self.to_block(mu, nu)
        own = m if self.side == "blue" else n
        other = n if self.side == "blue" else m
        w = self.team.available[None] * (1.0 + self.W[None] * own[:, :, None]
                                         + self.V[None] * np.cos(t + other[:, :1, None]))
        return w / w.sum(axis=2, keepdims=True)


def fixed(team: Team, horizon: int | None, seed: int, side: str) -> FixedStrategy:
    """Random local policies per ``t`` on the available actions (one for an infinite horizon)."""
    rng = np.random.default_rng(seed)
    steps = 1 if horizon is None else horizon
    w = rng.random((steps, *team.available.shape)) * team.available[None]
    return FixedStrategy(f"fixed{seed}", side, w / w.sum(axis=2, keepdims=True),
                         stationary=horizon is None)  # fmt: skip


def identity(mu: FloatArray, nu: FloatArray) -> tuple[FloatArray, FloatArray]:
    return mu, nu


# --------------------------------------------------------------------------- (c) the union form
ToBlock = Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]


def union_game(g: CompiledGame, sb: tuple[int, ...], sr: tuple[int, ...]
               ) -> tuple[CompiledGame, ToBlock]:  # fmt: skip
    """``g``'s finite game at sizes ``sb``, ``sr`` per sub-population, written as plain teams
    over the union of each team's states (and the map from the union's mean fields to ``g``'s).

    Why it is the same finite game. In ``g`` a team's count state is one count vector per
    sub-population, ``c^p`` summing to ``N_p``, its mean field the block vector ``c^p / N_p``.
    The union team has the same states, the same action slots, the same available actions per
    state and the same (block-diagonal) kernel rows, so an agent of ``p``'s states only ever
    moves to ``p``'s states: started in the block sizes, its counts keep ``sum c^p = N_p`` at
    every ``t`` and the reachable count vectors are exactly ``g``'s. Its mean field is the
    union's ``c / N1``, whose block ``p`` is ``c^p / N1 = share_p (c^p / N_p)`` with
    ``share_p = N_p / N1``; so the union's kernels, reward and strategies are ``g``'s evaluated
    at ``mu_union[p] / share_p``, and at every reachable count state they are ``g``'s there. Per
    state the allocations are the same, and the next counts of each are the same sum of
    multinomials. The joint count Markov game is therefore the same game: the same three
    values, the same exact evaluation of the same strategies and the same best responses.
    Numerically only the route differs (``(c / N1) / share_p`` rounds like ``c / N_p`` to an
    ulp; the union's laws come from the FFT on ``{0..N1}^(X-1)``, ``g``'s from the product of
    the sub-populations' lattices), so they agree to ``1e-12``."""

    def scale(team: Team, sizes: tuple[int, ...]) -> FloatArray:
        n = sum(sizes)
        share = [k / n for k in sizes]  # share_p = N_p / N, exactly as the docstring says
        return np.concatenate([np.full(p.n_states, s) for p, s in zip(team.populations, share,
                                                                        strict=True)])  # fmt: skip

    db, dr = scale(g.blue, sb), scale(g.red, sr)

    def to_block(mu: FloatArray, nu: FloatArray) -> tuple[FloatArray, FloatArray]:
        return np.asarray(mu) / db, np.asarray(nu) / dr

    def plain(team: Team) -> Team:
        def kernel(t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
            return team.kernel(t, *to_block(mu, nu))

        return Team(team.name, team.states, team.actions, team.available, kernel, None)

    def reward(t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        return g.reward_fn(t, *to_block(mu, nu))

    u = CompiledGame(f"{g.name}-union", g.horizon, g.rho, plain(g.blue), plain(g.red), reward,
                     discount=g.discount)  # fmt: skip
    return u, to_block


def _stationary(g: CompiledGame, gamma: float) -> CompiledGame:
    """``g`` as a discounted infinite-horizon game (its kernels are stationary; the reward of
    ``t = 0`` at every ``t``)."""
    fn = g.reward_fn
    return dataclasses.replace(g, horizon=None, discount=gamma,
                               reward_fn=lambda t, mu, nu: fn(0, mu, nu))  # fmt: skip


UNION_CASES = [
    # seed, Blue blocks, Red blocks, Blue sizes, Red sizes, horizon (None: gamma 0.7)
    (0, [(2, 2), (2, 2)], [(2, 2)], (2, 3), (3,), 2),
    (1, [(2, 2), (3, 1)], [(2, 1), (2, 2)], (2, 2), (2, 1), 2),
    (2, [(2, 2), (2, 1)], [(2, 2)], (3, 1), (2,), None),
]


@pytest.mark.parametrize(("seed", "blue", "red", "sb", "sr", "T"), UNION_CASES)
def test_the_finite_game_of_sub_populations_is_its_union_form(
    seed: int, blue: list[tuple[int, int]], red: list[tuple[int, int]], sb: tuple[int, ...],
    sr: tuple[int, ...], T: int | None,
) -> None:  # fmt: skip
    g = random_product_game(seed, blue, red, horizon=2 if T is None else T)
    if T is None:
        g = _stationary(g, 0.7)
    u, to_block = union_game(g, sb, sr)
    space = CountSpace.of(g, sb, sr)
    k0 = space.teams[0].round(g.blue.initial)
    l0 = space.teams[1].round(g.red.initial)
    n1, n2 = sum(sb), sum(sr)
    # the finite game's three values (what `mftg finite` runs), from the block sizes
    tol = {} if T is not None else {"tolerance": 4e-13}
    fp = finite_value(g, sb, sr, k0, l0, **tol)  # type: ignore[arg-type]
    fu = finite_value(u, n1, n2, k0, l0, **tol)  # type: ignore[arg-type]
    for kind in ("pure_lower", "value", "pure_upper"):
        assert abs(getattr(fp, kind) - getattr(fu, kind)) <= TOL, kind
    assert fp.reachable == fu.reachable  # the union's counts never leave their blocks
    assert fp.space.C1 < fu.space.C1  # ... which the product count space lists, and no other
    # exact evaluation of the same strategies (state-dependent on Blue's side)
    # stationary in an infinite horizon (no t), as a best response there needs (issue 27)
    bs_p = MeanFieldPolicy(g.blue, seed + 10, "blue", identity, stationary=T is None)
    bs_u = MeanFieldPolicy(g.blue, seed + 10, "blue", to_block, stationary=T is None)
    rs = fixed(g.red, T, seed + 20, "red")
    ep = exact_evaluation(g, bs_p, rs, k0, l0).value
    eu = exact_evaluation(u, bs_u, rs, k0, l0).value
    assert abs(ep - eu) <= TOL
    # a best response of each side
    kw = {} if T is not None else {"tolerance": 4e-13}
    for side, opp_p, opp_u in (("red", bs_p, bs_u), ("blue", rs, rs)):
        bp = best_response(g, opp_p, side, sb, sr, k0, l0, **kw).value  # type: ignore[arg-type]
        bu = best_response(u, opp_u, side, n1, n2, k0, l0, **kw).value  # type: ignore[arg-type]
        assert abs(bp - bu) <= TOL, side


#: games/two_kinds.yaml written as one Blue population over f1, f2, s1, s2 (its block kernel and
#: the same Red), for the sizes fast = 2, slow = 3: every mu[.] of the original is
#: mu[.] / share_p with share_p = N_p / N1 = 2/5 and 3/5 (union_game's docstring)
TWO_KINDS_UNION = """\
name: two_kinds_union
horizon: 2
rho: 0.6
define:
  m1: "0.3*(mu[f1]*5/2) + 0.7*(mu[s1]*5/3)"
  m2: "0.3*(mu[f2]*5/2) + 0.7*(mu[s2]*5/3)"
  adv1: "rho*m1 - (1-rho)*nu[y1]"
  adv2: "rho*m2 - (1-rho)*nu[y2]"
blue:
  states: [f1, f2, s1, s2]
  actions: [u1, u2]
  kernel:
    f1:
      u1: {f1: "0.5*(1 + adv1)", f2: "0.5*(1 - adv1)"}
      u2: {f1: "0.5*(1 - 0.3*adv1)", f2: "0.5*(1 + 0.3*adv1)"}
    f2:
      u1: {f1: "0.5*(1 - adv2)", f2: "0.5*(1 + adv2)"}
      u2: {f1: "0.5*(1 + 0.3*adv2)", f2: "0.5*(1 - 0.3*adv2)"}
    s1:
      u1: {s1: "0.5 + 0.25*(1 + adv1)", s2: "0.25*(1 - adv1)"}
      u2: {s1: "0.5 + 0.25*(1 - 0.3*adv1)", s2: "0.25*(1 + 0.3*adv1)"}
    s2:
      u1: {s1: "0.25*(1 - adv2)", s2: "0.5 + 0.25*(1 + adv2)"}
      u2: {s1: "0.25*(1 + 0.3*adv2)", s2: "0.5 + 0.25*(1 - 0.3*adv2)"}
RED
reward:
  default: 0
  2: "m2"
"""


def test_mftg_finite_on_two_kinds_is_its_union_form(tmp_path: Path) -> None:
    text = TWO_KINDS.read_text()
    red = text[text.index("red:\n") : text.index("reward:")].rstrip("\n")
    path = tmp_path / "union.yaml"
    path.write_text(TWO_KINDS_UNION.replace("RED", red))
    prod = invoke_json("finite", TWO_KINDS, "--n1", "fast=2,slow=3", "--n2", "4")
    # the union form started in the block sizes: f1 = 2/5, s1 = 3/5 of the 5 agents
    union = invoke_json("finite", path, "--n1", "5", "--n2", "4", "--mu0", "f1=0.4,s1=0.6")
    assert prod["blue_counts"] == union["blue_counts"] == [2, 0, 3, 0]
    for kind in ("pure_lower", "value", "pure_upper"):
        assert abs(prod[kind] - union[kind]) <= TOL, kind
    assert prod["reachable"] == union["reachable"]
    assert prod["populations"]["blue"] == [
        {"name": "fast", "share": 0.3, "states": ["f1", "f2"], "agents": 2},
        {"name": "slow", "share": 0.7, "states": ["s1", "s2"], "agents": 3},
    ]
    assert "populations" not in union


# --------------------------------------------------------------------------- (d) brute force
class Agents:
    """Every agent of both teams, labelled: agent ``i`` of team ``side`` belongs to a
    sub-population and may be in that sub-population's states only. ``configs: (n, agents)``:
    every assignment of states to agents (``itertools.product`` order, the first agent
    slowest), the brute-force state space."""

    def __init__(self, g: CompiledGame, sb: tuple[int, ...], sr: tuple[int, ...]) -> None:
        self.g = g
        self.side: list[str] = []
        self.allowed: list[list[int]] = []
        for side, team, sizes in (("blue", g.blue, sb), ("red", g.red, sr)):
            for p, k in zip(team.populations, sizes, strict=True):
                for _ in range(k):
                    self.side.append(side)
                    self.allowed.append(list(range(p.states.start, p.states.stop)))
        self.configs = np.array(list(itertools.product(*self.allowed)), dtype=np.int64)
        self.sizes = {"blue": sb, "red": sr}

    def counts(self, side: str) -> FloatArray:
        """``(n, S)`` each configuration's counts of ``side``."""
        team = self.g.blue if side == "blue" else self.g.red
        cols = [i for i, s in enumerate(self.side) if s == side]
        out = np.zeros((self.configs.shape[0], team.n_states))
        for i in cols:
            np.add.at(out, (np.arange(out.shape[0]), self.configs[:, i]), 1.0)
        return out

    def mean_fields(self) -> tuple[FloatArray, FloatArray]:
        """Block mean fields ``c^p / N_p`` of every configuration (computed here, not by the
        engine's TeamSpace)."""
        out = []
        for side, team in (("blue", self.g.blue), ("red", self.g.red)):
            c = self.counts(side)
            for p in team.populations:
                c[:, p.states] /= c[:, p.states].sum(axis=1, keepdims=True)
            out.append(c)
        return out[0], out[1]

    def start(self, k0: np.ndarray, l0: np.ndarray) -> int:
        """A configuration with counts ``k0``, ``l0`` (agents in index order fill the states)."""
        want = []
        for side, counts in (("blue", k0), ("red", l0)):
            left = list(counts)
            for i, s in enumerate(self.side):
                if s != side:
                    continue
                st = next(x for x in self.allowed[i] if left[x] > 0)
                left[st] -= 1
                want.append(st)
        return int(np.flatnonzero((self.configs == np.array(want)).all(axis=1))[0])

    def kernels(self, t: int, mu: FloatArray, nu: FloatArray) -> dict[str, FloatArray]:
        """Both teams' kernels at every configuration: ``(n, S, A, S')`` each."""
        return {"blue": self.g.blue_kernel(t, mu, nu), "red": self.g.red_kernel(t, mu, nu)}

    def moves(self, c: int, policy: dict[str, FloatArray], K: dict[str, FloatArray]
              ) -> list[FloatArray]:  # fmt: skip
        """Each agent's next-state law at configuration ``c`` under local policies
        ``policy[side]: (S, A)`` (kernels ``K`` from :meth:`kernels`), over its allowed states
        (the mass elsewhere is checked to be 0)."""
        out = []
        for i, side in enumerate(self.side):
            s = int(self.configs[c, i])
            q = policy[side][s] @ K[side][c, s]
            assert abs(q.sum() - q[self.allowed[i]].sum()) < 1e-14  # agents stay in their block
            out.append(q[self.allowed[i]])
        return out

    def action_moves(self, c: int, i: int, K: dict[str, FloatArray]
                     ) -> list[FloatArray]:  # fmt: skip
        """Agent ``i``'s next-state law under each of its available actions at ``c``."""
        side = self.side[i]
        team = self.g.blue if side == "blue" else self.g.red
        s = int(self.configs[c, i])
        return [K[side][c, s, a][self.allowed[i]] for a in np.flatnonzero(team.available[s])]


def _contract(V: FloatArray, vectors: list[FloatArray]) -> FloatArray:
    """``V`` (a tensor, one axis per agent in order) contracted with the first agents' laws."""
    for v in vectors:
        V = np.tensordot(v, V, axes=(0, 0))
    return V


def brute_evaluate(ag: Agents, blue: Strategy, red: Strategy, k0: np.ndarray, l0: np.ndarray,
                   T: int) -> float:  # fmt: skip
    """``sum_t gamma^t E[r_t]`` by the law of the labelled agents' states carried forward: a
    configuration's next law is the product of its agents' (``np.kron`` in configuration
    order)."""
    g = ag.g
    mu, nu = ag.mean_fields()
    p = np.zeros(ag.configs.shape[0])
    p[ag.start(k0, l0)] = 1.0
    total = 0.0
    for t in range(T + 1):
        total += g.discount**t * float(p @ g.reward(t, mu, nu))
        if t == T:
            break
        K = ag.kernels(t, mu, nu)
        pb, pr = blue.batch(t, mu, nu), red.batch(t, mu, nu)
        nxt = np.zeros_like(p)
        for c in np.flatnonzero(p > 0):
            law = np.ones(1)
            for q in ag.moves(c, {"blue": pb[c], "red": pr[c]}, K):
                law = np.kron(law, q)
            nxt += p[c] * law
        p = nxt
    return total


def brute_best_response(ag: Agents, side: str, opponent: Strategy, k0: np.ndarray,
                        l0: np.ndarray, T: int) -> float:  # fmt: skip
    """A centralized ``side`` choosing every one of its agents' actions (labelled agents, so
    any team of non-identical agents' choice too) against ``opponent``: backward induction over
    every configuration, the max (Blue) or min (Red) over all action profiles, each profile's
    expectation the value tensor contracted with every agent's law."""
    g = ag.g
    mu, nu = ag.mean_fields()
    opt = max if side == "blue" else min
    mine = [i for i, s in enumerate(ag.side) if s == side]
    theirs = [i for i, s in enumerate(ag.side) if s != side]
    own = g.blue if side == "blue" else g.red
    shape = [len(a) for a in ag.allowed]
    V = g.reward(T, mu, nu)
    for t in range(T - 1, -1, -1):
        r = g.reward(t, mu, nu)
        K = ag.kernels(t, mu, nu)
        other = opponent.batch(t, mu, nu)
        # the opponent's agents first, then the responding ones: one tensor axis per agent
        Vt = np.transpose(V.reshape(shape), theirs + mine)
        new = np.empty_like(V)
        for c in range(ag.configs.shape[0]):
            # the responding agents' laws under a placeholder policy are not used: their
            # chosen actions' rows replace them
            pol = {side: own.uniform_local(), ("red" if side == "blue" else "blue"): other[c]}
            laws = ag.moves(c, pol, K)
            W = _contract(Vt, [laws[i] for i in theirs])  # a tensor over the responders' states
            choices = [ag.action_moves(c, i, K) for i in mine]
            profiles = itertools.product(*choices)
            best = opt(float(_contract(W, list(profile))) for profile in profiles)
            new[c] = r[c] + g.discount * best
        V = new
    return float(V[ag.start(k0, l0)])


BRUTE_CASES = [
    # seed, Blue blocks, Red blocks, Blue sizes, Red sizes, horizon
    (3, [(2, 2), (2, 2)], [(2, 2)], (2, 2), (3,), 2),
    (4, [(2, 2), (2, 1)], [(2, 2), (2, 1)], (4, 1), (1, 2), 2),
]


@pytest.mark.parametrize(("seed", "blue", "red", "sb", "sr", "T"), BRUTE_CASES)
def test_exact_evaluation_and_best_responses_match_the_agents_brute_force(
    seed: int, blue: list[tuple[int, int]], red: list[tuple[int, int]], sb: tuple[int, ...],
    sr: tuple[int, ...], T: int,
) -> None:  # fmt: skip
    g = random_product_game(seed, blue, red, horizon=T)
    ag = Agents(g, sb, sr)
    space = CountSpace.of(g, sb, sr)
    k0, l0 = space.teams[0].round(g.blue.initial), space.teams[1].round(g.red.initial)
    bs = MeanFieldPolicy(g.blue, seed + 1, "blue", identity)
    rs = MeanFieldPolicy(g.red, seed + 2, "red", identity)
    want = brute_evaluate(ag, bs, rs, k0, l0, T)
    assert abs(exact_evaluation(g, bs, rs, k0, l0).value - want) <= TOL
    assert abs(evaluate(g, None, sb, sr, bs, rs, exact=True).mean - want) <= TOL
    for side, opp in (("red", bs), ("blue", rs)):
        want = brute_best_response(ag, side, opp, k0, l0, T)
        got = best_response(g, opp, side, sb, sr, k0, l0).value
        assert abs(got - want) <= TOL, side


# --------------------------------------------------------------------------- separable games
def test_separable_sub_populations_against_a_team_that_cannot_act_sum_up() -> None:
    # SEPARABLE (tests/test_subpopulations.py): A's kernel reads mu_A only, B's mu_B only, the
    # reward is r_t = RA_t(mu_A) + RB_t(mu_B), and Red has one state and one action. Claim: at
    # every joint count state the finite game's J_t(m_A, m_B) = J^A_t(m_A) + J^B_t(m_B), each
    # of the three values, J^A the finite game of A alone with reward RA (B's part 0; the same
    # one-state Red) and J^B likewise. By induction from t = T (J_T = r_T splits): a Blue
    # allocation is a pair (a_A, a_B), one per block, and the next counts (M_A', M_B') are
    # independent with laws P_A(a_A | m_A) and P_B(a_B | m_B) (each block's kernel reads its own
    # block; Red never moves), so E[J^A(M_A') + J^B(M_B')] = E_A[J^A(M_A')] + E_B[J^B(M_B')];
    # the max over the product of allocation sets of that sum is the sum of the maxes; and with
    # Red's one allocation the stage matrix is one column, whose max-min, matrix-game value
    # and min-max are all its max. So all three values add up, exactly in exact arithmetic:
    # to rounding here. Exact evaluation of block policies (each reading its own block) adds up
    # too (linearity of expectation over independent blocks).
    g = compile_game(SEPARABLE, "s.yaml")
    gA, gB = compile_game(_alone(SEPARABLE, "A"), "a.yaml"), compile_game(_alone(SEPARABLE, "B"),
                                                                         "b.yaml")  # fmt: skip
    kA, kB, l0 = np.array([2, 1]), np.array([0, 1, 1]), np.array([1])
    fv = finite_value(g, (3, 2), 1, np.concatenate([kA, kB]), l0)
    va, vb = finite_value(gA, 3, 1, kA, l0), finite_value(gB, 2, 1, kB, l0)
    for kind in ("pure_lower", "value", "pure_upper"):
        assert abs(getattr(fv, kind) - (getattr(va, kind) + getattr(vb, kind))) <= TOL, kind
    assert fv.pure_lower == fv.value == fv.pure_upper  # one column
    # block policies: A's and B's own local policies (fixed, per t)
    pa = fixed(gA.blue, gA.horizon, 7, "blue").policies
    pb = fixed(gB.blue, gB.horizon, 8, "blue").policies
    both = np.zeros((pa.shape[0], 5, 4))
    both[:, :2, :2], both[:, 2:, 2:] = pa, pb
    red = fixed(g.red, g.horizon, 9, "red")
    v = exact_evaluation(g, FixedStrategy("ab", "blue", both), red, np.concatenate([kA, kB]), l0)
    va = exact_evaluation(gA, FixedStrategy("a", "blue", pa), red, kA, l0)
    vb = exact_evaluation(gB, FixedStrategy("b", "blue", pb), red, kB, l0)
    assert abs(v.value - (va.value + vb.value)) <= TOL


def test_separable_discounted_game_sums_to_its_certified_tolerance() -> None:
    # The infinite-horizon discounted fixed point separates as the finite horizon does (the
    # same induction on the Shapley operator: J = T J with T mapping sums to sums); each value
    # is within its certified tolerance of its fixed point, so the sum holds to 3 tolerances.
    text = SEPARABLE.replace("horizon: 3", "horizon: infinite\ndiscount: 0.8").replace(
        '  default: "RA + RB"\n  3: "2*(RA + RB)"', '  default: "RA + RB"')
    text = text.replace("reward:\n  default: \"RA + RB\"", 'reward: "RA + RB"')
    g = compile_game(text, "s.yaml")
    gA, gB = compile_game(_alone(text, "A"), "a.yaml"), compile_game(_alone(text, "B"), "b.yaml")
    tol = 1e-10
    kA, kB, l0 = np.array([1, 1]), np.array([1, 0, 0]), np.array([1])
    fv = finite_value(g, (2, 1), 1, np.concatenate([kA, kB]), l0, tolerance=tol)
    va = finite_value(gA, 2, 1, kA, l0, tolerance=tol)
    vb = finite_value(gB, 1, 1, kB, l0, tolerance=tol)
    assert fv.error_bound is not None and fv.error_bound <= tol
    assert abs(fv.value - (va.value + vb.value)) <= 3 * tol


# --------------------------------------------------------------------------- Monte Carlo, sizes
@pytest.fixture(scope="module")
def two_kinds_result(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from mftg_cli.coordinator.solver import solve
    from mftg_cli.runtime.results_file import write_solution

    game = load_game(TWO_KINDS)
    path = tmp_path_factory.mktemp("tk") / "two_kinds.h5"
    write_solution(solve(game, (4, 4), 8), game, path)
    return path


def test_monte_carlo_is_within_its_ci_of_exact(two_kinds_result: Path) -> None:
    args = ("evaluate", two_kinds_result, "--n1", "fast=2,slow=3", "--n2", "3")
    ex = invoke_json(*args, "--exact")
    mc = invoke_json(*args, "--episodes", "4000", "--seed", "3")
    lo, hi = mc["ci95"]
    assert lo <= ex["mean"] <= hi and mc["stderr"] > 0
    for res in (ex, mc):
        assert [p["agents"] for p in res["populations"]["blue"]] == [2, 3]
        assert res["n1"] == 5 and res["mu0_counts"] == {"f1": 2, "f2": 0, "s1": 3, "s2": 0}
    # the same game by the split of N1 = 5 (shares 0.3, 0.7: 1.5 and 3.5, the tie to fast)
    split = invoke_json("evaluate", two_kinds_result, "--n1", "5", "--n2", "3", "--exact")
    assert split["mean"] == ex["mean"]
    # and by --n with every team's sizes
    total = invoke_json("evaluate", two_kinds_result, "--n", "blue.fast=2,blue.slow=3,red=3",
                        "--exact")  # fmt: skip
    assert total["mean"] == ex["mean"]


def test_sizes_split_by_the_largest_remainder_and_each_needs_an_agent() -> None:
    team = load_game(TWO_KINDS).blue  # shares 0.3, 0.7
    assert team_sizes(team, 10) == (3, 7) and team_sizes(team, 5) == (2, 3)  # 1.5/3.5: tie first
    assert team_sizes(team, {"slow": 4, "fast": 1}) == (1, 4) and team_sizes(team, [2, 2]) == (2, 2)
    with pytest.raises(UserError, match="fast=0, slow=1; every sub-population needs at least"):
        team_sizes(team, 1, "--n1")
    with pytest.raises(UserError, match=r"blue\.fast: every sub-population needs at least one"):
        team_sizes(team, {"fast": 0, "slow": 3}, "--n1")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--n1", "1", "--n2", "3"], "--n1: 1 blue agent split by the shares give fast=0, slow=1;"),
        (["--n", "2"], "--n 2 (N1 = 1, N2 = 1): 1 blue agent split by the shares give fast=0"),
        (["--n1", "fast=0,slow=3", "--n2", "3"], "--n1: fast=0: every sub-population needs"),
        (["--n1", "fast=2", "--n2", "3"], "--n1: give every sub-population of blue its agents "
                                           "(slow missing)"),
        (["--n1", "fast=2,slow=3,fastest=1", "--n2", "3"], "--n1: 'fastest' is not a "
                                                            "sub-population of blue (fast, slow)"),
        (["--n1", "5", "--n2", "y1=3"], "--n2: red has no sub-populations"),
        (["--n1", "fast=two", "--n2", "3"], "--n1: invalid value: 'two' is not a whole number"),
        (["--n", "blue.fast=2,red=3"], "--n: give every sub-population of blue its agents"),
        (["--n", "blue.fast=2,blue.slow=2"], "--n: give both teams' agents (red missing)"),
        (["--n", "green=3"], "--n: 'green' is not a team (blue or red)"),
    ],
)  # fmt: skip
def test_population_refusals_are_one_line(args: list[str], message: str) -> None:
    code, out, err = invoke("finite", TWO_KINDS, *args)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert message in err


def test_estimates_and_refusals_count_the_product_space() -> None:
    g = load_game(TWO_KINDS)
    # fast = 3 over 2 states, slow = 7 over 2: 4 x 8 Blue count vectors, not C(13, 3) = 286
    assert exact_cost(g, (3, 7), 6)[0] == 4 * 8 * 7
    assert TeamSpace.of(g.blue, 10).lattice_size == 4 * 8  # (3+1) (7+1), not 11^3
    est = estimate(g, (3, 7), 6)
    assert est.joint_states == 4 * 8 * 7
    # three sub-populations of six states each and eight agents: the union's lattice would be
    # 25^17 points; the product's 9^15 = 2e14 is refused before anything is allocated
    big = random_product_game(5, [(6, 1), (6, 1), (6, 1)], [(2, 1)], horizon=1)
    with pytest.raises(ResourceError, match=r"the blue count lattice \{0\.\.8\}\^5 x \{0\.\.8\}\^5"
                                            r" x \{0\.\.8\}\^5 has 205,891,132,094,649 points"):
        finite_value(big, (8, 8, 8), 1)
    # exact evaluation and a best response of a product count space of 3.5e16 vectors: refused
    # from the sizes, naming them, before anything is listed
    sizes = r"N1=90 \(P0=30, P1=30, P2=30\), N2=1 \(P0=1\)"
    with pytest.raises(ResourceError, match=f"--exact: {sizes} give 68,"):
        evaluate(big, None, (30, 30, 30), 1, "uniform", "uniform", exact=True)
    with pytest.raises(ResourceError, match=f"best response \\(red, {sizes}\\): needs about"):
        best_response(big, fixed(big.red, 1, 0, "red"), "red", (30, 30, 30), 1)
    with pytest.raises(ResourceError, match=r"Blue has 34,.* count vectors \(P0: 30 agents over "
                                            r"6 states x P1: 30 agents over 6 states x P2"):
        CountSpace.of(big, (30, 30, 30), 1).check("x")
