"""Issue 20, reliability round 3: concurrent sweeps, failing writes, runaway children, misuse.

Each test states the promise it checks (README, Reliability): bad input exits 2 with one line
naming the place; nothing is lost (no partial file, temporaries removed, the rest of a sweep
kept); numbers never come from the wrong source. Subprocesses are used only where the process
itself is the subject (a file-size limit, kill -9); each is small.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest

from mftg_cli.errors import UserError
from mftg_cli.runtime import outputs
from mftg_cli.runtime import sweep as sw
from tests.conftest import BASE_GAME, GAMES_DIR, invoke

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE1 = GAMES_DIR / "example1.yaml"
MAIN = "from mftg_cli.cli import main; main()"


def _rows(code_out_err: tuple[int, str, str]) -> list[dict[str, object]]:
    code, so, se = code_out_err
    assert code == 0, se
    rows: list[dict[str, object]] = json.loads(so)["rows"]
    return rows


def _tmp_files(d: Path) -> list[str]:
    return [p.name for p in d.rglob("*") if ".tmp-" in p.name]


# --------------------------------------------------------------------------- concurrent sweeps
def test_a_second_sweep_on_a_locked_folder_exits_2_naming_the_holder(tmp_path: Path) -> None:
    """While one sweep holds the folder (its lock taken here), a second exits 2 at once with
    one line naming the holder's pid and writes nothing; once released, the folder is free."""
    game = tmp_path / "g.yaml"
    game.write_text(BASE_GAME)
    out = tmp_path / "s"
    out.mkdir()
    lock = sw.lock_folder(out)
    try:
        t0 = time.monotonic()
        code, _, se = invoke("sweep", game, "--set", "rho=0.4", "-r", "3", "-o", out, "-j", "1")
        assert code == 2 and time.monotonic() - t0 < 10
        assert se.strip() == se.strip().splitlines()[0]
        assert se.startswith(f"--output: {out} is in use by another sweep (pid {os.getpid()} on ")
        assert sorted(p.name for p in out.iterdir()) == [sw.LOCK_NAME]  # nothing written
    finally:
        lock.release()
    rows = _rows(invoke("sweep", game, "--set", "rho=0.4", "-r", "3", "-o", out, "-j", "1",
                        "--json"))  # fmt: skip
    assert [r["status"] for r in rows] == ["ok"]
    lock = sw.lock_folder(out)  # the sweep released it when it ended
    lock.release()


def test_a_sweep_solves_the_text_it_planned_not_what_the_file_holds(tmp_path: Path) -> None:
    """Issue 20: another sweep rewrote DIR/<stem>.yaml between planning and solving, and its
    game was solved and reported ok. The text in memory is what is solved (and embedded)."""
    game = tmp_path / "g.yaml"
    game.write_text(BASE_GAME)
    out = tmp_path / "s"
    plan = sw.plan_sweep(game, ["rho=0.4"], "4", output=out)
    sw.prepare_output(plan)
    (variant,) = plan.variants
    variant.game_file.write_text(variant.text.replace("rho: 0.4", "rho: 0.6"))  # the intruder
    report = sw.run_sweep(plan, jobs=1)
    (row,) = report.rows
    assert row["status"] == "ok"
    with h5py.File(variant.output) as f:
        assert f.attrs["game_yaml"] == variant.text
    clean = tmp_path / "clean.yaml"
    clean.write_text(variant.text)
    code, so, se = invoke("solve", clean, "-r", "4", "-o", tmp_path / "clean.h5", "--json")
    assert code == 0, se
    assert row["lower_value"] == json.loads(so)["lower_value"]


@pytest.mark.parametrize("name", ["sweep.json", "sweep.csv", sw.LOCK_NAME, "rho=0.4_r3.h5"])
def test_a_sweep_never_overwrites_the_game_file(tmp_path: Path, name: str) -> None:
    game = tmp_path / name  # the game file sits in the output folder under an output's name
    game.write_text(BASE_GAME)
    code, _, se = invoke("sweep", game, "--set", "rho=0.4", "-r", "3", "-o", tmp_path, "-j", "1")
    assert code == 2 and se.startswith(f"--output: {game} is the game file itself"), se
    assert game.read_text() == BASE_GAME
    png = tmp_path / "game.png"
    png.write_text(BASE_GAME)
    code, _, se = invoke("sweep", png, "--set", "rho=0.4", "-r", "3", "-o", tmp_path / "o",
                         "-j", "1", "--plot", png)  # fmt: skip
    assert code == 2 and se.startswith(f"--plot: {png} is the game file itself"), se
    assert png.read_text() == BASE_GAME


