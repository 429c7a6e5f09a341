"""Solves on a dask.distributed cluster started by the tests (a `dask scheduler` and two
`dask worker` processes on 127.0.0.1, random free ports, one thread each): the same tables as the
in-process solve bit for bit, a worker killed mid-solve changes nothing, and an address nobody
listens on is refused within seconds."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mftg_cli.cli import app
from mftg_cli.coordinator.solver import LocalEngine, solve
from mftg_cli.game.compile import load_game
from mftg_cli.runtime.warmup import ensure_compiled

ROOT = Path(__file__).resolve().parents[1]
DASK = Path(sys.executable).parent / "dask"
GAME = ROOT / "bench" / "games" / "three_state_coupled.yaml"  # coupled: one set per pair
INDEPENDENT = ROOT / "games" / "example2.yaml"
#: stationary solves (issue 17): coupled, and kernels that ignore the opponent
DISCOUNTED = ROOT / "bench" / "games" / "three_state_coupled_discounted.yaml"
DISCOUNTED_INDEPENDENT = """name: free
horizon: infinite
discount: 0.8
rho: 0.5
blue:
  states: [x1, x2]
  actions: [stay, switch]
  initial: {x1: 1}
  kernel:
    x1: {stay: {x1: 1}, switch: {x1: 0.3, x2: 0.7}}
    x2: {stay: {x2: 1}, switch: {x1: 0.6, x2: 0.4}}
red:
  states: [y1, y2, y3]
  actions: [a, b]
  initial: {y1: 1}
  kernel:
    y1: {a: {y1: 1}, b: {y2: 0.5, y3: 0.5}}
    y2: {a: {y2: 1}, b: {y3: 1}}
    y3: {a: {y3: 0.9, y1: 0.1}, b: {y1: 1}}
reward: "mu[x2] * nu[y1] - nu[y3]"
"""
R = 6
BLOCK = 100  # several blocks (tasks) per t

pytestmark = pytest.mark.skipif(not DASK.exists(), reason="the dask command is not installed")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cluster:
    """A scheduler and ``n`` workers as subprocesses; :meth:`close` always stops them."""

    def __init__(self, tmp: Path, n: int = 2) -> None:
        ensure_compiled()  # the numba cache is warm before the workers load it
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self.procs: list[subprocess.Popen[bytes]] = []
        log = open(tmp / "cluster.log", "wb")
        self.log = log
        self.procs.append(subprocess.Popen(
            [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(self.port),
             "--no-dashboard"], env=env, stdout=log, stderr=log, cwd=tmp,
        ))  # fmt: skip
        self.workers = [
            subprocess.Popen(
                [
                    str(DASK),
                    "worker",
                    self.address,
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                    "--death-timeout",
                    "30",
                ],
                env=env,
                stdout=log,
                stderr=log,
                cwd=tmp,
            )
            for _ in range(n)
        ]
        self.procs += self.workers
        from distributed import Client

        deadline = time.monotonic() + 40
        client = None
        while time.monotonic() < deadline:
            try:
                client = Client(self.address, timeout=2, set_as_default=False)
                break
            except OSError:
                time.sleep(0.3)
        assert client is not None, "the scheduler did not start"
        client.wait_for_workers(n, timeout=40)
        client.close()

    def close(self) -> None:
        for p in reversed(
            self.procs
        ):  # workers first (nothing of theirs is kept), then the scheduler
            if p.poll() is None:
                p.send_signal(signal.SIGKILL if p in self.workers else signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
        self.log.close()


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.close()


def _same(a: object, b: object) -> None:
    """Bit-identical tables: values and every policy table."""
    np.testing.assert_array_equal(a.lower, b.lower)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(a.upper, b.upper)  # type: ignore[attr-defined]
    pa, pb = a.policies, b.policies  # type: ignore[attr-defined]
    assert pa.keys() == pb.keys()
    for name in pa:
        np.testing.assert_array_equal(pa[name].target, pb[name].target)
        np.testing.assert_array_equal(pa[name].local, pb[name].local)


@pytest.mark.slow
def test_cluster_solve_equals_local_and_survives_a_killed_worker(cluster: Cluster) -> None:
    """Coupled and independent games on two workers give the in-process tables exactly (same
    blocks, each computed by the same function); then one worker is SIGKILLed as soon as the
    first block has come back: its tasks run again on the other worker and the tables are still
    the in-process ones."""
    from mftg_cli.game.compile import compile_game
    from mftg_cli.runtime.engine import make_engine

    games = [load_game(GAME), load_game(INDEPENDENT), load_game(DISCOUNTED),
             compile_game(DISCOUNTED_INDEPENDENT)]  # fmt: skip
    for game in games:
        local = solve(game, R, R, block=BLOCK, engine=LocalEngine())
        engine = make_engine(cluster.address)
        try:
            remote = solve(game, R, R, block=BLOCK, engine=engine)
            info = engine.describe()
        finally:
            engine.close()  # type: ignore[attr-defined]
        _same(local, remote)
        assert info["kind"] == "dask" and info["workers"] == 2 and info["tasks"] >= 2

    game = load_game(GAME)
    local = solve(game, R, R, block=BLOCK, engine=LocalEngine())
    engine = make_engine(cluster.address)
    victim = cluster.workers[0]

    def kill_one(stage: str, done: int, total: int) -> None:
        if victim.poll() is None:
            victim.kill()
            victim.wait(timeout=10)

    try:
        remote = solve(game, R, R, block=BLOCK, engine=engine, progress=kill_one)
    finally:
        engine.close()  # type: ignore[attr-defined]
    assert victim.poll() is not None  # it was killed mid-solve (after the first block)
    _same(local, remote)


@pytest.mark.slow
def test_cli_on_cluster_records_engine_and_writes_the_local_file(
    cluster: Cluster, tmp_path: Path
) -> None:
    """`mftg solve --scheduler` writes tables identical to the in-process file and records
    ``{"kind": "dask", ...}`` in --json and in the file's options; MFTG_SCHEDULER works too."""
    import h5py

    runner = CliRunner()
    a, b = tmp_path / "local.h5", tmp_path / "dask.h5"
    r1 = runner.invoke(app, ["solve", str(GAME), "-r", str(R), "-o", str(a), "--json"])
    assert r1.exit_code == 0, r1.output
    r2 = runner.invoke(app, ["solve", str(GAME), "-r", str(R), "-o", str(b), "--json"],
                       env={"MFTG_SCHEDULER": cluster.address})  # fmt: skip
    assert r2.exit_code == 0, r2.output
    j1, j2 = json.loads(r1.stdout), json.loads(r2.stdout)
    assert j1["engine"]["kind"] == "local"
    assert j2["engine"]["kind"] == "dask" and j2["engine"]["address"] == cluster.address
    assert j2["engine"]["workers"] == 2 and j2["engine"]["tasks"] > 0
    assert j1["lower_value"] == j2["lower_value"] and j1["upper_value"] == j2["upper_value"]
    with h5py.File(a) as fa, h5py.File(b) as fb:
        names: list[str] = []
        fa.visit(lambda n: names.append(n) if isinstance(fa[n], h5py.Dataset) else None)
        for n in names:
            np.testing.assert_array_equal(fa[n][()], fb[n][()])
        assert json.loads(fb.attrs["options"])["engine"]["kind"] == "dask"


