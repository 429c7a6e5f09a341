"""Issue 6, reliability across every command: invalid input is exit 2 with one line per problem
naming the place and no traceback; outputs are atomic (Ctrl-C and kill leave nothing partial);
runs are reproducible bit for bit.

Most refusals run through typer's CliRunner on ``mftg_cli.cli`` (the group maps errors to
exit codes there too); a few run the installed console script in a subprocess, and so do the
interrupt tests (real signals to a real solve).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from mftg_cli import __version__
from mftg_cli.cli import app
from mftg_cli.coordinator.solver import memory_estimate, solve
from mftg_cli.errors import ResourceError, UserError
from mftg_cli.finite import best_response, rollouts
from mftg_cli.game.compile import load_game
from mftg_cli.runtime import interrupts
from mftg_cli.runtime.outputs import atomic_path
from mftg_cli.runtime.results_file import describe, read_solution, write_solution
from tests.conftest import BASE_GAME

ROOT = Path(__file__).resolve().parent.parent
GAMES = ROOT / "games"
SLOW_SOLVE = ROOT / "bench" / "games" / "three_state_independent.yaml"  # ~9 s at its default R
runner = CliRunner()


def run(*args: object) -> tuple[int, str, str]:
    r = runner.invoke(app, [str(a) for a in args])
    return r.exit_code, r.stdout, r.stderr


def refused(*args: object, lines: int = 1) -> list[str]:
    """Run, check exit 2, no traceback and ``lines`` lines on stderr; return them."""
    code, out, err = run(*args)
    got = err.strip().splitlines()
    assert code == 2, (code, out, err)
    assert "Traceback" not in out + err
    assert len(got) == lines, err
    return got


def console_script() -> list[str]:
    """The installed ``mftg`` beside this interpreter, else ``python -m mftg_cli.cli``."""
    exe = Path(sys.executable).parent / "mftg"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "mftg_cli.cli"]


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Example 1 solved at R = 8 (fast), as a results file."""
    game = load_game(GAMES / "example1.yaml")
    path = tmp_path_factory.mktemp("rel") / "ex1.h5"
    write_solution(solve(game, 8, 8), game, path, options={"resolution_blue": 8})
    return path


def _variant(src: Path, dst: Path, edit: Callable[[h5py.File], object]) -> Path:
    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        edit(f)
    return dst


def _replace(f: h5py.File, name: str, data: object) -> None:
    del f[name]
    f.create_dataset(name, data=data)


