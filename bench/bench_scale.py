"""Issue 13 benchmarks: 4- and 5-state solves, the 3-state coupled solve at R = 40, the peak
memory of a solve with ``--policies targets``, and a 1- versus 2-worker dask cluster.

``python bench/bench_scale.py [speedup]`` prints the numbers; ``bench/run.py`` imports
:func:`bench`.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mftg_cli.coordinator.solver import solve  # noqa: E402
from mftg_cli.game.compile import load_game  # noqa: E402

BGAMES = ROOT / "bench" / "games"


def solve_seconds(path: Path, r: int, repeat: int = 2, policies: str = "full") -> float:
    """Best wall time of an in-process solve (kernels compiled by a small solve first)."""
    game = load_game(path)
    solve(game, 2, 2)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        solve(game, r, r, policies=policies)
        best = min(best, time.perf_counter() - t0)
    return best


_PEAK = """
import resource, sys
from mftg_cli.runtime.jobs import plan_solve, run_solve
plan = plan_solve(sys.argv[1], resolution=int(sys.argv[2]), output=sys.argv[3],
                  policies=sys.argv[4])
run_solve(plan)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
"""


def peak_bytes(path: Path, r: int, policies: str) -> int:
    """Peak resident memory of a fresh process solving and writing ``path`` at ``r``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(
            [sys.executable, "-c", _PEAK, str(path), str(r), str(Path(tmp) / "x.h5"), policies],
            check=True, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)},
        )  # fmt: skip
    return int(out.stdout.strip().splitlines()[-1])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cluster_seconds(path: Path, r: int, workers: int, threads: int = 1) -> float:
    """Wall time of a solve on a local cluster of ``workers`` worker processes (``threads``
    threads each) started for the measurement; the first solve warms the workers."""
    from mftg_cli.runtime.engine import make_engine

    dask = str(Path(sys.executable).parent / "dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    # one core per worker (NUMBA_NUM_THREADS=1), so 1 against 2 workers measures the scaling
    cores = 1
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_NUM_THREADS": str(cores)}
    procs: list[subprocess.Popen[bytes]] = []

    def start(args: list[str]) -> None:
        procs.append(subprocess.Popen([dask, *args], env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))  # fmt: skip

    start(["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"])
    try:
        for _ in range(workers):
            start(["worker", address, "--nthreads", str(threads), "--no-nanny",
                   "--no-dashboard", "--host", "127.0.0.1"])  # fmt: skip
        from distributed import Client

        for _ in range(100):
            try:
                c = Client(address, timeout=2, set_as_default=False)
                break
            except OSError:
                time.sleep(0.3)
        c.wait_for_workers(workers, timeout=60)
        c.close()
        game = load_game(path)
        best = float("inf")
        for rr in (2, r, r):
            engine = make_engine(address)
            t0 = time.perf_counter()
            solve(game, rr, rr, engine=engine)
            if rr == r:
                best = min(best, time.perf_counter() - t0)
            engine.close()  # type: ignore[attr-defined]
        return best
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=20)


def bench() -> dict[str, float]:
    """The issue-13 rows of ``make bench``."""
    return {
        "four_state_coupled_r8_s": solve_seconds(BGAMES / "four_state_coupled.yaml", 8),
        "four_state_coupled_r12_s": solve_seconds(BGAMES / "four_state_coupled.yaml", 12, 1),
        "three_state_coupled_r40_s": solve_seconds(BGAMES / "three_state_coupled.yaml", 40, 1),
        "five_state_independent_r12_targets_gb": peak_bytes(
            BGAMES / "five_state_independent.yaml", 12, "targets"
        )
        / 1e9,
    }


if __name__ == "__main__":
    if sys.argv[1:] == ["speedup"]:
        g = BGAMES / "four_state_coupled.yaml"
        local = solve_seconds(g, 8, 1)
        one = cluster_seconds(g, 8, 1)
        print(json.dumps({"local_s": local, "one_worker_s": one}), flush=True)
        two = cluster_seconds(g, 8, 2)
        print(json.dumps({"local_s": local, "one_worker_s": one, "two_workers_s": two}))
    else:
        print(json.dumps(bench()))