@pytest.mark.slow
def test_cluster_that_loses_every_worker_fails_cleanly(cluster: Cluster, tmp_path: Path) -> None:
    """Both workers killed mid-solve: one line naming the scheduler, exit 2, no results file."""
    from mftg_cli.errors import UserError
    from mftg_cli.runtime.engine import make_engine

    game = load_game(GAME)
    engine = make_engine(cluster.address)

    def kill_all(stage: str, done: int, total: int) -> None:
        for w in cluster.workers:
            if w.poll() is None:
                w.kill()
                w.wait(timeout=10)

    from mftg_cli.runtime import engine as engine_mod

    old = engine_mod.LOST_TIMEOUT
    engine_mod.LOST_TIMEOUT = 3.0
    try:
        with pytest.raises(UserError) as e:
            solve(game, R, R, block=BLOCK, engine=engine, progress=kill_all)
    finally:
        engine_mod.LOST_TIMEOUT = old
        engine.close()  # type: ignore[attr-defined]
    (line,) = e.value.problems
    assert cluster.address in line and "no results file" in line


def test_nobody_listening_exits_2_within_seconds(tmp_path: Path) -> None:
    """A scheduler address nobody listens on: exit 2 within seconds, naming the address, and
    no results file."""
    address = f"tcp://127.0.0.1:{_free_port()}"
    out = tmp_path / "x.h5"
    t0 = time.monotonic()
    r = CliRunner().invoke(app, ["solve", str(GAME), "-r", "3", "-o", str(out), "--scheduler",
                                 address])  # fmt: skip
    assert r.exit_code == 2, r.output
    assert time.monotonic() - t0 < 20
    assert address in r.output and "--scheduler" in r.output
    assert len(r.output.strip().splitlines()) == 1
    assert not out.exists()


def test_a_result_the_scheduler_forgot_is_computed_again_under_a_new_key() -> None:
    """The race behind the rare "cancelled for reason: already forgotten" failure after a worker
    was killed: a finished task's result is lost before the gather. The gather submits the
    same block again (``again``), and every block comes back exactly once; a result forgotten
    with no way to resubmit is still an error."""
    from distributed.client import FutureCancelledError

    from mftg_cli.runtime.engine import DaskEngine

    class Fut:
        def __init__(self, key: str, value: object, forgotten: bool = False) -> None:
            self.key, self.value, self.forgotten = key, value, forgotten

        def done(self) -> bool:
            return True

        def result(self) -> object:
            if self.forgotten:
                raise FutureCancelledError(self.key, reason="already forgotten")
            return ("w1", self.value)

    class Client:
        status = "running"

        def gather(self, done: list[Fut]) -> list[object]:
            return [f.result() for f in done]

    eng = object.__new__(DaskEngine)
    eng.client, eng.task_timeout, eng.workers_finished = Client(), None, set()  # type: ignore[assignment]
    resubmitted: list[str] = []

    def again(fut: object) -> object:
        key = fut.key  # type: ignore[attr-defined]
        resubmitted.append(key)
        return Fut(key + "-again", int(key[1:]))

    pending = [Fut("b0", 0), Fut("b1", 1, forgotten=True), Fut("b2", 2, forgotten=True)]
    got = list(eng._gather(pending, again))  # type: ignore[arg-type]
    assert sorted(got) == [0, 1, 2] and resubmitted == ["b1", "b2"]
    assert eng.workers_finished == {"w1"}
    with pytest.raises(FutureCancelledError, match="already forgotten"):
        list(eng._gather([Fut("b0", 0, forgotten=True)]))  # type: ignore[arg-type]

    def never(fut: object) -> object:  # lost again every time: bounded, then the error
        return Fut(fut.key, 0, forgotten=True)  # type: ignore[attr-defined]

    with pytest.raises(FutureCancelledError):
        list(eng._gather([Fut("b0", 0, forgotten=True)], never))  # type: ignore[arg-type]
