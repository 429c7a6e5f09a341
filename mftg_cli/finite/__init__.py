"""Finite populations: N1 Blue and N2 Red agents (paper: "Performance Guarantees").

Modules: :mod:`.counts` (count-vector state spaces and multinomial transitions),
:mod:`.strategies` (team strategies for rollouts), :mod:`.rollouts` (simulation by counts and
exact expectations), :mod:`.best_response` (exact best response by DP over counts),
:mod:`.gap` (the suboptimality-versus-N study). Uses the coordinator and game layers.
"""
