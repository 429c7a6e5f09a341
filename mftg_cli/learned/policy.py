"""A learned coordination strategy's network: ``(t, mu, nu) -> local policy``, one formula for
numpy (evaluation, certification: no JAX needed) and for JAX (training).

For decision step ``t`` (one set of weights per ``t = 0..T-1``; a single set for a stationary,
discounted game) the input is the pair ``z = (mu, nu): (B, X + Y)`` and

    h1 = tanh(z W1_t + b1_t),  h2 = tanh(h1 W2_t + b2_t),  l = h2 W3_t + b3_t: (B, S A)

the logits of the team's local policy; the policy is their softmax over each state's available
actions (``pi[s, a] = exp(l[s, a]) / sum_{a' available at s} exp(l[s, a'])``, 0 off them).
``W3 = b3 = 0`` at the start: every team starts uniform.

Shapes (``L``: the weight sets, ``T`` or 1; ``D = X + Y``; ``H``: the hidden width):
``W1: (L, D, H)``, ``b1: (L, H)``, ``W2: (L, H, H)``, ``b2: (L, H)``, ``W3: (L, H, S A)``,
``b3: (L, S A)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..arrays import BoolArray, FloatArray

#: the parameter names, in the order they are stored
PARAM_NAMES = ("W1", "b1", "W2", "b2", "W3", "b3")


@dataclass(frozen=True)
class Architecture:
    """What the weights mean: ``sets`` (``L``), ``inputs`` (``D = X + Y``), ``hidden`` (``H``),
    ``states`` and ``actions`` of the team (``S``, ``A``)."""

    sets: int
    inputs: int
    hidden: int
    states: int
    actions: int

    def shapes(self) -> dict[str, tuple[int, ...]]:
        L, D, H, SA = self.sets, self.inputs, self.hidden, self.states * self.actions
        return {"W1": (L, D, H), "b1": (L, H), "W2": (L, H, H), "b2": (L, H),
                "W3": (L, H, SA), "b3": (L, SA)}  # fmt: skip

    def to_json(self) -> dict[str, Any]:
        return {"network": "mlp-tanh-2", "sets": self.sets, "inputs": self.inputs,
                "hidden": self.hidden, "states": self.states, "actions": self.actions}  # fmt: skip


def init_params(arch: Architecture, rng: np.random.Generator) -> dict[str, FloatArray]:
    """Glorot-scaled hidden weights, zero output layer (a uniform policy at every pair)."""
    sh = arch.shapes()
    L, D, H = arch.sets, arch.inputs, arch.hidden
    return {
        "W1": rng.normal(0.0, 1.0 / np.sqrt(D), size=sh["W1"]),
        "b1": np.zeros(sh["b1"]),
        "W2": rng.normal(0.0, 1.0 / np.sqrt(H), size=sh["W2"]),
        "b2": np.zeros(sh["b2"]),
        "W3": np.zeros(sh["W3"]),
        "b3": np.zeros(sh["b3"]),
    } if L else {}  # fmt: skip


def logits(params: dict[str, Any], k: int, mu: Any, nu: Any, xp: Any = np) -> Any:
    """``(B, S A)`` logits of weight set ``k`` at ``mu: (B, X)``, ``nu: (B, Y)``."""
    z = xp.concatenate([mu, nu], axis=-1)
    h = xp.tanh(z @ params["W1"][k] + params["b1"][k])
    h = xp.tanh(h @ params["W2"][k] + params["b2"][k])
    return h @ params["W3"][k] + params["b3"][k]


def masked_softmax(lg: Any, available: Any, xp: Any = np) -> Any:
    """``(B, S, A)``: softmax of ``lg: (B, S, A)`` over each state's available actions (0 off
    them); written so that no gradient flows through an unavailable entry."""
    m = xp.max(xp.where(available, lg, -xp.inf), axis=-1, keepdims=True)
    e = xp.exp(xp.where(available, lg - m, -xp.inf))
    return e / xp.sum(e, axis=-1, keepdims=True)


def local_policies(
    params: dict[str, Any], arch: Architecture, available: Any, t: int, mu: Any, nu: Any,
    xp: Any = np,
) -> Any:  # fmt: skip
    """``(B, S, A)``: the strategy's local policies at step ``t`` (set ``min(t, L - 1)``: a
    stationary network's one set at every ``t``)."""
    k = min(int(t), arch.sets - 1)
    lg = logits(params, k, mu, nu, xp).reshape((-1, arch.states, arch.actions))
    return masked_softmax(lg, available, xp)


def policies_of_logits(theta: FloatArray, available: BoolArray) -> FloatArray:
    """numpy: ``(..., S, A)`` softmax of open-loop logits over the available actions."""
    return np.asarray(masked_softmax(theta, available, np))