@pytest.fixture(scope="module")
def damaged(results: Path) -> dict[str, tuple[Path, str]]:
    """Damaged results files: ``name -> (path, expected fragment of the one-line message)``."""
    d = results.parent
    raw = results.read_bytes()
    (d / "half.h5").write_bytes(raw[: len(raw) // 2])
    (d / "head.h5").write_bytes(raw[:2048])
    (d / "text.h5").write_text("not hdf5\n")
    (d / "sig.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 200)
    (d / "folder.h5").mkdir(exist_ok=True)
    game2 = (GAMES / "example2.yaml").read_text()
    out = {
        "missing": (d / "missing.h5", "no such results file"),
        "folder": (d / "folder.h5", "is a directory"),
        "text": (d / "text.h5", "not an HDF5 file"),
        "signature only": (d / "sig.h5", "cannot be read as HDF5"),
        "truncated half": (d / "half.h5", "truncated"),
        "truncated head": (d / "head.h5", "truncated"),
        "format": (
            _variant(results, d / "fmt.h5", lambda f: f.attrs.__setitem__("format", "other")),
            "format is 'other', not 'mftg-solution'",
        ),
        "format_version": (
            _variant(results, d / "ver.h5", lambda f: f.attrs.__setitem__("format_version", 2)),
            "format_version 2 is not supported",
        ),
        "no dataset": (
            _variant(results, d / "nods.h5", lambda f: f.__delitem__("values/lower")),
            "dataset /values/lower is missing",
        ),
        "no policy": (
            _variant(results, d / "nopol.h5", lambda f: f.__delitem__("policies/red_minmax")),
            "/policies/red_minmax/",
        ),
        "shape": (
            _variant(results, d / "shape.h5", lambda f: _replace(f, "values/upper", [1.0, 2.0])),
            "/values/upper has shape",
        ),
        "strings": (
            _variant(results, d / "str.h5", lambda f: _replace(f, "values/upper", "abc")),
            "/values/upper",
        ),
        "no game": (
            _variant(results, d / "nogame.h5", lambda f: f.attrs.__delitem__("game_yaml")),
            "attribute 'game_yaml' is missing",
        ),
        "hash": (
            _variant(results, d / "hash.h5", lambda f: f.attrs.__setitem__("game_yaml", game2)),
            "does not match its game_sha256",
        ),
        "resolution": (
            _variant(results, d / "res.h5", lambda f: f.attrs.__setitem__("resolution_blue", "8")),
            "attribute 'resolution_blue' is '8', not a positive integer",
        ),
    }
    return out


# --------------------------------------------------------------------------- game files
FORMAT_RULES = [
    # (old, new, expected fragment) on tests.conftest.BASE_GAME; the rules of docs/game-format.md
    # that tests/test_schema.py does not already cover through the command line
    ("name: base", "name: base\ncolour: red", "colour: unknown key (allowed here: format, name"),
    ("name: base\n", "", "name: required key is missing"),
    ('reward:\n  default: 0\n  2: "mu[x2]"\n', "", "reward: required key is missing"),
    ("  actions: [v1]", "  actions: [v1, v1]", "red.actions[1]: 'v1' is listed twice"),
    ('  2: "mu[x2]"', '  2: "mu[x2]"\n  "2": 1', "reward.2: time step 2 is given twice"),
    ("{x1: 0.5, x2: 0.5}", "{x1: .nan, x2: 1}", "blue.initial.x1: is not a finite number"),
    ("  default: 0", "  default: " + "9" * 400, "reward.default: the number is too large"),
    ("rho: 0.5", "rho: " + "9" * 5000, "YAML error: a number with 5000 digits"),
    ("name: base", "name: b\x01ase", "YAML error: character U+0001 is not allowed"),
    ("name: base", "name: base\nz: " + "[" * 700 + "]" * 700, "nested too deeply"),
    ('"rho*mu[x1] - (1-rho)*nu[y1]"', '"later + 1"\n  later: "1"', "'later' is defined later"),
    ("u2: {x2: 1}", "u9: {x2: 1}", "blue.kernel.x1.u9: 'u9' is not a blue action"),
    (
        '  2: "mu[x2]"',
        "  2: \"__import__('os').system('x')\"",
        "attribute access (.name) is not allowed",
    ),
    ('  2: "mu[x2]"', '  2: "().__class__"', "reward.2: expression"),
]


@pytest.mark.parametrize(
    ("old", "new", "expected"), FORMAT_RULES, ids=[r[2][:40] for r in FORMAT_RULES]
)
def test_game_file_problems_exit_2_naming_the_place(
    write_game: Callable[..., Path], old: str, new: str, expected: str
) -> None:
    assert BASE_GAME.count(old) == 1
    path = write_game(BASE_GAME.replace(old, new))
    for command in ("validate", "solve"):
        lines = refused(command, path)
        assert lines[0].startswith(f"{path}:") and expected in lines[0], lines


def test_yaml_alias_bomb_is_refused_quickly(write_game: Callable[..., Path]) -> None:
    names = "abcdefghij"
    bomb = f"{names[0]}: &{names[0]} [1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"{n}: &{n} [" + ", ".join([f"*{p}"] * 9) + "]\n" for p, n in itertools.pairwise(names)
    )  # 9**10 values once expanded
    path = write_game(BASE_GAME.replace("name: base\n", "name: base\n" + bomb))
    start = time.perf_counter()
    lines = refused("validate", path)
    assert time.perf_counter() - start < 5
    assert "values once aliases (*name) are expanded" in lines[0]


def test_unreadable_game_files(tmp_path: Path) -> None:
    (tmp_path / "bin.yaml").write_bytes(b"name: x\n\xff\xfe\n")
    assert "bin.yaml:2: not UTF-8 text" in refused("validate", tmp_path / "bin.yaml")[0]
    (tmp_path / "dir.yaml").mkdir()
    assert "is a directory, not a game file" in refused("solve", tmp_path / "dir.yaml")[0]


def test_too_many_pure_policies_validate_counts_and_solve_refuses(
    write_game: Callable[..., Path],
) -> None:
    states = [f"y{i}" for i in range(30)]
    kernel = "".join(f"    {s}: {{v1: {{y0: 1}}, v2: {{y0: 1}}, v3: {{y0: 1}}}}\n" for s in states)
    text = BASE_GAME.replace("nu[y1]", "nu[y0]")
    start, end = text.index("red:"), text.index("reward:")
    red = f"red:\n  states: [{', '.join(states)}]\n  actions: [v1, v2, v3]\n  kernel:\n{kernel}"
    path = write_game(text[:start] + red + text[end:])
    code, out, _ = run("validate", path)
    assert code == 0 and f"{3**30:,} pure local policies" in out
    line = refused("solve", path, "-r", "1", "-o", path.with_suffix(".h5"))[0]
    assert "of memory, over the limit of" in line and f"{3**30:,} pure local policies" in line


# --------------------------------------------------------------------------- options
@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["-r", "0"], "--resolution/-r: invalid value"),
        (["-r", "-2"], "--resolution/-r: invalid value"),
        (["-r", "abc"], "--resolution/-r: invalid value"),
        (["--red-resolution", "0"], "--red-resolution: invalid value"),
        (["--max-memory", "inf"], "--max-memory: not a size: 'inf'"),
        (["--max-memory", "nan"], "--max-memory: not a size: 'nan'"),
        (["--max-memory", "-1G"], "--max-memory: must be positive"),
        (["--max-memory", "1k"], "over the limit of 1.0 KiB"),
        (["--bogus"], "No such option: --bogus"),
    ],
)
def test_solve_option_refusals(args: list[str], expected: str, tmp_path: Path) -> None:
    line = refused("solve", GAMES / "example2.yaml", "-o", tmp_path / "x.h5", *args)[0]
    assert expected in line
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.parametrize(
    ("output", "expected"),
    [
        ("missing/out.h5", "--output: folder {d}/missing does not exist"),
        ("file.txt/out.h5", "--output: {d}/file.txt is not a folder"),
        ("adir", "--output: {d}/adir is a directory"),
    ],
)
def test_solve_output_that_cannot_be_written(tmp_path: Path, output: str, expected: str) -> None:
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "adir").mkdir()
    line = refused("solve", GAMES / "example2.yaml", "-r", "4", "-o", tmp_path / output)[0]
    assert line.startswith(expected.format(d=tmp_path)), line


