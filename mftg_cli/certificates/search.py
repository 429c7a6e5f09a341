"""The certificate beyond the grid: the best of a multi-start search over the responder's
local-policy sequences through the deterministic mean-field dynamics (numpy only).

From a fixed initial pair the coordinator game is deterministic, so the responder's best
response to a feedback strategy is attained by an open-loop sequence of local policies
``sigma_0, ..., sigma_{H-1}`` (the pairs it passes through are known in advance): the search
ranges over exactly those. Each ``sigma_t`` is a softmax over the available actions of each
state, ``sigma_t[s, a] = exp(theta_t[s, a]) / sum_{a' available} exp(theta_t[s, a'])``, and the
objective ``J(theta) = sum_{t=0..T} gamma^t r_t(mu_t, nu_t)`` (the certified team playing its
strategy at every pair) is improved by Adam steps on central finite-difference gradients, all
perturbations of all starts rolled out as one batch. Starts (seeded): uniform, one per action
slot (every state that has it plays it), then random logits (normal, of
scales 1.5 and 5 in turn: soft and near-pure); then any ``warm`` strategies of the
responder's (feedback strategies, e.g. a learned opponent's network), each played along its own
path against the certified strategy and taken as the open-loop sequence it produced there (its
log-probabilities, clipped at :data:`WARM_FLOOR`, as logits; the sequence itself is rolled out
as a candidate too). At the end each start's policies rounded to pure ones and each action slot
played purely are rolled out too.

Every rolled-out sequence is a policy the responder can play, so the best value seen is a valid
bound on the certified team's guarantee, whatever the search's quality: an upper bound on Blue's
(a lower bound on Red's), ``exact: false``. An infinite horizon is cut after ``H`` steps with
``gamma^H M / (1 - gamma) <= tail``, ``M`` the reward's largest magnitude
(:func:`~mftg_cli.certificates.dynamics.reward_scale`, an estimate over grid pairs), and that
tail is added in the safe direction (to Blue's bound, subtracted from Red's).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..arrays import FloatArray
from ..game.compiled import CompiledGame
from .dynamics import (
    ProgressFn,
    checked_policies,
    kernel_time,
    next_mean_field,
    other,
    reward_scale,
    team_of,
)
from .grid import LocalPolicies

#: finite-difference step in the logits (central differences: error O(h^2))
FD_STEP = 1e-4
#: Adam's step size and decay rates
LEARNING_RATE = 0.2
BETAS = (0.9, 0.999)
#: most rolled-out trajectories per batch (the starts' perturbations are split beyond it)
MAX_BATCH = 8192
#: a warm start's logits: its log-probabilities, none below this
WARM_FLOOR = -12.0
#: the random starts' logits: normal, of these scales in turn (soft, and near-pure: where the
#: reward is clipped the best responses sit at corners the gradient flattens out near)
RANDOM_SCALES = (1.5, 5.0)


@dataclass(frozen=True)
class SearchValue:
    """The search's result: ``value`` (the best rollout, plus the tail bound for an infinite
    horizon, in the safe direction), ``rollout`` (the best rollout itself), ``horizon`` (``H``),
    ``tail`` (``gamma^H M / (1 - gamma)``, 0 for a finite horizon), ``reward_bound`` (``M``),
    ``starts``, ``iterations``, ``evaluations`` (trajectories rolled out), ``history`` (the best
    value after each iteration), ``seconds``."""

    value: float
    rollout: float
    horizon: int
    tail: float
    reward_bound: float
    starts: int
    iterations: int
    evaluations: int
    seconds: float
    history: list[float] = field(default_factory=list)


def truncation(game: CompiledGame, tail: float) -> tuple[int, float, float]:
    """``(H, tail bound, M)``: the decisions rolled out (``T`` for a finite horizon) and, for an
    infinite one, the least ``H`` with ``gamma^H M / (1 - gamma) <= tail``."""
    if game.horizon is not None:
        return game.horizon, 0.0, 0.0
    g = game.discount
    M = reward_scale(game)
    if M == 0:
        return 1, 0.0, 0.0
    H = max(1, math.ceil(math.log(tail * (1 - g) / M) / math.log(g)))
    return H, g**H * M / (1 - g), M


def rollout(
    game: CompiledGame, strategy: LocalPolicies, side: str, sigma: FloatArray,
    mu0: FloatArray, nu0: FloatArray,
) -> FloatArray:  # fmt: skip
    """``(B,)``: ``sum_t gamma^t r_t`` with team ``side`` playing ``strategy`` and the responder
    the local policies ``sigma: (B, H, S, A)`` (a finite horizon: ``H = T``, the terminal reward
    included; an infinite one: ``H`` rewards)."""
    B, H = sigma.shape[:2]
    mu = np.repeat(np.asarray(mu0, dtype=np.float64)[None], B, axis=0)
    nu = np.repeat(np.asarray(nu0, dtype=np.float64)[None], B, axis=0)
    own = team_of(game, side)
    gamma = game.discount
    total = np.zeros(B)
    for t in range(H):
        total += gamma**t * game.reward(kernel_time(game, t), mu, nu)
        pol = checked_policies(own, strategy.batch(t, mu, nu), B, f"--{side} at t={t}")
        m_own = next_mean_field(game, side, t, mu, nu, pol)
        m_opp = next_mean_field(game, other(side), t, mu, nu, sigma[:, t])
        mu, nu = (m_own, m_opp) if side == "blue" else (m_opp, m_own)
    if game.horizon is not None:
        total += gamma**H * game.reward(H, mu, nu)
    return total


#: decisions with logits of their own; later ones share them over segments doubling in length
FREE_STEPS = 12


def segments(H: int) -> np.ndarray:
    """``(H,)``: the logit segment of each decision ``t``: ``t`` itself for ``t <``
    :data:`FREE_STEPS`, then segments of 4, 8, 16, ... steps."""
    seg = np.arange(H)
    k, start, width = FREE_STEPS, FREE_STEPS, 4
    while start < H:
        seg[start : start + width] = k
        k, start, width = k + 1, start + width, 2 * width
    return seg


def warm_path(
    game: CompiledGame, strategy: LocalPolicies, side: str, warm: LocalPolicies, H: int,
    mu0: FloatArray, nu0: FloatArray,
) -> FloatArray:  # fmt: skip
    """``(H, S, A)``: the responder's local policies along the path where team ``side`` plays
    ``strategy`` and the responder its feedback strategy ``warm`` from ``(mu0, nu0)``."""
    resp = team_of(game, other(side))
    mu = np.asarray(mu0, dtype=np.float64)[None]
    nu = np.asarray(nu0, dtype=np.float64)[None]
    own = team_of(game, side)
    out = []
    for t in range(H):
        pol = checked_policies(own, strategy.batch(t, mu, nu), 1, f"--{side} at t={t}")
        sg = checked_policies(resp, warm.batch(t, mu, nu), 1, f"warm start at t={t}")
        out.append(sg[0])
        m_own = next_mean_field(game, side, t, mu, nu, pol)
        m_opp = next_mean_field(game, other(side), t, mu, nu, sg)
        mu, nu = (m_own, m_opp) if side == "blue" else (m_opp, m_own)
    return np.stack(out)


def _softmax(theta: FloatArray, avail: FloatArray) -> FloatArray:
    z = np.where(avail > 0, theta, -np.inf)
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z) * avail
    return e / e.sum(axis=-1, keepdims=True)


def search_value(
    game: CompiledGame, strategy: LocalPolicies, side: str, mu0: FloatArray, nu0: FloatArray,
    *, starts: int = 32, iterations: int = 200, seed: int = 0, tail: float = 1e-6,
    warm: Sequence[LocalPolicies] = (), progress: ProgressFn | None = None,
) -> SearchValue:  # fmt: skip
    """The best response's value found by the search of the module docstring (team ``side``'s
    strategy fixed; ``starts`` starts, ``iterations`` Adam steps each, ``seed``). Beyond
    :data:`FREE_STEPS` decisions (an infinite horizon cut at ``H``) the logits are shared over
    segments of steps that double in length (:func:`segments`), so the search's dimension
    grows with ``log H``; every sequence searched is still a policy the responder can play.
    ``warm``: the responder's strategies to start from besides the ``starts`` built-in ones
    (module docstring; the result's ``starts`` counts both)."""
    t_start = time.perf_counter()
    resp = team_of(game, other(side))
    H, tail_bound, M = truncation(game, tail)
    sign = -1.0 if side == "blue" else 1.0  # the responder maximizes sign * J
    avail = resp.available.astype(np.float64)
    S, A = avail.shape
    free = np.flatnonzero((avail.sum(axis=1, keepdims=True) > 1) & (avail > 0))  # (S A) slots
    seg = segments(H)
    n_seg = int(seg[-1]) + 1
    P = n_seg * free.size
    rng = np.random.default_rng(seed)
    paths = [warm_path(game, strategy, side, w, H, mu0, nu0) for w in warm]
    builtin = starts
    starts = builtin + len(paths)
    theta = np.zeros((starts, n_seg, S * A))
    for w_i, path in enumerate(paths):  # each decision segment starts from its first step's
        first = np.searchsorted(seg, np.arange(n_seg))
        theta[builtin + w_i] = np.maximum(np.log(np.maximum(path[first], 1e-300)),
                                        WARM_FLOOR).reshape(n_seg, S * A)  # fmt: skip
    for k in range(1, builtin):
        if k <= A:
            theta[k, :, (k - 1) + A * np.arange(S)] = 3.0  # action slot k-1 wherever available
        else:
            scale = RANDOM_SCALES[(k - A - 1) % len(RANDOM_SCALES)]
            theta[k] = rng.normal(0.0, scale, size=(n_seg, S * A))
    m1, m2 = np.zeros_like(theta), np.zeros_like(theta)
    best, evaluations, history = -np.inf, 0, []
    if paths:  # the warm strategies' own sequences: responses the responder can play
        best = float((sign * rollout(game, strategy, side, np.stack(paths), mu0, nu0)).max())
        evaluations += len(paths)

    def values(th: FloatArray) -> FloatArray:
        nonlocal best, evaluations
        out = np.empty(th.shape[0])
        for b0 in range(0, th.shape[0], MAX_BATCH):
            part = th[b0 : b0 + MAX_BATCH].reshape(-1, n_seg, S, A)[:, seg]
            out[b0 : b0 + MAX_BATCH] = sign * rollout(game, strategy, side,
                                                      _softmax(part, avail), mu0, nu0)  # fmt: skip
        evaluations += th.shape[0]
        best = max(best, float(out.max()))
        return out

    flat_free = (np.arange(n_seg)[:, None] * (S * A) + free[None, :]).ravel()  # (P,) slots
    for it in range(iterations + 1):
        if P == 0:
            values(theta.reshape(starts, -1))
            break
        # each start, then each free logit moved by +h and -h: (starts, 1 + 2P) rollouts
        base = theta.reshape(starts, 1, -1)
        pert = np.repeat(base, 1 + 2 * P, axis=1)
        j = np.arange(P)
        pert[:, 1 + j, flat_free] += FD_STEP
        pert[:, 1 + P + j, flat_free] -= FD_STEP
        v = values(pert.reshape(-1, n_seg * S * A)).reshape(starts, 1 + 2 * P)
        history.append(sign * best)
        if progress is not None:
            progress(f"search ({starts} starts)", it, iterations)
        if it == iterations:
            break
        grad = np.zeros((starts, n_seg * S * A))
        grad[:, flat_free] = (v[:, 1 : 1 + P] - v[:, 1 + P :]) / (2 * FD_STEP)
        g = grad.reshape(theta.shape)
        m1 = BETAS[0] * m1 + (1 - BETAS[0]) * g
        m2 = BETAS[1] * m2 + (1 - BETAS[1]) * g * g
        mh = m1 / (1 - BETAS[0] ** (it + 1))
        vh = m2 / (1 - BETAS[1] ** (it + 1))
        theta = theta + LEARNING_RATE * mh / (np.sqrt(vh) + 1e-8)  # ascent on sign * J
    # the starts' final policies rounded to pure ones (their largest entry per state), and
    # each action slot played wherever it is available: corners a softmax only approaches
    last = np.where(avail.reshape(1, 1, -1) > 0, theta, -np.inf).reshape(starts, n_seg, S, A)
    pure = np.eye(A)[last.argmax(axis=-1)]
    slot = np.broadcast_to(np.eye(A)[:, None, None, :], (A, n_seg, S, A))
    cand = np.concatenate([pure, slot])
    cand = cand * avail
    cand = np.where(cand.sum(axis=-1, keepdims=True) > 0, cand, avail)  # slot not available
    cand = cand / cand.sum(axis=-1, keepdims=True)
    v = sign * rollout(game, strategy, side, cand[:, seg], mu0, nu0)
    evaluations += v.size
    best = max(best, float(v.max()))
    found = sign * best
    # the tail in the safe direction: Blue's guarantee is at most found + tail, Red's at least
    # found - tail
    value = found - sign * tail_bound
    return SearchValue(value, found, H, tail_bound, M, starts, iterations, evaluations,
                       time.perf_counter() - t_start, history)  # fmt: skip
