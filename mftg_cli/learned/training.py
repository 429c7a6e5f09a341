"""Training coordination strategies by robust policy optimization through the deterministic
mean-field dynamics (JAX; issue 29).

From a pair ``(mu, nu)`` at step ``t0`` the coordinator game is deterministic, and it is
differentiable in the local policies: ``mu' = sum_{x,u} mu_x pi[x, u] F_t[x, u, .](mu, nu)``.
Each team's strategy is a network (:mod:`.policy`) ``(t, mu, nu) -> local policy``, and each is
trained for what it *guarantees*, its value against a best response:

- **inner loop** (the best response): for every start of a batch, the opponent's open-loop
  local-policy sequence ``sigma_{t0}, ..., sigma_{T-1}`` (softmax logits) is optimized by
  ``inner_steps`` Adam steps against the team's current network, from several starting points
  (uniform; the opponent's own network played along the path; each action slot played wherever
  it is available; ``restarts`` random logits), and the best of them kept. From a fixed start
  the dynamics are deterministic, so an open-loop sequence is as strong as any feedback response
  from that start (the certificate's search uses the same fact). Each optimized point is also
  rounded to its near-pure corner (:func:`_corner`) and tried: where rewards are clipped (the
  battlefield's attrition) the best responses sit at corners the gradient flattens out near.
- **the initial pair's response** (the *anchor*), stronger, as the certificate is measured
  there: besides the batch's own starting points, it starts from the ``pool`` responses it kept
  from the iterations before (each re-optimized against the current network, so an exploit
  found once is checked again after every step) and from ``anchor_restarts`` fresh random
  logits (scales 2 and 6, mixed to near-pure). The ``pool`` best candidates are kept for the
  next iteration.
- **outer loop**: one Adam step on the network's weights for the batch's mean of the team's
  value against those responses (Danskin: the gradient of ``min_sigma J(theta, sigma)`` is
  ``grad_theta J(theta, sigma*)`` at the minimizer), with a cosine-decaying step size. At the
  initial pair the minimum is a soft one over all the anchor's candidates (temperature
  ``anchor_tau`` times the return's range, weight ``1 + anchor_weight`` starts), so that the
  step answers every near-best exploit at once instead of cycling between them.

Strategies must be good from every pair the game can reach, not only along one trajectory:
each batch's starts are the game's initial pair (always the batch's first start, at ``t0 = 0``)
and pairs reached from it by ``t0`` steps (``t0`` uniform over the decisions ``0..T-1``) of
random play, each step of each team a mixture: its current network (probability 1/2) or a
random local policy (softmax of normal logits of scale 3, near-pure to near-uniform). Blue and
Red are trained side by side, each against its own inner best responses (the two problems are
independent but for the starts' sampling and the inner loop's second starting point).

A discounted infinite horizon: stationary networks (one weight set), kernels and rewards at
``t = 0``, rollouts of ``H`` steps with ``gamma^H <= 0.01`` (training only; the certificates
bound the tail), the starts reached by up to ``H`` steps of random play.

Determinism: JAX's counter-based random keys and the weights' initialization both derive from
``seed``; XLA on the CPU computes the same bits for the same program and inputs, so the same
seed and iterations on the same machine give the same weights (``budget`` only ever stops
training early, which the solution records).

The training curve records per iteration: the seconds, the value the anchor's best response
left each team (from the initial pair: an upper bound on Blue's guarantee, a lower bound on
Red's, as any response is) and both batch objectives.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..arrays import FloatArray
from ..errors import UserError
from ..game.compiled import CompiledGame
from .policy import Architecture, init_params, local_policies, logits, masked_softmax
from .solution import SIDES, LearnedSolution

#: ``progress(done, total, blue_bound, red_bound)`` after each iteration
LearnProgress = Callable[[int, int, float, float], None]
#: an infinite horizon's training rollouts: ``H`` steps with ``gamma^H <=`` this
TRAIN_TAIL = 0.01
#: most steps of a discounted game's training rollouts
MAX_TRAIN_STEPS = 200


@dataclass(frozen=True)
class LearnOptions:
    """``iterations`` (outer steps), ``batch`` (starts per iteration), ``inner_steps`` and
    ``inner_lr`` (the best response's Adam), ``restarts`` (its random starting points, besides
    uniform, the opponent's network and one per action slot), ``anchor_restarts``,
    ``anchor_steps`` and ``pool`` (the initial pair's response: its extra random starting
    points, its Adam steps and the responses it keeps across iterations), ``anchor_weight``
    (the initial pair's extra weight in the objective, beside the batch mean), ``anchor_tau``
    (the temperature of the soft minimum over the initial pair's responses, a fraction of
    ``scale``, the return's range, which :func:`mftg_cli.runtime.learning.learn_options`
    measures), ``lr`` (the networks' Adam, cosine-decayed to ``lr * final_lr``), ``hidden``
    (the networks' width), ``seed``, ``budget`` (seconds; stops early, recorded)."""

    iterations: int = 300
    batch: int = 64
    inner_steps: int = 40
    inner_lr: float = 0.3
    restarts: int = 2
    anchor_restarts: int = 16
    anchor_steps: int = 40
    pool: int = 8
    anchor_weight: float = 1.0
    anchor_tau: float = 0.002
    scale: float = 1.0
    lr: float = 0.01
    final_lr: float = 0.02
    hidden: int = 32
    seed: int = 0
    budget: float | None = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def default_iterations(game: CompiledGame) -> int:
    """The outer iterations sized to the game: more for more states."""
    S = game.blue.n_states + game.red.n_states
    return 300 if S <= 8 else 800


#: the options for games of more than 8 states in all (besides :func:`default_iterations`):
#: a larger step and a much stronger response at the initial pair. Measured on
#: games/battlefield.yaml (docs/benchmarks.md): the small games' defaults left an
#: exploitability of at least 2.3% of the return's range there, these 1.1%. On the small
#: games the larger step made the 3-state coupled game's Red worse (0.1978 against the grid's
#: 0.1821), so they keep the defaults.
LARGE_GAME_OPTIONS: dict[str, float] = {"lr": 0.03, "anchor_restarts": 64, "pool": 16,
                                        "anchor_steps": 200}  # fmt: skip


def sized_options(game: CompiledGame) -> dict[str, float]:
    """The options sized to the game, beside :func:`default_iterations`:
    :data:`LARGE_GAME_OPTIONS` past 8 states in all, none below."""
    S = game.blue.n_states + game.red.n_states
    return dict(LARGE_GAME_OPTIONS) if S > 8 else {}


def train_horizon(game: CompiledGame) -> int:
    """The decisions a training rollout plays: ``T``, or for an infinite horizon the least ``H``
    with ``gamma^H <=`` :data:`TRAIN_TAIL` (at most :data:`MAX_TRAIN_STEPS`)."""
    if game.horizon is not None:
        return game.horizon
    if game.discount >= 1.0:
        return MAX_TRAIN_STEPS
    return max(1, min(MAX_TRAIN_STEPS, math.ceil(math.log(TRAIN_TAIL) / math.log(game.discount))))


def learn(
    game: CompiledGame, options: LearnOptions, progress: LearnProgress | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> LearnedSolution:  # fmt: skip
    """Train both teams' strategies (module docstring); returns the :class:`LearnedSolution`
    (not yet certified: :mod:`mftg_cli.certificates` judges it)."""
    import jax
    import jax.numpy as jnp
    import optax

    from .jaxgame import JaxGame, enable_x64

    enable_x64()
    if options.iterations < 1:
        raise UserError(f"--iterations: must be at least 1, not {options.iterations}")
    jg = JaxGame.of(game)
    T = game.horizon
    H = train_horizon(game)
    stationary = T is None
    gamma = float(game.discount)
    teams = {"blue": game.blue, "red": game.red}
    X, Y = game.blue.n_states, game.red.n_states
    arch = {s: Architecture(1 if stationary else H, X + Y, options.hidden, teams[s].n_states,
                            teams[s].n_actions) for s in SIDES}  # fmt: skip
    avail = {s: jnp.asarray(teams[s].available) for s in SIDES}
    rng = np.random.default_rng(options.seed)
    params0 = {s: init_params(arch[s], rng) for s in SIDES}
    mu0 = jnp.asarray(_initial(game.blue, "blue"))
    nu0 = jnp.asarray(_initial(game.red, "red"))
    B, K = options.batch, options.inner_steps
    sign = {"blue": 1.0, "red": -1.0}  # the team maximizes sign * J

    def net(side: str, p: Any, t: int, mu: Any, nu: Any) -> Any:
        return local_policies(p, arch[side], avail[side], t, mu, nu, jnp)

    def net_logits(side: str, p: Any, t: int, mu: Any, nu: Any) -> Any:
        k = 0 if stationary else t
        a = arch[side]
        return logits(p, k, mu, nu, jnp).reshape((-1, a.states, a.actions))

    def kt(t: int) -> int:
        return 0 if stationary else t

    def step(t: int, mu: Any, nu: Any, pi: Any, sg: Any) -> tuple[Any, Any]:
        return jg.step(kt(t), mu, nu, pi, sg)

    def value(side: str, p: Any, opp: Any, t0: Any, mu: Any, nu: Any) -> Any:
        """``(n,)``: ``J`` from ``(t0, mu, nu)`` with team ``side`` on its network ``p`` and the
        opponent on the open-loop logits ``opp: (n, H, S, A)``."""
        o = "red" if side == "blue" else "blue"
        if stationary:  # one kernel, reward and weight set: a scan, compiled once, not H times
            def body(carry: tuple[Any, Any, Any], xs: tuple[Any, Any]) -> tuple[Any, None]:
                m, n, total = carry
                t, opp_t = xs
                total = total + gamma ** t * jg.reward(0, m, n)
                own = net(side, p, 0, m, n)
                other = masked_softmax(opp_t, avail[o], jnp)
                pi, sg = (own, other) if side == "blue" else (other, own)
                return (*step(0, m, n, pi, sg), total), None

            zero = jnp.zeros(mu.shape[0])
            (_, _, total), _ = jax.lax.scan(body, (mu, nu, zero),
                                            (jnp.arange(H), jnp.swapaxes(opp, 0, 1)))  # fmt: skip
            return total
        total = jnp.zeros(mu.shape[0])
        for t in range(H):
            active = t >= t0
            disc = gamma ** jnp.maximum(t - t0, 0)
            total = total + jnp.where(active, disc * jg.reward(kt(t), mu, nu), 0.0)
            own = net(side, p, t, mu, nu)
            other = masked_softmax(opp[:, t], avail[o], jnp)
            pi, sg = (own, other) if side == "blue" else (other, own)
            m2, n2 = step(t, mu, nu, pi, sg)
            mu = jnp.where(active[:, None], m2, mu)
            nu = jnp.where(active[:, None], n2, nu)
        if not stationary:
            total = total + gamma ** (H - t0) * jg.reward(H, mu, nu)
        return total

    def along(p_b: Any, p_r: Any, t0: Any, mu: Any, nu: Any) -> dict[str, Any]:
        """Both networks played from the starts: each one's logits along the path
        ``(n, H, S, A)`` (the inner loop's second starting point for the other team)."""
        if stationary:
            def body(carry: tuple[Any, Any], _: Any) -> tuple[tuple[Any, Any], Any]:
                m, n = carry
                lg = (net_logits("blue", p_b, 0, m, n), net_logits("red", p_r, 0, m, n))
                nxt = step(0, m, n, net("blue", p_b, 0, m, n), net("red", p_r, 0, m, n))
                return nxt, lg

            _, (lb, lr) = jax.lax.scan(body, (mu, nu), None, length=H)
            return {"blue": jnp.swapaxes(lb, 0, 1), "red": jnp.swapaxes(lr, 0, 1)}
        out: dict[str, list[Any]] = {"blue": [], "red": []}
        for t in range(H):
            active = t >= t0
            out["blue"].append(net_logits("blue", p_b, t, mu, nu))
            out["red"].append(net_logits("red", p_r, t, mu, nu))
            m2, n2 = step(t, mu, nu, net("blue", p_b, t, mu, nu), net("red", p_r, t, mu, nu))
            mu = jnp.where(active[:, None], m2, mu)
            nu = jnp.where(active[:, None], n2, nu)
        return {s: jnp.stack(v, axis=1) for s, v in out.items()}

    inner_opt = optax.adam(options.inner_lr)

    def respond(side: str, p: Any, init: Any, t0: Any, mu: Any, nu: Any,
                steps: int = K) -> tuple[Any, ...]:  # fmt: skip
        """The opponent's best open-loop response to ``side``'s network ``p`` from each start,
        from the ``M`` starting points ``init: (M, n, H, S, A)``, each one also rounded to its
        near-pure corner (:func:`_corner`): the best logits ``(n, H, S, A)``, team ``side``'s
        value against them ``(n,)``, and all ``2 M`` candidates ``(2 M, n, H, S, A)`` with
        their values ``(2 M, n)``."""
        M, n = init.shape[0], mu.shape[0]
        t0m, mum, num = (jnp.tile(a, (M,) + (1,) * (a.ndim - 1)) for a in (t0, mu, nu))
        phi = init.reshape((M * n, *init.shape[2:]))
        s = sign[side]

        def loss(ph: Any) -> Any:  # the responder minimizes s * J, each start on its own
            return jnp.sum(s * value(side, p, ph, t0m, mum, num))

        grad = jax.grad(loss)

        def body(_: int, carry: tuple[Any, Any]) -> tuple[Any, Any]:
            ph, st = carry
            upd, st = inner_opt.update(grad(ph), st, ph)
            return optax.apply_updates(ph, upd), st

        phi, _ = jax.lax.fori_loop(0, steps, body, (phi, inner_opt.init(phi)))
        o = "red" if side == "blue" else "blue"
        phi = jnp.concatenate([phi, _corner(phi, avail[o], jnp)])
        v = (s * value(side, p, phi, *(jnp.tile(a, (2,) + (1,) * (a.ndim - 1))
                                       for a in (t0m, mum, num)))).reshape(2 * M, n)  # fmt: skip
        phi = jax.lax.stop_gradient(phi.reshape((2 * M, n, *phi.shape[1:])))
        best = jnp.argmin(v, axis=0)  # ties: the first starting point
        return phi[best, jnp.arange(n)], s * jnp.min(v, axis=0), phi, s * v

    def starts(key: Any, p_b: Any, p_r: Any) -> tuple[Any, Any, Any]:
        """``t0: (B,)``, ``mu: (B, X)``, ``nu: (B, Y)``: the initial pair first, then pairs
        reached by random play (module docstring)."""
        k_t, k_mix, k_pol = jax.random.split(key, 3)
        pre = jax.random.randint(k_t, (B,), 0, H).at[0].set(0)
        mu = jnp.tile(mu0[None], (B, 1))
        nu = jnp.tile(nu0[None], (B, 1))
        keys = jax.random.split(k_pol, 2 * max(H - 1, 1)).reshape(max(H - 1, 1), 2, -1)
        mix = jax.random.bernoulli(k_mix, 0.5, (max(H - 1, 1), 2, B))
        if stationary and H > 1:  # a scan over the steps (the loop below, compiled once)
            def body(carry: tuple[Any, Any], xs: tuple[Any, Any, Any]) -> tuple[Any, None]:
                m, n = carry
                t, keys_t, mix_t = xs
                pols = []
                for j, (side, p) in enumerate((("blue", p_b), ("red", p_r))):
                    a = arch[side]
                    rand = masked_softmax(3.0 * jax.random.normal(keys_t[j], (B, a.states,
                                          a.actions)), avail[side], jnp)  # fmt: skip
                    pols.append(jnp.where(mix_t[j][:, None, None], net(side, p, 0, m, n), rand))
                m2, n2 = step(0, m, n, pols[0], pols[1])
                moving = t < pre
                return (jnp.where(moving[:, None], m2, m), jnp.where(moving[:, None], n2, n)), None

            (mu, nu), _ = jax.lax.scan(body, (mu, nu), (jnp.arange(H - 1), keys, mix))
            t0 = jnp.zeros(B, dtype=pre.dtype)
            return t0, jax.lax.stop_gradient(mu), jax.lax.stop_gradient(nu)
        for t in range(H - 1):
            moving = t < pre
            pols = []
            for j, (side, p) in enumerate((("blue", p_b), ("red", p_r))):
                a = arch[side]
                rand = masked_softmax(3.0 * jax.random.normal(keys[t, j], (B, a.states, a.actions)),
                                      avail[side], jnp)  # fmt: skip
                pols.append(jnp.where(mix[t, j][:, None, None], net(side, p, t, mu, nu), rand))
            m2, n2 = step(t, mu, nu, pols[0], pols[1])
            mu = jnp.where(moving[:, None], m2, mu)
            nu = jnp.where(moving[:, None], n2, nu)
        t0 = jnp.zeros(B, dtype=pre.dtype) if stationary else pre
        return t0, jax.lax.stop_gradient(mu), jax.lax.stop_gradient(nu)

    sched = optax.cosine_decay_schedule(options.lr, options.iterations, options.final_lr)
    outer = optax.adam(sched)

    def inits(key: Any, side: str, path: Any) -> Any:
        """``(M, B, H, S, A)`` starting points of the response to ``side``: uniform, the
        opponent's network along the path, random."""
        o = "red" if side == "blue" else "blue"
        a = arch[o]
        shape = (B, H, a.states, a.actions)
        pts = [jnp.zeros(shape), path[o]]
        for slot in range(a.actions):  # the action slot played wherever it is available
            pts.append(jnp.zeros(shape).at[..., slot].set(3.0))
        for j in range(options.restarts):
            pts.append(2.0 * jax.random.normal(jax.random.fold_in(key, j), shape))
        return jnp.stack(pts)

    P, MA, KA = options.pool, options.anchor_restarts, options.anchor_steps
    W = options.anchor_weight
    TAU = options.anchor_tau * options.scale
    a_t0 = jnp.zeros(1, dtype=jnp.int32)

    def anchor(key: Any, side: str, p: Any, pool: Any, first: Any) -> tuple[Any, ...]:
        """The initial pair's response: from the kept ``pool: (P, H, S, A)``, the batch's first
        response ``first`` and ``anchor_restarts`` random logits (scales 2 and 6: mixed to
        near-pure): all ``2 (P + 1 + anchor_restarts)`` candidates (each optimized one and its
        corner), the best one's value, and the new pool (the best ``P`` candidates)."""
        o = "red" if side == "blue" else "blue"
        a = arch[o]
        shape = (MA, H, a.states, a.actions)
        scale = jnp.where(jnp.arange(MA) % 2 == 0, 2.0, 6.0)[:, None, None, None]
        fresh = scale * jax.random.normal(key, shape)
        init = jnp.concatenate([pool, first[None], fresh])[:, None]
        _, v, cand, vals = respond(side, p, init, a_t0, mu0[None], nu0[None], KA)
        order = jnp.argsort(sign[side] * vals[:, 0])  # best responses first (stable: ties)
        return cand[:, 0], v[0], cand[order[:P], 0]

    def train_step(carry: Any, key: Any) -> tuple[Any, Any]:
        p, st, pool = carry
        k_s, k_b, k_r = jax.random.split(key, 3)
        t0, mu, nu = starts(k_s, p["blue"], p["red"])
        path = along(p["blue"], p["red"], t0, mu, nu)
        metrics = []
        new_p, new_st, new_pool = {}, {}, {}
        for side, k in (("blue", k_b), ("red", k_r)):
            k_i, k_a = jax.random.split(k)
            phi, v, _, _ = respond(side, p[side], inits(k_i, side, path), t0, mu, nu)
            a_phi, a_v, new_pool[side] = anchor(k_a, side, p[side], pool[side], phi[0])

            def objective(q: Any, side: str = side, phi: Any = phi, a_phi: Any = a_phi) -> Any:
                j = sign[side] * value(side, q, phi[1:], t0[1:], mu[1:], nu[1:])
                ja = sign[side] * value(side, q, a_phi, jnp.zeros(a_phi.shape[0], t0.dtype),
                                        jnp.tile(mu0[None], (a_phi.shape[0], 1)),
                                        jnp.tile(nu0[None], (a_phi.shape[0], 1)))  # fmt: skip
                if TAU > 0:  # a soft minimum over the initial pair's candidates
                    j0 = -TAU * jax.nn.logsumexp(-ja / TAU)
                else:
                    j0 = jnp.min(ja)
                return -(jnp.sum(j) + (1.0 + W) * j0) / (B + W)

            g = jax.grad(objective)(p[side])
            upd, new_st[side] = outer.update(g, st[side], p[side])
            new_p[side] = optax.apply_updates(p[side], upd)
            metrics += [a_v, jnp.mean(v.at[0].set(a_v))]
        return (new_p, new_st, new_pool), jnp.stack(metrics)

    jit_step = jax.jit(train_step)
    p = {s: {k: jnp.asarray(v) for k, v in params0[s].items()} for s in SIDES}
    st = {s: outer.init(p[s]) for s in SIDES}
    key = jax.random.PRNGKey(options.seed)
    key, k_pool = jax.random.split(key)
    pool = {s: 3.0 * jax.random.normal(jax.random.fold_in(k_pool, i),
                                       (P, H, arch[o].states, arch[o].actions))
            for i, (s, o) in enumerate((("blue", "red"), ("red", "blue")))}  # fmt: skip
    t_start = time.perf_counter()
    curve: list[list[float]] = []
    stopped = None
    for it in range(options.iterations):
        key, sub = jax.random.split(key)
        (p, st, pool), m = jit_step((p, st, pool), sub)
        m = np.asarray(m)
        elapsed = time.perf_counter() - t_start
        curve.append([it + 1, elapsed, float(m[0]), float(m[2]), float(m[1]), float(m[3])])
        if progress is not None:
            progress(it + 1, options.iterations, float(m[0]), float(m[2]))
        if options.budget is not None and elapsed > options.budget and it + 1 < options.iterations:
            stopped = f"--budget {options.budget:g} s reached after {it + 1} iterations"
            break
        if should_stop is not None and should_stop():
            stopped = f"stopped after {it + 1} iterations"
            break
    done = len(curve)
    opts = options.to_json()
    opts.update({"iterations_done": done, "train_horizon": H, "stopped": stopped})
    return LearnedSolution(
        params={s: {k: np.asarray(v, dtype=np.float64) for k, v in p[s].items()} for s in SIDES},
        arch=arch,
        available={s: np.asarray(teams[s].available) for s in SIDES},
        horizon=T, discount=gamma, curve=np.asarray(curve, dtype=np.float64).reshape(-1, 6),
        seed=options.seed, options=opts, game_yaml=game.source_text, game_name=game.name,
        seconds=time.perf_counter() - t_start,
    )  # fmt: skip


#: a near-pure corner's logits: the largest entry this far above the others (e^-8 < 4e-4)
CORNER = 8.0


def _corner(phi: Any, available: Any, xp: Any) -> Any:
    """Logits ``(..., S, A)`` rounded to near-pure ones: :data:`CORNER` at each state's
    largest available entry, 0 elsewhere (a corner the softmax only approaches)."""
    masked = xp.where(available, phi, -xp.inf)
    hot = masked.argmax(axis=-1)[..., None] == xp.arange(phi.shape[-1])
    return xp.where(hot, CORNER, 0.0)


def _initial(team: Any, side: str) -> FloatArray:
    if team.initial is None:
        raise UserError(f"{side}.initial: learn needs the game's initial mean fields")
    return np.asarray(team.initial, dtype=np.float64)