def test_solve_default_folder_blocked_by_a_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results").write_text("not a folder")
    line = refused("solve", GAMES / "two_node.yaml", "-r", "3")[0]
    assert line == "--output: cannot create the default folder results (a file is in the way); " \
        "give -o PATH"  # fmt: skip


def test_solve_refuses_a_huge_grid_quickly_with_estimate_and_limit() -> None:
    start = time.perf_counter()
    line = refused("solve", SLOW_SOLVE, "-r", "100000")[0]
    assert time.perf_counter() - start < 5  # no grid is built to estimate
    assert "needs about" in line and "TiB of memory, over the limit of" in line


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--n", "0"], "--n: must be a positive number of agents, not 0"),
        (["--n", "-5"], "--n: must be a positive number of agents"),
        (["--n1", "0", "--n2", "4"], "--n1: must be at least 1"),
        (["--n", "10", "--episodes", "0"], "--episodes: must be at least 2, not 0"),
        (["--n", "10", "--episodes", "-3"], "--episodes: must be at least 2"),
        (["--n", "10", "--seed", "-1"], "--seed: must be a non-negative integer, not -1"),
        (["--n", "10", "--max-states", "0"], "--max-states: must be positive"),
        (["--n", "10", "--blue", "minmax"], "--blue: unknown strategy 'minmax'"),
        (["--n", "10", "--red", "best"], "--red: unknown strategy 'best'"),
        (["--n", "10", "--blue", "uniform:x"], "--blue: uniform takes no argument"),
        (["--n", "10", "--mu0", "x1=0.3,x2=0.3"], "--mu0: probabilities sum to 0.6, not 1"),
        (["--n", "10", "--mu0", "x1=abc,x2=1"], "--mu0: x1='abc' is not a number"),
        (["--n", "10", "--mu0", "x1=nan,x2=1"], "--mu0: x1=nan must be a number >= 0"),
        (["--n", "10", "--mu0", "x1=1,x1=0"], "--mu0: x1 given twice"),
        (["--n", "10", "--mu0", "x1"], "--mu0: 'x1': expected STATE=P"),
        (["--n", "10", "--nu0", "x1=1"], "--nu0: 'x1' is not a red state"),
        (["--n", "10", "--mu0", ","], "--mu0: expected STATE=P"),
        (["--n", "10" + "0" * 19], "--n: 1" + "0" * 20 + " agents is too many"),
        (["--n", "100000", "--exact"], "above --max-states 20,000"),
        (["--n", "40", "--exact", "--max-memory", "64k"], "of memory, over the limit of 64.0 KiB"),
        (["--n", "10", "--max-memory", "lots"], "--max-memory: not a size"),
        (["--n", "100000", "--red", "best-response"], "best response (red, N1=60000, N2=40000)"),
        (["--n", "abc"], "--n: invalid value"),
    ],
)
def test_evaluate_option_refusals(results: Path, args: list[str], expected: str) -> None:
    assert expected in refused("evaluate", results, "--episodes", "50", *args)[0]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--n", "8,x"], "--n: 'x' is not a whole number"),
        (["--n", "0"], "--n: '0' is below 1"),
        (["--n", "1"], "--n 1: gives N1=1, N2=0"),
        (["--episodes", "1"], "--episodes: must be at least 2"),
        (["--seed", "-4"], "--seed: must be a non-negative integer"),
        (["--side", "green"], "--side: must be blue, red or both"),
        (["--exact-up-to", "-1"], "--exact-up-to: must be >= 0"),
        (["--max-memory", "x"], "--max-memory: not a size"),
    ],
)
def test_gap_option_refusals(results: Path, args: list[str], expected: str) -> None:
    assert expected in refused("gap", results, *args)[0]