def test_sweep_tables_list_the_variants_of_earlier_runs(tmp_path: Path) -> None:
    """Issue 19 item 7: sweep.csv/sweep.json list every variant in the folder, this run's
    first, then earlier runs' still backed by their files (a deleted results file drops its
    row; a re-solved variant is listed once, as this run's)."""
    game = tmp_path / "g.yaml"
    game.write_text(BASE_GAME)
    out = tmp_path / "s"
    base = ("sweep", game, "-r", "3", "-o", out, "-j", "1", "--json")
    first = _rows(invoke(*base, "--set", "rho=0.3,0.4,0.5"))
    assert [r["run"] for r in first] == ["current"] * 3
    Path(str(first[2]["output"])).unlink()  # rho = 0.5 is no longer in the folder
    rows = _rows(invoke(*base, "--set", "rho=0.4,0.6"))
    assert [(r["values"], r["run"]) for r in rows] == [
        ({"rho": 0.4}, "current"), ({"rho": 0.6}, "current"), ({"rho": 0.3}, "earlier"),
    ]  # fmt: skip
    assert rows[2]["lower_value"] == first[0]["lower_value"]
    assert json.loads((out / "sweep.json").read_text())["rows"] == rows
    csv = (out / "sweep.csv").read_text().splitlines()
    assert csv[0].startswith("rho,") and csv[0].endswith(",run") and len(csv) == 4
    assert csv[3].startswith("0.3,") and csv[3].endswith(",earlier")


# --------------------------------------------------------------------------- failing writes
def _fail_writes_after(monkeypatch: pytest.MonkeyPatch, limit: int, err: int) -> None:
    """os.pwrite (SafeFile's only write) fails with ``err`` once ``limit`` bytes are written."""
    real = os.pwrite
    written = [0]

    def pwrite(fd: int, data: bytes, offset: int) -> int:
        n = min(len(data), limit - written[0])
        if n <= 0:
            raise OSError(err, os.strerror(err))
        written[0] += n
        return real(fd, memoryview(data)[:n], offset)

    monkeypatch.setattr(os, "pwrite", pwrite)


@pytest.mark.parametrize("limit", [0, 3000, 200_000])
def test_a_results_file_write_that_fails_part_way_is_one_error_and_no_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, limit: int
) -> None:
    """HDF5 never sees the failure (h5py crashed after one), so the write ends with a
    UserError naming the path and the errno, the temporary file removed and an existing
    target untouched; at any point of the file (the superblock, a table, the end)."""
    from mftg_cli.coordinator.solver import solve
    from mftg_cli.game.compile import load_game
    from mftg_cli.runtime.results_file import write_solution

    game = load_game(EXAMPLE1)
    sol = solve(game, 40, 40)
    target = tmp_path / "x.h5"
    target.write_bytes(b"previous")
    _fail_writes_after(monkeypatch, limit, errno.ENOSPC)
    with pytest.raises(UserError) as e:
        write_solution(sol, game, target)
    assert e.value.problems == [f"{target}: cannot write: No space left on device (ENOSPC)"]
    assert target.read_bytes() == b"previous" and not _tmp_files(tmp_path)


def test_safe_file_reads_back_what_was_written_after_a_failure(tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch
                                                               ) -> None:  # fmt: skip
    _fail_writes_after(monkeypatch, 100_000, errno.EFBIG)
    f = outputs.SafeFile(tmp_path / "t")
    rng = np.random.default_rng(0)
    image = bytearray()
    for _ in range(40):  # appends and overwrites across the failure point and page bounds
        pos = int(rng.integers(0, len(image) + 1))
        chunk = rng.bytes(int(rng.integers(1, 20_000)))
        f.seek(pos)
        assert f.write(chunk) == len(chunk)
        image[pos : pos + len(chunk)] = chunk
        f.seek(0)
        assert f.read(len(image)) == bytes(image)
    assert f.error is not None and f.error.errno == errno.EFBIG
    with pytest.raises(OSError):
        f.close()


