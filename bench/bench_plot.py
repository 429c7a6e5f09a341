"""Benchmark of `mftg plot` (issue 11): each figure of Example 1's R = 500 results file.

``plot_<what>_s``: wall time of a fresh ``mftg plot RESULT.h5 WHAT -o FILE.png`` process
(imports, reading the file, the one-step max-min at the marked pairs, drawing, the atomic
write), best of ``repeat`` (5) after one warm-up run: the least disturbed run, as a few seconds
of a shared virtual machine vary by a third run to run. ``what`` is ``values`` (t = 0, 1, 2 and
the difference panel), ``reachable`` (both sets and the box with its marginals) and
``trajectory``. Target: each under 3 s.

Run: ``.venv/bin/python bench/bench_plot.py``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mftg_cli.coordinator.solver import solve
from mftg_cli.game.compile import load_game
from mftg_cli.runtime.results_file import write_solution

GAMES = Path(__file__).resolve().parent.parent / "games"
WHATS = ("values", "reachable", "trajectory")


def bench(repeat: int = 5) -> dict[str, float]:
    """Seconds of each ``mftg plot`` of Example 1 at R = 500 (see the module docstring)."""
    mftg = str(Path(sys.executable).parent / "mftg")
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        game = load_game(GAMES / "example1.yaml")
        result = write_solution(solve(game, 500, 500), game, Path(tmp) / "example1-r500.h5")
        for what in WHATS:
            cmd = [mftg, "plot", str(result), what, "-o", str(Path(tmp) / f"{what}.png")]
            subprocess.run(cmd, check=True, capture_output=True)  # warm caches (numba, fonts)
            best = float("inf")
            for _ in range(repeat):
                t0 = time.perf_counter()
                subprocess.run(cmd, check=True, capture_output=True)
                best = min(best, time.perf_counter() - t0)
            out[f"plot_{what}_s"] = best
    return out


if __name__ == "__main__":
    print(json.dumps(bench(), indent=2))
