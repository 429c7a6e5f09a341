"""Issue 27, items 2c, 4 and 5 (the command line's messages and a new user's friction): output
names refused before the work, a closed stdout (``| head``), ``sweep --tolerance``/
``--max-iterations``/``--policies``, ``sweep --zip`` with ``-r``, the memory estimate of
sub-population teams, the pool's start, the value a trajectory attains, and block mean fields
printed with their sub-populations' names."""

from __future__ import annotations

import fcntl
import json
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from mftg_cli.game.compile import load_game
from mftg_cli.runtime import variants as va
from tests.conftest import GAMES_DIR, invoke

EXAMPLE1 = GAMES_DIR / "example1.yaml"
DISCOUNTED = GAMES_DIR / "example1_discounted.yaml"
TWO_KINDS = GAMES_DIR / "two_kinds.yaml"
MFTG = [sys.executable, "-m", "mftg_cli.cli"]


@pytest.fixture(scope="module")
def ex1_result(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ex1") / "ex1.h5"
    code, _, err = invoke("solve", EXAMPLE1, "-r", "4", "-o", out, "--quiet")
    assert code == 0, err
    return out


# --------------------------------------------------------------------------- 1. output names
def _boom(*args: object, **kwargs: object) -> None:
    raise AssertionError("the work started before the output was checked")


@pytest.mark.parametrize(
    ("argv", "option", "work"),
    [
        (["solve", EXAMPLE1, "-r", "3", "-o", "{long}.h5"], "--output",
         "mftg_cli.runtime.jobs.run_solve"),
        (["plot", "{result}", "values", "-o", "{long}.png"], "--output",
         "mftg_cli.plots.figures.figure_for"),
        (["plot", "{result}", "values", "-o", "{tmp}/ok.png", "--data", "{long}.npz"], "--data",
         "mftg_cli.plots.figures.figure_for"),
        (["gap", "{result}", "--n", "8", "--csv", "{long}.csv"], "--csv",
         "mftg_cli.finite.gap.gap_study"),
        (["gap", "{result}", "--n", "8", "--plot", "{long}.png"], "--plot",
         "mftg_cli.finite.gap.gap_study"),
        (["sweep", EXAMPLE1, "-r", "3", "-o", "{tmp}/sw", "--plot", "{long}.png"], "--plot",
         "mftg_cli.runtime.sweep.run_sweep"),
    ],
)  # fmt: skip
def test_an_output_name_too_long_for_its_temporary_file_is_refused_before_the_work(
    argv: list[object], option: str, work: str, ex1_result: Path, tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    """A name of 250 bytes is legal (NAME_MAX 255), but the atomic write's temporary file beside
    it (``.NAME.tmp-PID``) is not: exit 2 naming the option, before the work (the work's
    function is replaced by one that fails the test), nothing written."""
    module, name = work.rsplit(".", 1)
    monkeypatch.setattr(module + "." + name, _boom)
    long = str(tmp_path / ("n" * 246))
    args = [str(a).format(long=long, result=ex1_result, tmp=tmp_path) for a in argv]
    code, _, err = invoke(*args)
    assert code == 2, err
    assert err.startswith(f"{option}: ") and "the name is too long" in err, err
    assert len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_default_output_too_long_is_refused_before_the_work(
    write_game: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``results/<name>-r<R>.h5`` from a long game name: refused as if given with -o."""
    monkeypatch.setattr("mftg_cli.runtime.jobs.run_solve", _boom)
    monkeypatch.chdir(tmp_path)
    text = EXAMPLE1.read_text().replace("name: example1", "name: " + "n" * 240)
    code, _, err = invoke("solve", write_game(text), "-r", "3")
    assert code == 2 and err.startswith("--output: results/nnn") and "too long" in err, err


# --------------------------------------------------------------------------- 2. a closed stdout
def _with_stdout_closed(*args: str) -> tuple[int, bytes]:
    """Run ``mftg ARGS`` with its stdout a pipe whose reader has gone (``| head`` after its
    line): its first write fails with EPIPE."""
    p = subprocess.Popen([*MFTG, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         cwd=Path(__file__).resolve().parents[1])  # fmt: skip
    assert p.stdout is not None and p.stderr is not None
    p.stdout.close()
    err = p.stderr.read()
    return p.wait(timeout=120), err


@pytest.mark.slow
@pytest.mark.parametrize(
    "args",
    [
        ["validate", str(EXAMPLE1)],  # rich's console
        ["solve", "-h"],  # typer's help, printed while the options are parsed
        ["--version"],  # typer.echo in an eager callback
        ["inspect", "{result}", "--json"],
    ],
)
def test_a_closed_stdout_exits_141_quietly(args: list[str], ex1_result: Path) -> None:
    """``mftg ... | head``: 141 (128 + SIGPIPE, as a shell reports ``yes | head``), not 1 (an
    internal error), and nothing on stderr: no traceback, no "Exception ignored" at exit."""
    code, err = _with_stdout_closed(*(a.format(result=ex1_result) for a in args))
    assert code == 141, err
    assert err == b"", err


# --------------------------------------------------------------------------- 3. sweep options
def _sweep_rows(*args: object) -> tuple[int, list[dict[str, Any]], str]:
    code, out, err = invoke("sweep", *args, "--jobs", "1", "--json")
    rows = json.loads(out)["rows"] if code in (0, 2) and out.strip() else []
    return code, [r for r in rows if r["run"] == "current"], err


def test_sweep_takes_tolerance_so_a_discount_near_1_can_be_run(tmp_path: Path) -> None:
    """At gamma = 0.9999 the default tolerance 1e-9 is below what float64 can certify: the
    variant's message names --tolerance, which sweep now takes, and with it the variant runs.
    A file solved to 1e-5 is not current for a later sweep at the default 1e-9."""
    out = tmp_path / "s"
    code, rows, err = _sweep_rows(DISCOUNTED, "--set", "discount=0.9999", "-r", "2", "-o", out)
    assert code == 2 and rows[0]["status"] == "failed"
    assert "--tolerance" in rows[0]["message"] and "use at least" in rows[0]["message"]
    code, rows, err = _sweep_rows(DISCOUNTED, "--set", "discount=0.99", "-r", "2", "-o", out,
                                  "--tolerance", "1e-5", "--max-iterations", "100000")  # fmt: skip
    assert code == 0, err
    assert rows[0]["status"] == "ok"
    code, again, err = _sweep_rows(DISCOUNTED, "--set", "discount=0.99", "-r", "2", "-o", out,
                                   "--tolerance", "1e-4")  # fmt: skip
    assert code == 0 and again[0]["status"] == "skipped", err  # 1e-5 certifies 1e-4
    code, tighter, err = _sweep_rows(DISCOUNTED, "--set", "discount=0.99", "-r", "2", "-o", out)
    assert code == 0 and tighter[0]["status"] == "ok", err  # solved again to 1e-9
    code, near1, err = _sweep_rows(DISCOUNTED, "--set", "discount=0.9999", "-r", "2", "-o", out,
                                   "--tolerance", "1e-5")  # fmt: skip
    assert code == 0 and near1[0]["status"] == "ok", err
    assert near1[0]["lower_value"] > 100  # sum of 0.9999**t mu_t(x2): thousands


@pytest.mark.parametrize(
    ("args", "start"),
    [
        (["--tolerance", "1e-6"], "--tolerance: only for an infinite horizon"),
        (["--max-iterations", "5"], "--max-iterations: only for an infinite horizon"),
        (["--policies", "some"], "--policies: must be one of full, targets, none"),
    ],
)
def test_sweep_solve_options_are_checked_before_any_work(
    args: list[str], start: str, tmp_path: Path
) -> None:
    code, _, err = invoke("sweep", EXAMPLE1, "-r", "2", "-o", tmp_path / "o", *args)
    assert code == 2 and err.startswith(start), err
    assert not (tmp_path / "o").exists()


def test_sweep_bounds_tolerance_and_iterations_as_solve_does(tmp_path: Path) -> None:
    for args, start in ((["--tolerance", "0"], "--tolerance: must be a number > 0, not 0"),
                        (["--max-iterations", str(2**64)], "--max-iterations: 1844")):  # fmt: skip
        code, _, err = invoke("sweep", DISCOUNTED, "-r", "2", "-o", tmp_path / "o", *args)
        assert code == 2 and err.startswith(start), err
    assert not (tmp_path / "o").exists()


def test_sweep_policies_reach_every_results_file(tmp_path: Path) -> None:
    """``sweep --policies none`` (the memory refusal's advice names --policies): the files keep
    value tables only, and a later ``--policies full`` sweep solves them again."""
    from mftg_cli.runtime.results_file import describe

    out = tmp_path / "s"
    code, rows, err = _sweep_rows(EXAMPLE1, "-r", "2,3", "-o", out, "--policies", "none")
    assert code == 0, err
    assert [describe(Path(r["output"]))["policies"] for r in rows] == ["none", "none"]
    code, rows, err = _sweep_rows(EXAMPLE1, "-r", "2,3", "-o", out)
    assert code == 0 and [r["status"] for r in rows] == ["ok", "ok"], err
    assert [describe(Path(r["output"]))["policies"] for r in rows] == ["full", "full"]


# --------------------------------------------------------------------------- 4. sweep --zip
def _pairs(plan: va.SweepPlan) -> list[tuple[object, ...]]:
    return [(*v.values.values(), v.resolution) for v in plan.variants]


def test_zip_pairs_a_key_with_one_resolution_and_with_repeated_ones(tmp_path: Path) -> None:
    one = va.plan_sweep(EXAMPLE1, ["rho=0.3,0.5"], "4", zip_axes=True, output=tmp_path)
    assert _pairs(one) == [(0.3, 4), (0.5, 4)]
    rep = va.plan_sweep(EXAMPLE1, ["rho=0.3,0.5,0.6"], "4,4,6", zip_axes=True, output=tmp_path)
    assert _pairs(rep) == [(0.3, 4), (0.5, 4), (0.6, 6)]
    assert len({v.output for v in rep.variants}) == 3
    two = va.plan_sweep(EXAMPLE1, ["rho=0.3,0.3"], "4,6", zip_axes=True, output=tmp_path)
    assert _pairs(two) == [(0.3, 4), (0.3, 6)]
    # without --zip a repeated value is still refused (the product would repeat variants)
    with pytest.raises(va.UserError, match="repeated"):
        va.plan_sweep(EXAMPLE1, ["rho=0.3,0.5"], "4,4", output=tmp_path)


@pytest.mark.parametrize(
    ("sets", "res", "start"),
    [
        (["rho=0.3,0.3"], "4,4", "--zip: variant 2 (--set rho 0.3, --resolution 4) repeats "
                                 "variant 1"),
        (["rho=0.3,0.5,0.6"], "4,6", "--zip: every list needs the same length, or one value"),
    ],
)
def test_zip_refuses_repeated_variants_and_uneven_lists(
    sets: list[str], res: str, start: str, tmp_path: Path
) -> None:
    with pytest.raises(va.UserError) as e:
        va.plan_sweep(EXAMPLE1, sets, res, zip_axes=True, output=tmp_path)
    assert e.value.problems[0].startswith(start), e.value.problems


def test_zip_with_one_resolution_runs(tmp_path: Path) -> None:
    code, rows, err = _sweep_rows(EXAMPLE1, "--set", "rho=0.3,0.5", "-r", "2", "--zip",
                                  "-o", tmp_path / "z")  # fmt: skip
    assert code == 0, err
    assert [(r["values"]["rho"], r["resolution"]["blue"]) for r in rows] == [(0.3, 2), (0.5, 2)]


# --------------------------------------------------------------------------- 5. memory estimate
def test_two_kinds_default_solve_fits_in_1g() -> None:
    """The issue's case: two_kinds at its default resolution (40, 40 / 100) measured 0.41 GiB
    of peak resident memory (0.23 GiB above the process before the solve, 2 threads); the
    estimate was 1.40 GiB (blocks counted at 65,536 points, not block_bounds' 2,653), so
    ``--max-memory 1G`` refused it. On two threads the estimate is now 0.30 GiB (1.30x the
    measured 0.233 GiB) and a 1G limit admits it."""
    from mftg_cli.coordinator import solver
    from mftg_cli.runtime.jobs import resolve_team_resolutions

    game = load_game(TWO_KINDS)
    tb, tr = resolve_team_resolutions(game, None, None, None)
    assert (tb, tr) == ((40, 40), 100)
    need = solver.memory_estimate(game, tb, tr, threads=2)
    measured = 250_224_640  # bytes: peak RSS minus RSS before the solve (2 threads, this machine)
    assert measured <= need <= 1.31 * measured, need / measured
    solver.check_memory(game, tb, tr, 1024**3)  # no ResourceError


_TRACED = """
import json, sys, tracemalloc
from mftg_cli.game.compile import load_game
from mftg_cli.coordinator import solver as S
from mftg_cli.runtime.jobs import resolve_team_resolutions
game = load_game(sys.argv[1])
S.solve(game, *resolve_team_resolutions(game, "2", None, None))  # kernels loaded first
tb, tr = resolve_team_resolutions(game, sys.argv[2], None, None)
tracemalloc.start()
S.solve(game, tb, tr, engine=S.LocalEngine(1))
peak = tracemalloc.get_traced_memory()[1]
print(json.dumps({"peak": peak, "estimate": S.memory_estimate(game, tb, tr, threads=1),
                  "thread": S.THREAD_BYTES}))
"""


@pytest.mark.slow  # long-running (make test-slow, CI): keeps make test within its 3 minutes
@pytest.mark.parametrize(
    ("game", "resolution"),
    [(TWO_KINDS, "blue.fast=20,blue.slow=20,red=20"), (EXAMPLE1, "100")],
)
def test_memory_estimate_bounds_the_traced_arrays_closely(game: Path, resolution: str) -> None:
    """Every array the solve allocates (numpy's and numba's, both traced by tracemalloc) at its
    peak, one thread, a fresh process: the estimate without the thread's own memory (stack,
    malloc arena: not arrays) is at least that and at most twice it (the blocks' sets are
    counted at their largest, the whole grid; these small grids make them a large part). The
    old estimate was 4.7x (two_kinds) and 1.6x (Example 1) here."""
    r = subprocess.run([sys.executable, "-c", _TRACED, str(game), resolution], check=True,
                       capture_output=True, text=True)  # fmt: skip
    got = json.loads(r.stdout)
    arrays = got["estimate"] - got["thread"]
    assert got["peak"] <= arrays <= 2 * got["peak"], got


# --------------------------------------------------------------------------- 6. the pool's start
def test_pool_processes_wait_for_compilers_and_load_together(tmp_path: Path) -> None:
    """A pool process waits while a process compiles (the exclusive lock the sweep's own process
    holds while it loads every kernel), and several pass the wait at once (a shared hold):
    they used to load every kernel one after another under the exclusive lock."""
    from mftg_cli.runtime import sweep as sw
    from mftg_cli.runtime.warmup import lock_path

    passed: list[float] = []

    def wait() -> None:
        sw._wait_for_compilers()
        passed.append(time.monotonic())

    with open(lock_path(), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        threads = [threading.Thread(target=wait) for _ in range(2)]
        for t in threads:
            t.start()
        time.sleep(0.5)
        assert passed == []  # both wait for the compiler
        released = time.monotonic()
        fcntl.flock(lock, fcntl.LOCK_UN)
        for t in threads:
            t.join(10)
    assert len(passed) == 2 and min(passed) >= released
    with open(lock_path(), "a") as lock:  # a loader's shared hold does not block another
        fcntl.flock(lock, fcntl.LOCK_SH)
        try:
            sw._wait_for_compilers()
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


_INIT = """
import os
from mftg_cli.runtime import sweep, warmup
def boom():
    raise SystemExit("compile_all ran in a pool process")
warmup.compile_all = boom
sweep._init_worker(1, os.getppid())
print("ready")
"""


@pytest.mark.slow
def test_a_pool_process_does_not_load_every_kernel_itself() -> None:
    r = subprocess.run([sys.executable, "-c", _INIT], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ready", r.stderr


@pytest.mark.slow
def test_a_parallel_sweep_gives_the_in_process_numbers(tmp_path: Path) -> None:
    _, one, _ = _sweep_rows(EXAMPLE1, "-r", "2,3", "-o", tmp_path / "a")
    code, out, err = invoke("sweep", EXAMPLE1, "-r", "2,3", "-o", tmp_path / "b", "--jobs", "2",
                            "--json")  # fmt: skip
    assert code == 0, err
    two = [r for r in json.loads(out)["rows"] if r["run"] == "current"]
    assert [(r["lower_value"], r["upper_value"]) for r in two] == [
        (r["lower_value"], r["upper_value"]) for r in one
    ]


# --------------------------------------------------------------------------- 7. attained values
def _solve_json(game: Path, tmp_path: Path, *args: str) -> dict[str, Any]:
    code, out, err = invoke("solve", game, "-o", tmp_path / "r.h5", "--json", *args)
    assert code == 0, err
    data: dict[str, Any] = json.loads(out)
    return data


def test_solve_reports_what_its_trajectories_attain(tmp_path: Path) -> None:
    """Example 1 at R = 5: the grid's lower value 0.531902 is above what the max-min trajectory
    attains, mu_2(x2) = 0.529925 (its only reward, at t = T = 2): both are printed."""
    data = _solve_json(EXAMPLE1, tmp_path, "-r", "5")
    for kind in ("maxmin", "minmax"):
        last = data["trajectories"][kind][-1]
        assert data["attained"][kind] == pytest.approx(last["mu"][1], abs=1e-15)
    assert data["lower_value"] > data["attained"]["maxmin"] + 1e-3  # the case of the issue
    code, out, _ = invoke("solve", EXAMPLE1, "-r", "5", "-o", tmp_path / "t.h5")
    assert code == 0
    line = next(x for x in out.splitlines() if "attained by the trajectories" in x)
    assert f"max-min {data['attained']['maxmin']:.6f}" in line and "interpolat" in line


def test_a_stationary_trajectory_attains_its_rewards_then_the_table(tmp_path: Path) -> None:
    """example1_discounted: r = mu(x2), gamma = 0.9; K = 4 steps: sum_t<4 0.9^t mu_t(x2) plus
    0.9^4 times the one-step value where the trajectory stops."""
    data = _solve_json(DISCOUNTED, tmp_path, "-r", "4", "--steps", "4")
    for kind in ("maxmin", "minmax"):
        steps = data["trajectories"][kind]
        want = sum(0.9 ** s["t"] * s["mu"][1] for s in steps[:-1])
        want += 0.9 ** steps[-1]["t"] * steps[-1]["value"]
        assert data["attained"][kind] == pytest.approx(want, rel=1e-14)


# --------------------------------------------------------------------------- 8. block labels
@pytest.mark.slow
def test_block_mean_fields_are_printed_with_their_sub_populations(tmp_path: Path) -> None:
    result = tmp_path / "tk.h5"
    code, out, err = invoke("solve", TWO_KINDS, "-r", "2", "-o", result)
    assert code == 0, err
    assert "at mu0 = {fast: [0.9600, 0.0400], slow: [0.9600, 0.0400]}, nu0 = [0.0400, " in out
    assert "  t=0: mu = {fast: [0.9600, 0.0400], slow: [0.9600, 0.0400]}  nu = [" in out
    code, out, err = invoke("evaluate", result, "--n", "20", "--episodes", "4")
    assert code == 0, err
    assert "fast: f1=1 (4), f2=0 (0); slow: s1=1 (8), s2=0 (0)" in out, out
    code, out, err = invoke("finite", result, "--n", "4")
    assert code == 0, err
    assert "blue [fast: 1, 0; slow: 1, 0], red [0, 2]" in out, out
    code, out, err = invoke("plot", result, "trajectory", "-o", tmp_path / "t.png")
    assert code == 0, err
    assert "mu {fast: [0.96, 0.04], slow: [0.96, 0.04]}, nu [0.04, 0.96]" in out, out


def test_a_team_of_one_population_is_printed_as_before(ex1_result: Path) -> None:
    code, out, err = invoke("finite", ex1_result, "--n", "4")
    assert code == 0, err
    assert "initial counts" in out and "blue [2, 0], red [0, 2]" in out, out