def test_gap_outputs_that_cannot_be_written(results: Path, tmp_path: Path) -> None:
    (tmp_path / "f.txt").write_text("x")
    assert "is not a folder" in refused("gap", results, "--csv", tmp_path / "f.txt" / "g.csv")[0]
    assert "is a directory" in refused("gap", results, "--plot", tmp_path)[0]


def test_outputs_never_overwrite_the_inputs(results: Path, tmp_path: Path) -> None:
    game = tmp_path / "g.yaml"
    shutil.copy(GAMES / "two_node.yaml", game)
    before = results.read_bytes()
    assert "is the game file itself" in refused("solve", game, "-r", "3", "-o", game)[0]
    assert "is the results file itself" in refused("gap", results, "--csv", results)[0]
    assert "is the results file itself" in refused("gap", results, "--plot", results)[0]
    assert "is also the --csv output" in refused("gap", results, "--csv", game, "--plot", game)[0]
    assert (
        results.read_bytes() == before and game.read_text() == (GAMES / "two_node.yaml").read_text()
    )


def test_gap_max_memory_makes_values_monte_carlo_and_skips_the_best_response(
    results: Path,
) -> None:
    code, out, err = run("gap", results, "--n", "8", "--episodes", "100", "--max-memory", "4k",
                         "--json")  # fmt: skip
    assert code == 0, err
    row = json.loads(out)["rows"][0]
    assert row["exact"] == {"minmax": False, "response": False}
    skipped = row["skipped"]["best-response"]
    assert "of memory" in skipped and "over the limit of 4.0 KiB (--max-memory)" in skipped


