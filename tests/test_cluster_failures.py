"""Foreign and failing clusters (issue 20): a server that is not a dask scheduler, a worker of
another mftg build, a constant terminal reward (identical tables broadcast at two steps), a
cluster on which no task finishes. One scheduler and two workers on 127.0.0.1 serve every test
of the module (started once: a few seconds); each failure must be one line, exit 2, within a
bounded time, with none of distributed's own tracebacks."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from mftg_cli.coordinator.solver import LocalEngine, solve
from mftg_cli.errors import UserError
from mftg_cli.game.compile import compile_game
from mftg_cli.runtime import cluster as cluster_mod
from tests.conftest import BASE_GAME, invoke
from tests.test_distributed import DASK, ROOT, Cluster

pytestmark = pytest.mark.skipif(not DASK.exists(), reason="the dask command is not installed")

#: BASE_GAME with a constant terminal reward and no reward before it: J_2 = J_1 = 1, so the
#: same tables are broadcast at both steps (issue 20: 15 of 19 cluster runs hung or failed with
#: "lost dependencies" while their keys were hashes of the data).
CONSTANT = BASE_GAME.replace('  2: "mu[x2]"', "  2: 1")


@pytest.fixture(scope="module")
def shared(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    c = Cluster(tmp_path_factory.mktemp("cluster"))
    try:
        yield c
    finally:
        c.close()


def _same(a: object, b: object) -> None:
    for name in ("lower", "upper"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    pa, pb = a.policies, b.policies  # type: ignore[attr-defined]
    assert pa.keys() == pb.keys()
    for k in pa:
        np.testing.assert_array_equal(pa[k].target, pb[k].target)
        np.testing.assert_array_equal(pa[k].local, pb[k].local)


@pytest.mark.slow
def test_constant_terminal_reward_ten_times_in_a_row(shared: Cluster) -> None:
    """Ten solves on one client, each the in-process tables bit for bit, none hanging: every
    scattered table has a key of its own (solve, t, role), not a hash of its content."""
    from mftg_cli.runtime.engine import DaskEngine

    game = compile_game(CONSTANT)
    local = solve(game, 4, 4, block=7, engine=LocalEngine())
    assert np.all(local.lower == 1.0) and np.all(local.upper == 1.0)
    client = cluster_mod.connect(shared.address)
    try:
        for run in range(10):
            engine = DaskEngine(client, shared.address, task_timeout=20.0)
            t0 = time.monotonic()
            remote = solve(game, 4, 4, block=7, engine=engine)  # 4 blocks per t, 2 steps
            assert time.monotonic() - t0 < 20, f"run {run} took too long"
            _same(local, remote)
            info = engine.describe()
            assert info["workers"] == 2 and info["tasks"] == 2 * 4
            # the record counts the workers that finished tasks, with those at the start
            assert engine.workers_finished and engine.workers_finished <= engine.workers_at_start
    finally:
        cluster_mod.close_quietly(client)


@pytest.mark.slow
def test_no_task_finishing_within_the_task_timeout_stops_the_solve(shared: Cluster) -> None:
    from mftg_cli.runtime.engine import DaskEngine

    game = compile_game(CONSTANT)
    client = cluster_mod.connect(shared.address)
    try:
        engine = DaskEngine(client, shared.address, task_timeout=1e-6)
        with pytest.raises(UserError) as e:
            solve(game, 4, 4, block=7, engine=engine)
    finally:
        cluster_mod.close_quietly(client)
    (line,) = e.value.problems
    assert "--task-timeout" in line and shared.address in line and "no results file" in line


class _Http(BaseHTTPRequestHandler):
    def do_GET(self) -> None:  # pragma: no cover - dask never sends an HTTP request
        self.send_response(200)
        self.end_headers()

    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture
def http_server() -> Iterator[str]:
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Http)
    th = threading.Thread(target=server.serve_forever, daemon=True)
    th.start()
    try:
        yield f"tcp://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


@pytest.fixture
def chatty_server() -> Iterator[str]:
    """A server that greets every connection with an HTTP status line (as some proxies do)."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(8)
    stop = threading.Event()

    def serve() -> None:
        sock.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = sock.accept()
            except OSError:
                continue
            with conn:
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
                time.sleep(0.5)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        yield f"tcp://127.0.0.1:{sock.getsockname()[1]}"
    finally:
        stop.set()
        th.join(timeout=5)
        sock.close()


def _one_clean_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and "Exception ignored" not in err and "ERROR" not in err
    return lines[0]