#: Runs mftg commands in one fresh process, each under its own RLIMIT_FSIZE (the soft limit,
#: lowered and raised again): a crash of one (h5py segfaulted) kills the process and fails the
#: test. Output is captured in memory, so only the commands' own files meet the limit.
_LIMITED = r"""
import json, resource, sys
from typer.testing import CliRunner
from mftg_cli.cli import app
hard = resource.getrlimit(resource.RLIMIT_FSIZE)[1]
out = []
for limit, args in json.loads(sys.argv[1]):
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    r = CliRunner().invoke(app, args)
    resource.setrlimit(resource.RLIMIT_FSIZE, (hard, hard))
    out.append([r.exit_code, r.stdout, r.stderr])
print(json.dumps(out))
"""


def _run_limited(runs: list[tuple[int, list[object]]], cwd: Path) -> list[tuple[int, str, str]]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    spec = json.dumps([[limit, [str(a) for a in args]] for limit, args in runs])
    r = subprocess.run([sys.executable, "-c", _LIMITED, spec], env=env, cwd=cwd,
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    return [tuple(x) for x in json.loads(r.stdout)]  # type: ignore[misc]


def _one_line(err: str) -> str:
    assert "Traceback" not in err and "Exception ignored" not in err, err
    return err.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def small_results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("r") / "e1-r30.h5"
    code, _, se = invoke("solve", EXAMPLE1, "-r", "30", "-o", path, "-q")
    assert code == 0, se
    return path


@pytest.mark.slow
def test_solve_sweep_and_plot_under_a_file_size_limit(tmp_path: Path, small_results: Path) -> None:
    """RLIMIT_FSIZE at 100 KiB (EFBIG): `solve` (a 0.4 MB file) exits 2 with one line naming the
    path and the errno and leaves no temporary file (it segfaulted); `sweep -j 1` fails the
    large variant, keeps the small one and still writes sweep.csv (it segfaulted); `plot -o
    x.pdf` exits 2 likewise (it exited 1)."""
    limit = 100 * 1024
    (solve, _, solve_err), (sweep, sweep_out, sweep_err), (plot, _, plot_err) = (
        _run_limited([
            (limit, ["solve", EXAMPLE1, "-r", "60", "-o", "x.h5", "-q"]),
            (limit, ["sweep", EXAMPLE1, "--set", "rho=0.4", "-r", "4,60", "-o", "s", "-j", "1",
                     "--json"]),
            (16 * 1024, ["plot", small_results, "values", "-o", "x.pdf"]),
        ], tmp_path)
    )  # fmt: skip
    assert solve == 2, solve_err
    assert _one_line(solve_err) == "x.h5: cannot write: File too large (EFBIG)"
    assert not (tmp_path / "x.h5").exists()

    assert sweep == 2, sweep_err
    rows = json.loads(sweep_out)["rows"]
    assert [row["status"] for row in rows] == ["ok", "failed"]
    assert rows[1]["message"] == f"{Path('s') / 'rho=0.4_r60.h5'}: cannot write: File too " \
                                 "large (EFBIG)"  # fmt: skip
    assert _one_line(sweep_err).endswith("cannot write: File too large (EFBIG)")
    assert (tmp_path / "s" / "rho=0.4_r4.h5").exists() and (tmp_path / "s" / "sweep.csv").exists()
    assert not (tmp_path / "s" / "rho=0.4_r60.h5").exists()

    assert plot == 2, plot_err
    assert _one_line(plot_err) == "x.pdf: cannot write: File too large (EFBIG)"
    assert not (tmp_path / "x.pdf").exists() and not _tmp_files(tmp_path)


@pytest.fixture
def small_tmpfs(tmp_path: Path) -> Iterator[Path]:
    """A 128 KiB tmpfs (root only; skipped where mounting is not allowed)."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=128k", "tmpfs", str(mnt)],
                       capture_output=True, text=True)  # fmt: skip
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()})")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.slow
def test_writes_on_a_full_tmpfs(small_tmpfs: Path, small_results: Path) -> None:
    """ENOSPC on a real file system: solve, plot and the sweep's results files fail with one
    line naming path and errno; the sweep's small files (variants, sweep.csv) are written."""
    x = small_tmpfs / "x.h5"
    code, _, se = invoke("solve", EXAMPLE1, "-r", "30", "-o", x, "-q")  # 150 KB
    assert code == 2 and _one_line(se) == f"{x}: cannot write: No space left on device (ENOSPC)"
    pdf = small_tmpfs / "x.pdf"
    (small_tmpfs / "fill").write_bytes(b"\0" * (112 * 1024))
    code, _, se = invoke("plot", small_results, "values", "-o", pdf)
    assert code == 2 and _one_line(se) == f"{pdf}: cannot write: No space left on device (ENOSPC)"
    (small_tmpfs / "fill").unlink()
    s = small_tmpfs / "s"
    code, _, se = invoke("sweep", EXAMPLE1, "--set", "rho=0.4", "-r", "30", "-o", s, "-j", "1")
    assert code == 2 and "No space left on device (ENOSPC)" in se
    assert (s / "sweep.csv").exists() and not _tmp_files(small_tmpfs)


def test_an_output_name_whose_temporary_name_is_too_long_is_refused_first(tmp_path: Path) -> None:
    """249 characters are a legal name but `.NAME.tmp-PID` is not: refused before the solve."""
    name = "a" * 245 + ".h5"
    t0 = time.monotonic()
    code, _, se = invoke("solve", EXAMPLE1, "-o", tmp_path / name)
    assert code == 2 and time.monotonic() - t0 < 5
    assert se.startswith(f"--output: {tmp_path / name}: the name is too long: its temporary "), se
    assert not list(tmp_path.iterdir())
    outputs.check_name_length(tmp_path / ("a" * 239 + ".h5"))  # 242 bytes: fits


# --------------------------------------------------------------------------- processes
def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    out: set[int] = set()
    todo = [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        return "zombie" not in Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False


def _until(cond: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.1)
    return cond()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.slow
def test_kill_9_of_a_parallel_sweep_leaves_no_process(tmp_path: Path) -> None:
    """`sweep -j 2` SIGKILLed while its pool solves: the forkserver, the resource tracker and
    both pool processes (about 250 MB each) are gone within seconds. They used to run on: the
    forkserver lives while its children do, and they held the tracker's pipe."""
    out = tmp_path / "s"
    cmd = [sys.executable, "-c", MAIN, "sweep", str(EXAMPLE1), "--set", "rho=0.2:0.8:4", "-r",
           "150", "-o", str(out), "-j", "2", "-q"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    below: set[int] = set()
    try:
        # the tracker, the forkserver and two pool processes; then a moment to start solving
        assert _until(lambda: len(_descendants(proc.pid)) >= 4, 90), "the pool did not start"
        time.sleep(1.0)
        assert proc.poll() is None, "finished before it could be killed"
        below = _descendants(proc.pid)
        proc.kill()
        proc.wait(timeout=10)
        assert _until(lambda: not any(_alive(p) for p in below), 15), [
            p for p in below if _alive(p)
        ]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        for p in below:  # our own children, should the test have failed
            if _alive(p):
                os.kill(p, signal.SIGKILL)


def test_jobs_are_capped_at_the_cores_and_counted_against_memory(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(sw, "usable_cores", lambda: 2)
    gib = 1024**3
    monkeypatch.setattr("mftg_cli.memory.memory_limit", lambda m=None: 8 * gib)
    jp = sw.plan_jobs(None, 10)
    assert (jp.jobs, jp.note) == (2, None)
    assert jp.max_memory == (8 * gib - 2 * sw.PROCESS_BYTES) // 2
    jp = sw.plan_jobs(64, 10)
    assert jp.jobs == 2 and jp.note is not None and jp.note.startswith("--jobs: 64 is more than")
    assert sw.plan_jobs(8, 10, oversubscribe=True).jobs == 8
    assert sw.plan_jobs(8, 3, oversubscribe=True).jobs == 3  # no more processes than variants
    assert sw.plan_jobs(8, 10, max_memory=123).max_memory == 123
    with pytest.raises(UserError, match=r"^--jobs: 64 processes need about .* give --jobs 27 or"):
        sw.plan_jobs(64, 100, oversubscribe=True)  # 64 x 300 MiB > 8 GiB
    monkeypatch.setattr("mftg_cli.memory.memory_limit", lambda m=None: sw.PROCESS_BYTES)
    assert sw.plan_jobs(None, 10).jobs == 1  # a default that does not fit is lowered


# --------------------------------------------------------------------------- inputs
def test_a_fifo_game_file_is_refused_at_once_and_a_pipe_is_read_once(tmp_path: Path) -> None:
    """A FIFO nobody writes to blocked for ever; now exit 2 at once. /dev/stdin from a pipe is
    read once, so solve and sweep work with it as validate does."""
    fifo = tmp_path / "game.fifo"
    os.mkfifo(fifo)
    for cmd in (("validate", fifo), ("solve", fifo, "-r", "3", "-o", tmp_path / "x.h5"),
                ("sweep", fifo, "--set", "rho=0.4", "-o", tmp_path / "s")):  # fmt: skip
        t0 = time.monotonic()
        code, _, se = invoke(*cmd)
        assert code == 2 and time.monotonic() - t0 < 5, se
        assert se.strip() == f"{fifo}: a FIFO (named pipe) or pipe with nothing written to it; " \
                             "give the game file as a regular file"  # fmt: skip
    p = tmp_path / "p"
    for cmd in (("solve", "-r", "3", "-o", tmp_path / "p.h5"),
                ("sweep", "--set", "rho=0.4", "-r", "3", "-o", p, "-j", "1")):  # fmt: skip
        r, w = os.pipe()  # what `cat game.yaml | mftg solve /dev/stdin` reads
        os.write(w, BASE_GAME.encode())
        os.close(w)
        try:
            code, _, se = invoke(cmd[0], f"/dev/fd/{r}", *cmd[1:])
        finally:
            os.close(r)
        assert code == 0, se


@pytest.mark.parametrize("value", ["0", "1000", "abc", "-1", ""])
def test_numba_num_threads_out_of_range_is_one_line_exit_2(value: str, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from mftg_cli.cli import app

    r = CliRunner().invoke(app, ["validate", str(EXAMPLE1)], env={"NUMBA_NUM_THREADS": value})
    assert r.exit_code == 2, r.output
    assert r.stderr.startswith("NUMBA_NUM_THREADS: must be a whole number of threads from 1 to ")
    assert len(r.stderr.strip().splitlines()) == 1


def test_lists_are_parsed_strictly_and_name_the_text_typed() -> None:
    from mftg_cli.cli.app import parse_int_list
    from mftg_cli.runtime.variants import parse_values

    assert parse_int_list("8, 16,40", "--n") == [8, 16, 40]
    for text, message in (
        ("8,,16", "--n: an empty item in '8,,16'"),
        ("8,16,", "--n: an empty item in '8,16,'"),
        ("", "--n: no values (give a comma list like 8,16,40)"),
        ("8,x", "--n: 'x' is not a whole number (e.g. --n 8,16,40)"),
        ("8,0", "--n: '0' is below 1"),
        ("8,8", "--n: '8' is repeated in '8,8'"),
    ):
        with pytest.raises(UserError) as e:
            parse_int_list(text, "--n")
        assert e.value.problems == [message]
    with pytest.raises(UserError) as e:
        parse_values("0.4,1e400", "--set rho")
    assert e.value.problems == ["--set rho: '1e400' is not a finite number (too large for a float)"]
    code, _, se = invoke("sweep", EXAMPLE1, "--set", "rho=1e400")
    assert code == 2 and "'1e400'" in se and "inf" not in se
    code, _, se = invoke("sweep", EXAMPLE1, "-r", "5,,10")
    assert code == 2 and se.strip() == "--resolution: an empty item in '5,,10'"


def test_a_results_file_whose_policies_option_denies_tables_it_holds_is_refused(
    small_results: Path, tmp_path: Path
) -> None:
    """options.policies = none but the tables are there, one with a NaN target: unchecked, it
    passed `inspect`, which then called the tables absent while listing them."""
    bad = tmp_path / "bad.h5"
    bad.write_bytes(small_results.read_bytes())
    with h5py.File(bad, "r+") as f:
        options = json.loads(f.attrs["options"])
        f.attrs["options"] = json.dumps({**options, "policies": "none"})
        f["policies/blue_maxmin/target"][0, 0, 0, 0] = np.nan
    for cmd in (("inspect", bad), ("evaluate", bad, "--n", "4", "--episodes", "10")):
        code, _, se = invoke(*cmd)
        assert code == 2, se
        assert se.strip() == (
            f"{bad}: its policies option is 'none' (no policy tables), but it holds "
            "/policies/blue_maxmin/local, /policies/blue_maxmin/target, "
            "/policies/blue_minmax_reply/local, ...: edited or damaged (solve it again)"
        )
