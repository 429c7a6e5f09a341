"""Certificates of coordination strategies (issue 29): a team strategy's guaranteed value, its
value against the opponent's best response, exact on a grid (:mod:`.grid`), bounded by a
search beyond it (:mod:`.search`), or exact in the finite game over counts (:mod:`.core`).

Layer: above ``coordinator/`` and ``finite/`` (it imports both), below ``api.py`` and ``cli/``;
numpy only (no numba kernels of its own)."""

from .core import (
    Certificate,
    CertifyReport,
    against_values,
    certify_pair,
    certify_strategy,
    refuse_best_response,
)

__all__ = ["Certificate", "CertifyReport", "against_values", "certify_pair", "certify_strategy",
           "refuse_best_response"]
