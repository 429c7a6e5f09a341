"""Learned coordination strategies (issue 29): `mftg learn` and the certificates of what it learns.

- Example 1: ``mftg learn games/example1.yaml`` (wall, training and both exact certificates);
  targets on the certified guarantees: Blue's >= 0.5279, Red's <= 0.5395 (the grid's lower and
  upper values are 0.529925 and 0.538529 at R = 500);
- the battlefield (8 states per team, past the grid): ``mftg learn games/battlefield.yaml``
  within 20 minutes (its default budget); the search exploitability (Red's certified bound
  minus Blue's) at most 2% of the return's range, by the file's certificates and by the
  strongest of them and a second, independent search (128 starts of 300 steps, seed 2) per
  team; and the exact finite-game best response against the learned Blue strategy at the
  largest equal team sizes whose joint count space fits the best response's default limit
  (``DEFAULT_MAX_STATES`` joint count states).

One run each (a training is deterministic; its time is what a user waits for). Run alone:
``.venv/bin/python bench/bench_learn.py`` (prints the numbers; ``bench/run.py`` adds them to
the table).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mftg_cli.certificates.dynamics import return_range  # noqa: E402
from mftg_cli.finite.best_response import DEFAULT_MAX_STATES  # noqa: E402
from mftg_cli.game.compile import load_game  # noqa: E402
from mftg_cli.game.compiled import CompiledGame  # noqa: E402

MFTG = str(Path(sys.executable).with_name("mftg"))
#: the second search's starts and steps (the certificate's defaults are 32 and 200)
ATTACK_STARTS, ATTACK_ITERATIONS = 128, 300


def reward_range(game: CompiledGame) -> float:
    """The return's range (:func:`mftg_cli.certificates.dynamics.return_range`), the scale of
    the issue's percentages, as tests/test_learned.py reads it."""
    return return_range(game)


def _learn(game_file: Path, out: Path) -> tuple[float, dict[str, object]]:
    t0 = time.perf_counter()
    done = subprocess.run([MFTG, "learn", str(game_file), "-o", str(out), "--json"],
                          check=True, capture_output=True, text=True)  # fmt: skip
    return time.perf_counter() - t0, json.loads(done.stdout)


def largest_equal_n(game: CompiledGame, limit: int = DEFAULT_MAX_STATES) -> int:
    """The largest ``n`` with ``n`` agents per team whose joint count space (the product of the
    two teams' ``C(n + S - 1, S - 1)``) is at most ``limit``."""
    n = 1
    while (math.comb(n + 1 + game.blue.n_states - 1, game.blue.n_states - 1)
           * math.comb(n + 1 + game.red.n_states - 1, game.red.n_states - 1)) <= limit:  # fmt: skip
        n += 1
    return n


def bench() -> dict[str, float]:
    import mftg_cli as mftg

    got: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        secs, summ = _learn(ROOT / "games" / "example1.yaml", Path(tmp) / "e1.h5")
        certs = summ["certificates"]
        assert isinstance(certs, dict)
        got["learn_example1_s"] = secs
        got["learn_example1_blue"] = float(certs["blue"]["guaranteed"])
        got["learn_example1_red"] = float(certs["red"]["guaranteed"])

        bf_file = ROOT / "games" / "battlefield.yaml"
        bf_out = Path(tmp) / "bf.h5"
        secs, summ = _learn(bf_file, bf_out)
        certs = summ["certificates"]
        assert isinstance(certs, dict)
        g = load_game(bf_file)
        got["learn_battlefield_s"] = secs
        got["learn_battlefield_train_s"] = float(summ["seconds"])  # type: ignore[arg-type]
        got["learn_battlefield_iterations"] = float(summ["iterations"])  # type: ignore[arg-type]
        got["learn_battlefield_exploitability"] = float(certs["exploitability"])
        got["battlefield_reward_range"] = reward_range(g)
        got["learn_battlefield_blue"] = float(certs["blue"]["guaranteed"])
        got["learn_battlefield_red"] = float(certs["red"]["guaranteed"])

        sol, game = mftg.read_solution(bf_out)
        # an independent attack beside the file's certificates: a second search, 4 times the
        # starts, 1.5 times the steps, another seed; the exploitability's lower bound is the
        # strongest of both
        for side in ("blue", "red"):
            c2 = mftg.certify(game, sol, side, method="search", starts=ATTACK_STARTS,  # type: ignore[arg-type]
                              iterations=ATTACK_ITERATIONS, seed=2)  # fmt: skip
            got[f"learn_battlefield_attack_{side}"] = float(c2.guaranteed)
        got["learn_battlefield_attack_exploitability"] = (
            max(got["learn_battlefield_red"], got["learn_battlefield_attack_red"])
            - min(got["learn_battlefield_blue"], got["learn_battlefield_attack_blue"]))
        n = largest_equal_n(game)
        t0 = time.perf_counter()
        c = mftg.certify(game, sol, "blue", n1=n, n2=n)  # type: ignore[arg-type]
        got["battlefield_finite_br_s"] = time.perf_counter() - t0
        got["battlefield_finite_n"] = float(n)
        assert c.finite is not None
        got["battlefield_finite_blue"] = float(c.finite.guaranteed)
    return got


if __name__ == "__main__":
    for k, v in bench().items():
        print(f"{k}: {v:.6g}")
