"""Benchmark of `mftg sweep` (issue 14): wall time of a fresh process, imports included.

- ``sweep_example1_jobs1_s``: Example 1 at rho = 0.2, 0.3, ..., 0.8 (7 variants), R = 200, solved
  in-process (``--jobs 1 --force``).
- ``sweep_example1_jobs2_s``: the same with two local processes (``--jobs 2 --force``; each
  process starts, imports and loads the numba kernels once, about 5 s of fixed cost).
- ``sweep_example1_resume_s``: the same command again without ``--force``: every variant is
  current, so each is read back (header check, one-step values) instead of solved.

Run: ``.venv/bin/python bench/bench_sweep.py``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GAMES = Path(__file__).resolve().parent.parent / "games"


def _wall(args: list[str]) -> float:
    mftg = str(Path(sys.executable).parent / "mftg")
    t0 = time.perf_counter()
    subprocess.run([mftg, *args], check=True, capture_output=True)
    return time.perf_counter() - t0


def bench() -> dict[str, float]:
    """Seconds of the sweep benchmarks (see the module docstring)."""
    with tempfile.TemporaryDirectory() as tmp:
        base = ["sweep", str(GAMES / "example1.yaml"), "--set", "rho=0.2:0.8:7", "-r", "200",
                "-o", tmp, "-q"]  # fmt: skip
        _wall([*base, "--jobs", "1"])  # warm the numba cache and the file system
        return {
            "sweep_example1_jobs1_s": _wall([*base, "--jobs", "1", "--force"]),
            "sweep_example1_jobs2_s": _wall([*base, "--jobs", "2", "--force"]),
            "sweep_example1_resume_s": _wall([*base, "--jobs", "2"]),
        }


if __name__ == "__main__":
    print(json.dumps(bench(), indent=2))