def test_usage_errors_are_one_line() -> None:
    assert "Missing argument 'result'" in refused("evaluate")[0]
    assert "No such command 'nosuch'" in refused("nosuch")[0]
    assert "Option '--n2' requires an argument" in refused("evaluate", "x.h5", "--n2")[0]


# --------------------------------------------------------------------------- results files
@pytest.mark.parametrize("command", ["evaluate", "gap", "inspect"])
def test_damaged_results_files_exit_2_naming_the_file(
    damaged: dict[str, tuple[Path, str]], command: str
) -> None:
    extra = {"evaluate": ["--n", "10", "--episodes", "10"], "gap": ["--n", "8"], "inspect": []}
    for name, (path, expected) in damaged.items():
        code, out, err = run(command, path, *extra[command])
        lines = err.strip().splitlines()
        assert code == 2, (name, out, err)
        assert "Traceback" not in out + err and lines, name
        assert all(line.startswith(str(path)) for line in lines), (name, err)
        assert any(expected in line for line in lines), (name, err)


def test_describe_lists_every_problem(results: Path, tmp_path: Path) -> None:
    def edit(f: h5py.File) -> None:
        del f["values/lower"], f["grid/red"]
        f.attrs["game_sha256"] = "0" * 64

    path = _variant(results, tmp_path / "many.h5", edit)
    with pytest.raises(UserError) as info:
        describe(path)
    assert len(info.value.problems) == 3, info.value.problems


def test_read_solution_of_an_invalid_embedded_game(results: Path, tmp_path: Path) -> None:
    def edit(f: h5py.File) -> None:  # a consistent hash: the text itself is what is wrong
        f.attrs["game_yaml"] = "name: [\n"
        f.attrs["game_sha256"] = hashlib.sha256(b"name: [\n").hexdigest()

    path = _variant(results, tmp_path / "bad-game.h5", edit)
    line = refused("evaluate", path, "--n", "10")[0]
    assert line.startswith(f"{path}:game_yaml:") and "YAML syntax error" in line


# --------------------------------------------------------------------------- console script
@pytest.mark.slow
def test_refusals_through_the_console_script(results: Path, tmp_path: Path) -> None:
    """The real entry point: exit 2, no traceback, one line per problem (run in parallel)."""
    bad_game = tmp_path / "bad.yaml"
    bad_game.write_text(BASE_GAME.replace("rho: 0.5", "rho: 2").replace("horizon: 2", "horizon: 0"))
    cases = [
        (["validate", str(bad_game)], 2, f"{bad_game}:2: horizon:"),
        (["solve", str(GAMES / "example2.yaml"), "-r", "0"], 1, "--resolution/-r: invalid"),
        (["evaluate", str(results), "--n", "10", "--blue", "nope"], 1, "--blue: unknown strategy"),
        (["inspect", str(results), "--game", str(GAMES / "example2.yaml")], 1,
         "differs from the game embedded in"),
    ]  # fmt: skip
    procs = [
        subprocess.Popen(
            [*console_script(), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp_path,
        )
        for args, _, _ in cases
    ]
    for p, (args, n_lines, expected) in zip(procs, cases, strict=True):
        out, err = p.communicate(timeout=120)
        lines = err.strip().splitlines()
        assert p.returncode == 2, (args, out, err)
        assert "Traceback" not in out + err, (args, err)
        assert len(lines) == n_lines and expected in lines[0], (args, err)


# --------------------------------------------------------------------------- atomic outputs
def _files(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


def test_atomic_path_keeps_the_old_file_on_any_failure(tmp_path: Path) -> None:
    target = tmp_path / "out.h5"
    target.write_bytes(b"old")
    for exc in (RuntimeError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)), atomic_path(target) as tmp:
            tmp.write_bytes(b"partial")
            raise exc
        assert target.read_bytes() == b"old" and _files(tmp_path) == ["out.h5"]
    with pytest.raises(UserError, match=r"out.h5: cannot write: .*disk full"):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"partial")
            raise OSError(28, "disk full")
    assert target.read_bytes() == b"old" and _files(tmp_path) == ["out.h5"]
    with atomic_path(target) as tmp:
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new" and _files(tmp_path) == ["out.h5"]


