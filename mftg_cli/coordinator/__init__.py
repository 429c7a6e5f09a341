"""The coordinator game in the infinite-population limit (paper: "Value Functions of the
Coordinator Game", "Reachable Sets", "Policy Extraction").

Modules: :mod:`.simplex` (simplex grids and Kuhn interpolation), :mod:`.reachable` (reachable
sets: vertices and grid points inside), :mod:`.dpkernel` (the one-step max-min over candidate
sets), :mod:`.solver` (the DP: ``solve``, ``one_step``, ``trajectory``), :mod:`.policies`
(local policies reaching a target), :mod:`.solution` (the ``Solution`` object). Uses the game
layer only.
"""