@pytest.mark.slow
def test_a_non_dask_server_as_scheduler_exits_2_within_the_connect_timeout(
    http_server: str, chatty_server: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An HTTP server (it waits for a request: dask's client hung there for minutes) and a
    server that answers with an HTTP line (a 3 EiB MemoryError, exit 1): exit 2, one line
    naming the address, within the connect timeout; MFTG_SCHEDULER is named when it gave the
    address; a sweep likewise."""
    monkeypatch.setattr(cluster_mod, "CONNECT_TIMEOUT", 1.5)
    game = tmp_path / "g.yaml"
    game.write_text(BASE_GAME)
    out = tmp_path / "x.h5"
    for address in (http_server, chatty_server):
        t0 = time.monotonic()
        code, _, err = invoke("solve", game, "-r", "3", "-o", out, "--scheduler", address)
        elapsed = time.monotonic() - t0
        assert code == 2 and elapsed < 1.5 + 3, (code, elapsed, err)
        line = _one_clean_line(err)
        assert line.startswith(f"--scheduler: {address!r} is not a dask scheduler"), line
        assert not out.exists()
    monkeypatch.setenv("MFTG_SCHEDULER", http_server)
    code, _, err = invoke("solve", game, "-r", "3", "-o", out)
    assert code == 2 and _one_clean_line(err).startswith("MFTG_SCHEDULER: "), err
    code, _, err = invoke("sweep", game, "--set", "rho=0.4", "-r", "3", "-o", tmp_path / "s")
    assert code == 2 and _one_clean_line(err).startswith("MFTG_SCHEDULER: "), err
    monkeypatch.setenv("MFTG_SCHEDULER", "nonsense")
    code, _, err = invoke("solve", game, "-r", "3", "-o", out)
    assert code == 2 and _one_clean_line(err).startswith("MFTG_SCHEDULER: cannot reach"), err


def test_a_task_for_another_build_refuses_to_run() -> None:
    cluster_mod.check_build(cluster_mod.package_build())  # the same build runs
    with pytest.raises(cluster_mod.WrongBuild, match="not the client's build 000000000000"):
        cluster_mod.check_build("0" * 64)


def _wait_workers(address: str, n: int, timeout: float = 40) -> None:
    from distributed import Client

    with Client(address, timeout=10, set_as_default=False) as c:
        deadline = time.monotonic() + timeout
        while len(c.scheduler_info()["workers"]) != n:
            assert time.monotonic() < deadline, f"not {n} workers"
            time.sleep(0.2)


@pytest.mark.slow
def test_a_worker_of_another_version_is_refused_naming_it(
    shared: Cluster, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """A third worker importing a copy of mftg whose version differs: connect() refuses the
    cluster with exit 2 naming that worker, before any task (last in the module: the worker is
    stopped again and the cluster is back to two)."""
    copy = tmp_path / "other"
    shutil.copytree(ROOT / "mftg_cli", copy / "mftg_cli",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    version = copy / "mftg_cli" / "_version.py"
    version.write_text(version.read_text().replace('__version__ = "', '__version__ = "9.9-'))
    env = {**os.environ, "PYTHONPATH": str(copy)}
    worker = subprocess.Popen(
        [str(DASK), "worker", shared.address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
         "--host", "127.0.0.1", "--name", "intruder"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path,
    )  # fmt: skip
    try:
        _wait_workers(shared.address, 3)
        t0 = time.monotonic()
        with pytest.raises(UserError) as e:
            cluster_mod.connect(shared.address, option="--scheduler")
        assert time.monotonic() - t0 < 30
        (line,) = e.value.problems
        assert line.startswith("--scheduler: worker tcp://127.0.0.1:") and "runs mftg 9.9-" in line
        assert "install the same mftg on every worker" in line
    finally:
        worker.kill()
        worker.wait(timeout=10)
    _wait_workers(shared.address, 2)


class _StuckFuture:
    def __init__(self, key: str) -> None:
        self.key = key

    def done(self) -> bool:
        return False


class _StuckClient:
    """A client whose tasks never finish (a hung cluster), or that lost its scheduler."""

    def __init__(self, status: str = "running") -> None:
        self.status = status
        self.cancelled: list[object] = []

    def submit(self, fn: object, task: object, key: str, pure: bool) -> _StuckFuture:
        return _StuckFuture(key)

    def cancel(self, futures: list[object]) -> None:
        self.cancelled += futures


@pytest.mark.parametrize(
    ("status", "timeout", "reason"),
    [("running", 0.3, "no variant finished within 0.3 s on the dask cluster at ? "
                      "(--task-timeout)"),
     ("closed", None, "lost the dask scheduler at ? (client closed)")],
)  # fmt: skip
def test_a_sweep_on_a_hung_or_lost_cluster_fails_its_variants_and_goes_on(
    tmp_path: Path, status: str, timeout: float | None, reason: str
) -> None:
    """Every variant still running is failed with one line (the timeout or the lost
    scheduler), within bounded time, and the sweep still writes sweep.csv."""
    from mftg_cli.runtime import sweep as sw

    game = tmp_path / "g.yaml"
    game.write_text(BASE_GAME)
    plan = sw.plan_sweep(game, ["rho=0.4,0.6"], "3", output=tmp_path / "s")
    client = _StuckClient(status)
    t0 = time.monotonic()
    report = sw.run_sweep(plan, client=client, task_timeout=timeout,  # type: ignore[arg-type]
                          option="MFTG_SCHEDULER")  # fmt: skip
    assert time.monotonic() - t0 < 5
    assert [(r["status"], r["message"]) for r in report.rows] == [
        ("failed", f"MFTG_SCHEDULER: {reason}")
    ] * 2
    assert len(client.cancelled) == 2 and (tmp_path / "s" / "sweep.csv").exists()