def test_a_swallowed_interrupt_still_prevents_the_rename(tmp_path: Path) -> None:
    target = tmp_path / "out.h5"
    target.write_bytes(b"old")
    interrupts._pending.append(signal.SIGINT)  # as the installed handler records it
    try:
        with pytest.raises(KeyboardInterrupt), atomic_path(target) as tmp:
            tmp.write_bytes(b"complete but interrupted")
    finally:
        interrupts.reset()
    assert target.read_bytes() == b"old" and _files(tmp_path) == ["out.h5"]


def test_stale_temporaries_of_dead_writers_are_removed(tmp_path: Path) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".out.h5.tmp-{dead.pid}"
    live = tmp_path / f".out.h5.tmp-{os.getppid()}"
    other = tmp_path / f".other.h5.tmp-{dead.pid}"
    for p in (stale, live, other):
        p.write_bytes(b"partial")
    with atomic_path(tmp_path / "out.h5") as tmp:
        tmp.write_bytes(b"new")
    assert not stale.exists() and live.exists() and other.exists()


def test_write_solution_interrupted_midway_leaves_the_old_file(
    results: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    sol, game = read_solution(results)
    target = tmp_path / "r.h5"
    shutil.copy(results, target)
    before = target.read_bytes()
    calls = {"n": 0}
    real = h5py.Group.create_dataset

    def interrupt_third(self: h5py.Group, *args: object, **kwargs: object) -> object:
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(h5py.Group, "create_dataset", interrupt_third)
    with pytest.raises(KeyboardInterrupt):
        write_solution(sol, game, target)
    assert target.read_bytes() == before and _files(tmp_path) == ["r.h5"]


class _Solve:
    """``mftg solve SLOW_SOLVE -o out`` in a subprocess, with its stderr read by a thread."""

    def __init__(self, out: Path) -> None:
        self.proc = subprocess.Popen(
            [*console_script(), "solve", str(SLOW_SOLVE), "-o", str(out)],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=out.parent,
            env={**os.environ, "PYTHONFAULTHANDLER": "1"},  # a crash would show where
        )  # fmt: skip
        self.lines: queue.Queue[str] = queue.Queue()
        assert self.proc.stderr is not None
        self.reader = threading.Thread(target=self._read, args=(self.proc.stderr,), daemon=True)
        self.reader.start()
        self.err: list[str] = []

    def _read(self, stream: object) -> None:
        for line in stream:  # type: ignore[attr-defined]
            self.lines.put(line)

    def wait_started(self, timeout: float = 120.0) -> None:
        """Until the solve has printed its plan (the grid line): it is solving now."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                assert self.proc.poll() is None, "solve ended before it started"
                continue
            self.err.append(line)
            if line.startswith("grid:"):
                return
        raise AssertionError("solve did not start")

    def finish(self) -> tuple[int, str]:
        self.proc.wait(timeout=120)
        self.reader.join(timeout=10)
        while not self.lines.empty():
            self.err.append(self.lines.get())
        return self.proc.returncode, "".join(self.err)


@pytest.fixture
def old_output(tmp_path: Path) -> Iterator[Callable[[str], Path]]:
    def make(name: str) -> Path:
        p = tmp_path / name
        p.write_bytes(b"previous results, byte for byte\n" * 1000)
        return p

    yield make


@pytest.mark.slow
def test_interrupted_and_killed_solves_leave_no_partial_output(
    tmp_path: Path, old_output: Callable[[str], Path]
) -> None:
    """SIGINT -> 130 and 'interrupted', SIGTERM -> 143, SIGKILL -> dead; the output path is
    absent, or unchanged byte for byte when it existed. Four solves run side by side."""
    fresh = tmp_path / "fresh.h5"
    kept = {name: old_output(f"{name}.h5") for name in ("int", "term", "kill")}
    before = {name: p.read_bytes() for name, p in kept.items()}
    plan = [
        (_Solve(fresh), signal.SIGINT),
        (_Solve(kept["int"]), signal.SIGINT),
        (_Solve(kept["term"]), signal.SIGTERM),
        (_Solve(kept["kill"]), signal.SIGKILL),
    ]
    for solve_, _ in plan:
        solve_.wait_started()
    time.sleep(1.0)
    for solve_, sig in plan:
        solve_.proc.send_signal(sig)
    results = [s.finish() for s, _ in plan]
    (rc_fresh, err_fresh), (rc_int, err_int), (rc_term, err_term), (rc_kill, _) = results
    assert rc_fresh == 130 and rc_int == 130, (err_fresh, err_int)
    assert err_fresh.strip().splitlines()[-1] == "interrupted"
    assert rc_term == 143 and err_term.strip().splitlines()[-1] == "terminated"
    assert rc_kill == -signal.SIGKILL
    for err in (err_fresh, err_int, err_term):
        assert "Traceback" not in err and "Exception ignored" not in err, err
    assert not fresh.exists()
    for name, p in kept.items():
        assert p.read_bytes() == before[name], name
    leftovers = [n for n in _files(tmp_path) if ".tmp-" in n]
    assert all(n.startswith(".kill.h5.tmp-") for n in leftovers), leftovers  # only SIGKILL's
    with atomic_path(kept["kill"]) as tmp:  # the next write clears a killed writer's leftover
        tmp.write_bytes(b"new")
    assert not [n for n in _files(tmp_path) if ".tmp-" in n]


# --------------------------------------------------------------------------- reproducibility
def _tables(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with h5py.File(path) as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()])
                     if isinstance(obj, h5py.Dataset) else None)  # fmt: skip
    return out


def test_solve_twice_writes_identical_tables(tmp_path: Path) -> None:
    paths = [tmp_path / "a.h5", tmp_path / "b.h5"]
    for p in paths:
        code, _, err = run("solve", GAMES / "pairwise.yaml", "-r", "6", "-o", p, "-q")
        assert code == 0, err
    a, b = (_tables(p) for p in paths)
    assert sorted(a) == sorted(b) and len(a) == 12
    for name in a:
        assert a[name].dtype == b[name].dtype and np.array_equal(a[name], b[name]), name


@pytest.mark.parametrize("name", ["example1", "pairwise"])
def test_solve_does_not_depend_on_the_block_size(name: str) -> None:
    game = load_game(GAMES / f"{name}.yaml")
    a, b = solve(game, 7, 6), solve(game, 7, 6, block=101 if name == "pairwise" else 11)
    assert np.array_equal(a.lower, b.lower) and np.array_equal(a.upper, b.upper)
    for k in a.policies:
        assert np.array_equal(a.policies[k].target, b.policies[k].target), k
        assert np.array_equal(a.policies[k].local, b.policies[k].local), k


def _numbers(data: dict[str, object]) -> dict[str, object]:
    return {k: v for k, v in data.items() if k not in ("seconds",)}


def test_evaluate_same_seed_same_numbers_whatever_the_batch(
    results: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    episodes = 3 * rollouts.BLOCK + 17  # three full blocks and a partial one
    args = ["evaluate", results, "--n", "50", "--episodes", episodes, "--seed", "7", "--json"]
    got = []
    for batch in (1, 3, rollouts.BATCH_BLOCKS):
        monkeypatch.setattr(rollouts, "BATCH_BLOCKS", batch)
        code, out, err = run(*args)
        assert code == 0, err
        got.append(_numbers(json.loads(out)))
    assert got[0] == got[1] == got[2]
    code, out, _ = run(*args[:-2], "8", "--json")
    assert json.loads(out)["mean"] != got[0]["mean"]  # the seed matters


def test_exact_and_best_response_do_not_depend_on_their_chunks(
    results: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    sol, game = read_solution(results)
    got = []
    for chunk, block in ((2048, 4_000_000), (50, 300), (31, 50)):
        monkeypatch.setattr(rollouts, "_EXACT_CHUNK", chunk)
        monkeypatch.setattr(best_response, "_BLOCK", block)
        exact = rollouts.evaluate(game, sol, 24, 16, exact=True).mean
        br = rollouts.evaluate(game, sol, 12, 8, "maxmin", "best-response", exact=True).mean
        got.append((exact, br))
    assert got[0] == got[1] == got[2]


def test_gap_same_seed_same_numbers_whatever_the_batch(
    results: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    args = ["gap", results, "--n", "8,40", "--exact-up-to", "0", "--episodes", "5000",
            "--seed", "3", "--json"]  # fmt: skip
    got = []
    for batch in (1, 2):
        monkeypatch.setattr(rollouts, "BATCH_BLOCKS", batch)
        code, out, err = run(*args)
        assert code == 0, err
        data = json.loads(out)
        got.append([(r["values"], r["stderrs"]) for r in data["rows"]])
        assert not any(any(r["exact"].values()) for r in data["rows"])  # Monte Carlo indeed
    assert got[0] == got[1]


def test_results_file_records_provenance(tmp_path: Path) -> None:
    out = tmp_path / "e2.h5"
    code, _, err = run("solve", GAMES / "example2.yaml", "-r", "10", "-o", out, "-q")
    assert code == 0, err
    info = describe(out)
    text = (GAMES / "example2.yaml").read_text()
    assert info["mftg_version"] == __version__ and info["game_yaml"] == text
    assert info["game_sha256"] == hashlib.sha256(text.encode()).hexdigest()
    engine = {"kind": "local", "threads": os.cpu_count() or 1}
    assert info["options"] == {"game_path": str(GAMES / "example2.yaml"), "resolution_blue": 10,
                               "resolution_red": 10, "policies": "full",
                               "engine": engine}  # fmt: skip
    timings = info["timings"]
    assert isinstance(timings, dict) and {"solve", "summary"} <= set(timings)
    assert isinstance(info["solve_seconds"], float) and str(info["created"]).startswith("20")


# --------------------------------------------------------------------------- estimates
def test_memory_estimates_are_cheap_and_refusals_name_the_limit() -> None:
    game = load_game(SLOW_SOLVE)
    start = time.perf_counter()
    assert memory_estimate(game, 10**6, 10**6) > 2**60
    assert time.perf_counter() - start < 1
    with pytest.raises(ResourceError, match=r"over the limit of 1\.0 MiB"):
        rollouts.check_exact_size(game, 10, 10, 10**9, max_memory=2**20)
    ex1 = load_game(GAMES / "example1.yaml")
    with pytest.raises(ResourceError, match=r"needs about .* over the limit of 1\.0 KiB"):
        best_response.best_response(ex1, _Uniform(ex1), "red", 6, 4, max_memory=1024)


class _Uniform:
    def __init__(self, game: object) -> None:
        self.team = game.blue  # type: ignore[attr-defined]

    def batch(self, t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.team.uniform_local(), (mu.shape[0], *self.team.available.shape))
