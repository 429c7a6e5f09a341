"""Why `mftg learn` trains each team against an inner best response (docs/manual.md, "How it
trains"): the same training with the inner loop cut, measured by the exact certificates.

Three runs on each of ``games/example1.yaml`` and ``bench/games/three_state_coupled.yaml``
(seed 0, the default 300 iterations), each certified exactly on the grid (the best-responder's DP
at the game's resolution), beside the grid solution's lower and upper values (R = 40 for the
3-state game, as tests/test_learned.py):

- ``robust``: the default, 40 Adam steps of the opponent's open-loop response per start;
- ``no-inner-steps``: ``inner_steps = 0``: each team trains against the best of the inner loop's
  starting points only (uniform, the opponent's own network along the path, each pure action
  slot, 2 random points), close to self-play against fixed responses;
- ``initial-pair-only``: ``batch = 1``: every start is the game's initial pair, so the network
  is trained along the trajectories its responses take it on, not from a spread of pairs (and
  with 1/64 of the default's work per iteration);
- ``no-anchor``: the initial pair's response no stronger than any other start's (no pool kept
  across iterations, no fresh near-pure starting points, no soft minimum, no extra weight).

``--battlefield`` adds the default and ``no-anchor`` on ``games/battlefield.yaml`` (past the
grid, 800 iterations each, long), certified by the search of 64 starts of 200 steps, seed 1
(bounds: Blue's at most, Red's at least; the value is 0 in closed form). Its ``no-anchor``
keeps the game's other sized options (step 0.03, the anchor's 200 steps on its two
candidates); the 2.8% that docs/benchmarks.md reports without the anchor was measured with
the small games' options (step 0.01), before the sized options existed.

The certificates are from the initial pair, the only pair reachable at ``t = 0``: the
best-responder's DP over the joint grid plays every response, so a strategy that is poor off
its training path shows it there.

Run: ``.venv/bin/python bench/ablation_learn.py`` (prints one line per run; a few minutes).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mftg_cli.certificates import certify_pair  # noqa: E402
from mftg_cli.finite.strategies import learned_strategy  # noqa: E402
from mftg_cli.game.compile import load_game  # noqa: E402
from mftg_cli.learned.training import learn  # noqa: E402
from mftg_cli.runtime.learning import learn_options  # noqa: E402

NO_ANCHOR: dict[str, float] = {"pool": 0, "anchor_restarts": 0, "anchor_tau": 0.0,
                               "anchor_weight": 0.0}  # fmt: skip
RUNS: dict[str, dict[str, float]] = {
    "robust": {},
    "no-inner-steps": {"inner_steps": 0},
    "initial-pair-only": {"batch": 1},
    "no-anchor": NO_ANCHOR,
}


def main() -> None:
    from mftg_cli.coordinator.solver import one_step, solve

    for path, R in ((ROOT / "games" / "example1.yaml", 200),
                    (ROOT / "bench" / "games" / "three_state_coupled.yaml", 40)):  # fmt: skip
        game = load_game(path)
        pairs: dict[str, tuple[Any, Any]] = {
            "the initial pair": (game.blue.initial, game.red.initial),
        }
        grid = solve(game, R, R)
        for where, (mu, nu) in pairs.items():
            lo = one_step(game, grid, 0, mu, nu, "lower").value
            up = one_step(game, grid, 0, mu, nu, "upper").value
            print(f"{path.name}, grid R={R}, from {where}: lower {lo:.6f}, upper {up:.6f}")
        for name, more in RUNS.items():
            t0 = time.perf_counter()
            sol = learn(game, learn_options(game, seed=0, **more))
            secs = time.perf_counter() - t0
            strategies = {s: learned_strategy(sol, s) for s in ("blue", "red")}
            for where, (mu, nu) in pairs.items():
                c = certify_pair(game, strategies, mu, nu).to_json()  # type: ignore[arg-type]
                print(f"  {name} ({secs:.0f} s training), from {where}: Blue secures "
                      f"{c['blue']['guaranteed']:.6f} (exact {c['blue']['exact']}), Red "
                      f"concedes {c['red']['guaranteed']:.6f}", flush=True)  # fmt: skip
    if "--battlefield" in sys.argv[1:]:
        battlefield()


def battlefield() -> None:
    import mftg_cli as mftg

    game = load_game(ROOT / "games" / "battlefield.yaml")
    for name, more in (("robust", {}), ("no-anchor", NO_ANCHOR)):
        t0 = time.perf_counter()
        sol = learn(game, learn_options(game, seed=0, budget=1e9, **more))  # type: ignore[arg-type]
        secs = time.perf_counter() - t0
        got = {s: mftg.certify(game, sol, s, method="search", starts=64, iterations=200,
                               seed=1).guaranteed for s in ("blue", "red")}  # fmt: skip
        print(f"battlefield.yaml {name} ({secs:.0f} s training): Blue secures at most "
              f"{got['blue']:.6f}, Red concedes at least {got['red']:.6f} (search bounds)",
              flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
