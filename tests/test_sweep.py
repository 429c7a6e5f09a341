"""``mftg sweep``: option parsing, value substitution, and variants equal to single solves.

References: a variant must be exactly what ``mftg solve`` gives on the game file edited by hand
(here: by a plain line replacement), so tables are compared bit for bit; Example 1's values at
rho = 0.4, 0.6, 0.8 come from the issue (R = 100, four decimals) and the paper's Example 1
(rho = 0.6, lower 0.5298 / upper 0.5384 at 500 bins).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from mftg_cli.errors import UserError
from mftg_cli.game.yamlload import load_source
from mftg_cli.plots.sweep import fitted_order
from mftg_cli.runtime import sweep as sw
from mftg_cli.runtime import variants as va
from tests.conftest import BASE_GAME, GAMES_DIR, invoke

EXAMPLE1 = GAMES_DIR / "example1.yaml"

#: BASE_GAME with a kernel parameter: Blue's u1 row at x1 is (k, 1 - k), a probability row only
#: for 0 <= k <= 1; flow style, a comment and a quoted define, to exercise the substitution.
PARAM_GAME = BASE_GAME.replace(
    'define:\n  adv: "rho*mu[x1] - (1-rho)*nu[y1]"',
    'define:\n  k: "0.25"   # stay probability\n  adv: "rho*mu[x1] - (1-rho)*nu[y1]"',
).replace("u2: {x2: 1}", 'u2: {x1: "k", x2: "1 - k"}')


def sweep(*args: object) -> tuple[int, str, str]:
    return invoke("sweep", *args)


def sweep_json(*args: object) -> list[dict[str, Any]]:
    """``mftg sweep ... --json`` (in-process unless ``--jobs`` is given), which must succeed."""
    if "--jobs" not in args and "-j" not in args and "--scheduler" not in args:
        args = (*args, "--jobs", "1")
    code, out, err = sweep(*args, "--json")
    assert code == 0, err
    rows: list[dict[str, Any]] = json.loads(out)["rows"]
    return [r for r in rows if r["run"] == "current"]  # earlier runs' rows follow (issue 19)


def tables(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with h5py.File(path) as f:
        f.visititems(lambda n, o: out.update({n: o[()]}) if isinstance(o, h5py.Dataset) else None)
    return out


def attrs(path: Path) -> dict[str, Any]:
    with h5py.File(path) as f:
        a = {k: v for k, v in f.attrs.items() if k not in ("created", "timings", "solve_seconds")}
    opts = json.loads(a.pop("options"))
    opts.pop("game_path")
    a["options"] = opts
    return a


def assert_same_results(a: Path, b: Path) -> None:
    """Every table bit for bit, every attribute but times and the game's path."""
    ta, tb = tables(a), tables(b)
    assert ta.keys() == tb.keys()
    for name in ta:
        assert ta[name].tobytes() == tb[name].tobytes(), name
    assert attrs(a) == attrs(b)


# --- parsing ----------------------------------------------------------------------------------


def test_values_lists_and_ranges() -> None:
    assert va.parse_values("0.2,0.4, 0.6", "x") == [0.2, 0.4, 0.6]
    assert va.parse_values("3", "x") == [3] and isinstance(va.parse_values("3", "x")[0], int)
    assert va.parse_values("1:4:4", "x") == [1, 2, 3, 4]
    assert all(isinstance(v, int) for v in va.parse_values("0:10:6", "x"))
    # a float range: evenly spaced, rounded to 12 digits (0.6, not 0.6000000000000001)
    assert va.parse_values("0.2:0.8:4", "x") == [0.2, 0.4, 0.6, 0.8]
    vals = va.parse_values("0:1:7", "x")
    assert vals[0] == 0.0 and vals[-1] == 1.0
    assert np.allclose(np.diff(vals), 1 / 6, rtol=0, atol=1e-12)
    assert va.parse_values("1:3:2", "x") == [1, 3]
    assert va.parse_values("1:2:3", "x") == [1.0, 1.5, 2.0]
    assert va.parse_values("0.5:0.9:1", "x") == [0.5]
    assert va.parse_values("1e-3,-2", "x") == [0.001, -2]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("0:1", "START:STOP:COUNT"),
        ("0:1:2:3", "START:STOP:COUNT"),
        ("0:1:0", "COUNT must be at least 1"),
        ("0:1:-2", "COUNT must be at least 1"),
        ("0:1:2.5", "COUNT must be an integer"),
        ("a:1:3", "is not a number"),
        ("0.1,,0.3", "empty item"),
        ("", "no values"),
        ("nan", "is not a number"),
        ("0.1,0.1", "repeated"),
        ("0:0:3", "repeated"),
    ],
)
def test_values_refused(text: str, message: str) -> None:
    with pytest.raises(UserError, match=re.escape(message)) as e:
        va.parse_values(text, "--set rho")
    assert e.value.problems[0].startswith("--set rho: ")


def _numbers(node: Any, loc: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """Dotted paths of every number in a loaded game (the sweepable places)."""
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in _numbers(v, (*loc, str(k)))]
    if isinstance(node, (int, float)) and not isinstance(node, bool):
        return [loc]
    return []


def _set(node: Any, loc: tuple[str, ...], value: object) -> None:
    for part in loc[:-1]:
        node = next(v for k, v in node.items() if str(k) == part)
    key = next(k for k in node if str(k) == loc[-1])
    node[key] = value


@pytest.mark.parametrize("name", [*sorted(p.name for p in GAMES_DIR.glob("*.yaml")), "PARAM"])
def test_substitution_changes_only_the_value(name: str) -> None:
    """Reference: the loaded data of the edited text equals the original's data with the one
    entry replaced (a dict update, the obvious way), and outside the value's characters the
    text is unchanged (comments, quotes, layout)."""
    text = PARAM_GAME if name == "PARAM" else (GAMES_DIR / name).read_text()
    data = load_source(text, name).data
    paths = _numbers(data) + [("define", k) for k in (data.get("define") or {})]
    assert paths
    root = va._compose(text, name)
    for i, loc in enumerate(paths):
        key = ".".join(loc)
        value: int | float = 7 if key == "horizon" else [0.123456789, -2.5e-7, 3][i % 3]
        place = va.locate(root, key, name)
        new = va.substitute(text, [place], [value])
        want = load_source(text, name).data
        _set(want, loc, value)
        assert load_source(new, name).data == want, key
        head, tail = text[: place.start], text[place.end :].lstrip(" ")
        assert new.startswith(head) and new.endswith(tail)


def test_substitution_keeps_comments_and_is_exact() -> None:
    root = va._compose(PARAM_GAME, "g")
    places = [va.locate(root, k, "g") for k in ("define.k", "rho", "blue.initial.x1")]
    new = va.substitute(PARAM_GAME, places, [0.1 + 0.2, 0.4, 0.75])
    assert "  k: 0.30000000000000004   # stay probability\n" in new  # repr round-trips
    assert "rho: 0.4\n" in new and "initial: {x1: 0.75, x2: 0.5}" in new
    assert va.value_at(new, "define.k") == 0.1 + 0.2


def test_keys_refused() -> None:
    root = va._compose(PARAM_GAME, "g.yaml")
    for key, message in [
        ("rhoo", "unknown key: the top level of g.yaml has no 'rhoo'"),
        ("blue.initial.x3", "blue.initial of g.yaml has no 'x3' (it has x1, x2)"),
        ("name", "is not a number in g.yaml (it is 'base')"),
        ("blue.kernel.x1.u1.x1", "is not a number"),  # an expression
        ("blue", "is a mapping in g.yaml, not a number"),
        ("blue.states", "is a list"),
        ("rho.x", "rho in g.yaml is not a mapping"),
        ("blue..x1", "a dotted path"),
    ]:
        with pytest.raises(UserError, match=re.escape(message)):
            va.locate(root, key, "g.yaml")
    aliased = "name: a\nhorizon: 1\nrho: &r 0.5\nsolver: {resolution: 4}\nx: *r\n"
    with pytest.raises(UserError, match="anchor"):
        va.locate(va._compose(aliased, "a"), "rho", "a")


# --- the command --------------------------------------------------------------------------------


def _edit_rho(text: str, rho: float) -> str:
    """Example 1 edited by hand: the ``rho:`` line replaced."""
    new, n = re.subn(r"(?m)^rho: .*$", f"rho: {rho}", text)
    assert n == 1
    return new


@pytest.mark.slow
def test_example1_rows_equal_single_solves(tmp_path: Path) -> None:
    """The issue's demonstration: 4 rows, each exactly a single `mftg solve` of the edited file;
    the R = 100 values are the issue's (four decimals)."""
    out = tmp_path / "sweep"
    rows = sweep_json(EXAMPLE1, "--set", "rho=0.4,0.6", "--resolution", "50,100", "-o", out)
    assert [(r["values"], r["resolution"]) for r in rows] == [
        ({"rho": rho}, {"blue": R, "red": R}) for rho in (0.4, 0.6) for R in (50, 100)
    ]
    assert all(r["status"] == "ok" and r["message"] == "" for r in rows)
    for r in rows:
        rho, R = r["values"]["rho"], r["resolution"]["blue"]
        edited = tmp_path / f"edited-{rho}.yaml"
        edited.write_text(_edit_rho(EXAMPLE1.read_text(), rho))
        single = tmp_path / f"single-{rho}-{R}.h5"
        code, so, se = invoke("solve", edited, "-r", R, "-o", single, "--json")
        assert code == 0, se
        ref = json.loads(so)
        assert (r["lower_value"], r["upper_value"]) == (ref["lower_value"], ref["upper_value"])
        assert_same_results(Path(r["output"]), single)
        with h5py.File(r["output"]) as f:
            assert f.attrs["game_yaml"] == edited.read_text()
        assert Path(r["game"]).read_text() == edited.read_text()
    at100 = {r["values"]["rho"]: r for r in rows if r["resolution"]["blue"] == 100}
    # issue 14: R = 100: 0.5169 / 0.5203 at rho = 0.4, 0.5299 / 0.5385 at 0.6
    for rho, lo, up in ((0.4, 0.5169, 0.5203), (0.6, 0.5299, 0.5385)):
        assert at100[rho]["lower_value"] == pytest.approx(lo, abs=5e-5)
        assert at100[rho]["upper_value"] == pytest.approx(up, abs=5e-5)
    table = json.loads((out / "sweep.json").read_text())["rows"]
    assert [(t["lower_value"], t["status"]) for t in table] == [
        (r["lower_value"], r["status"]) for r in rows
    ]
    csv = (out / "sweep.csv").read_text().splitlines()
    assert csv[0].startswith(
        "rho,resolution_blue,resolution_red,lower_value,upper_value,upper_minus_lower,status,"
    )
    assert len(csv) == 5 and csv[1].startswith("0.4,50,50,")


@pytest.mark.slow
def test_two_processes_give_the_files_of_one(tmp_path: Path) -> None:
    """`--jobs 2` (a forkserver pool) writes the same files as in-process `--jobs 1`; the
    saddle point at rho = 0.8 (issue: 0.6263 both at R = 100) shows in both."""
    args = (EXAMPLE1, "--set", "rho=0.2,0.8", "--resolution", "100")
    one = sweep_json(*args, "--jobs", "1", "-o", tmp_path / "one")
    two = sweep_json(*args, "--jobs", "2", "-o", tmp_path / "two")
    for a, b in zip(one, two, strict=True):
        assert a["status"] == b["status"] == "ok"
        assert (a["lower_value"], a["upper_value"]) == (b["lower_value"], b["upper_value"])
        assert_same_results(Path(a["output"]), Path(b["output"]))
    at08 = one[1]
    assert at08["lower_value"] == at08["upper_value"]
    assert at08["lower_value"] == pytest.approx(0.6263, abs=5e-5)


@pytest.mark.slow
def test_invalid_variants_fail_and_the_others_run(
    write_game: Callable[..., Path], tmp_path: Path
) -> None:
    """k = 1.5 makes a kernel row (1.5, -0.5) and rho = 1.2 is outside (0, 1): both variants
    fail with the game file's message, the other two are solved, the exit code is 2."""
    game = write_game(PARAM_GAME)
    out = tmp_path / "s"
    code, so, se = sweep(game, "--set", "define.k=0.5,1.5", "--set", "rho=0.5,1.2", "-r", "6",
                         "-o", out, "--json", "--jobs", "2")  # fmt: skip
    assert code == 2
    rows = json.loads(so)["rows"]
    status = {(r["values"]["define.k"], r["values"]["rho"]): r for r in rows}
    assert status[0.5, 0.5]["status"] == "ok"
    assert status[0.5, 0.5]["lower_value"] is not None
    for key in ((0.5, 1.2), (1.5, 0.5), (1.5, 1.2)):
        assert status[key]["status"] == "failed"
        assert status[key]["lower_value"] is None
        assert not Path(status[key]["output"]).exists()
    assert "rho" in status[0.5, 1.2]["message"]
    assert "define.k=1.5_rho=0.5_r6.yaml" in status[1.5, 0.5]["message"]
    assert "blue" in status[1.5, 0.5]["message"] and "x1" in status[1.5, 0.5]["message"]
    assert "variant define.k=1.5, rho=0.5, R=6: " in se
    assert "Traceback" not in se
    saved = json.loads((out / "sweep.json").read_text())["rows"]
    assert [r["status"] for r in saved] == [r["status"] for r in rows]


@pytest.mark.slow
def test_interrupted_sweep_resumes(write_game: Callable[..., Path], tmp_path: Path) -> None:
    """Interrupt after the first finished variant; a rerun reads it back (same values, file
    untouched) and solves the rest; --force solves all again; a changed game text solves again."""
    game = write_game(PARAM_GAME)
    out = tmp_path / "s"
    plan = sw.plan_sweep(game, ["rho=0.3,0.5,0.7"], resolution="8", output=out)

    def stop(row: dict[str, object]) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sw.run_sweep(plan, jobs=1, on_done=stop)
    done = sorted(out.glob("*.h5"))
    assert [p.name for p in done] == ["rho=0.3_r8.h5"]
    assert not [p for p in out.iterdir() if ".tmp-" in p.name]
    stamp = done[0].stat().st_mtime_ns
    rows = sw.run_sweep(sw.plan_sweep(game, ["rho=0.3,0.5,0.7"], resolution="8", output=out)).rows
    assert [r["status"] for r in rows] == ["skipped", "ok", "ok"]
    assert done[0].stat().st_mtime_ns == stamp
    fresh = sweep_json(game, "--set", "rho=0.3,0.5,0.7", "-r", "8", "-o", out, "--force")
    assert [r["status"] for r in fresh] == ["ok"] * 3
    assert [(r["lower_value"], r["upper_value"]) for r in fresh] == [
        (r["lower_value"], r["upper_value"]) for r in rows
    ]
    again = sweep_json(game, "--set", "rho=0.3,0.5,0.7", "-r", "8", "-o", out)
    assert [r["status"] for r in again] == ["skipped"] * 3
    other = sweep_json(game, "--set", "rho=0.3,0.5,0.7", "-r", "9", "-o", out)
    assert [r["status"] for r in other] == ["ok"] * 3  # new resolution: new files
    game.write_text(PARAM_GAME + "# a comment: the text differs, so the results are stale\n")
    changed = sweep_json(game, "--set", "rho=0.3,0.5,0.7", "-r", "8", "-o", out)
    assert [r["status"] for r in changed] == ["ok"] * 3


def test_damaged_results_file_is_solved_again(
    write_game: Callable[..., Path], tmp_path: Path
) -> None:
    game = write_game(PARAM_GAME)
    out = tmp_path / "s"
    first = sweep_json(game, "--set", "rho=0.5", "-r", "5", "-o", out)
    Path(first[0]["output"]).write_bytes(b"not hdf5")
    again = sweep_json(game, "--set", "rho=0.5", "-r", "5", "-o", out)
    assert again[0]["status"] == "ok"
    assert again[0]["lower_value"] == first[0]["lower_value"]


@pytest.mark.slow
def test_zip_pairs_and_product_crosses(write_game: Callable[..., Path], tmp_path: Path) -> None:
    game = write_game(PARAM_GAME)
    zipped = sweep_json(game, "--set", "rho=0.3,0.6", "--resolution", "4,6", "--zip",
                        "-o", tmp_path / "z")  # fmt: skip
    assert [(r["values"]["rho"], r["resolution"]["blue"]) for r in zipped] == [(0.3, 4), (0.6, 6)]
    both = sweep_json(game, "--blue-resolution", "4,5", "--red-resolution", "3",
                      "-o", tmp_path / "b")  # fmt: skip
    assert [r["resolution"] for r in both] == [{"blue": 4, "red": 3}, {"blue": 5, "red": 3}]
    assert [Path(r["output"]).name for r in both] == ["r4-3.h5", "r5-3.h5"]
    # nothing swept, no resolution: the file's own (here the default for two states, 100)
    plain = sweep_json(game, "--set", "horizon=3", "-o", tmp_path / "p", "-j", "1")
    assert plain[0]["resolution"] == {"blue": 100, "red": 100}
    assert Path(plain[0]["output"]).name == "horizon=3.h5"


@pytest.mark.parametrize(
    ("args", "start"),
    [
        (["--set", "rhoo=0.1"], "--set rhoo: unknown key"),
        (["--set", "name=1"], "--set name: is not a number"),
        (["--set", "rho=0:1"], "--set rho: a range is START:STOP:COUNT"),
        (["--set", "rho=0:1:0"], "--set rho: range '0:1:0': COUNT must be at least 1"),
        (["--set", "rho=0.1", "--set", "rho=0.2"], "--set rho: the key is given twice"),
        (["--set", "rho"], "--set rho: write KEY=VALUES"),
        (["--set", "rho=0:1:101", "--set", "horizon=1:100:100"], "--set: 10,100 variants"),
        (["--set", "rho=0:1:101", "-r", "1:100:100"], "--set/--resolution: 10,100 variants"),
        (["--resolution", "0"], "--resolution: 0 is not a positive integer"),
        (["--resolution", "5", "--red-resolution", "4"], "--resolution: give either"),
        (["--set", "rho=0.1,0.2", "-r", "4,5,6", "--zip"], "--zip: every list needs"),
        (["--plot", "x.gif"], "--plot: x.gif: the format follows the extension"),
        (["--scheduler", "127.0.0.1:1", "--jobs", "2"], "--jobs: local processes and"),
    ],
)
def test_bad_input_exits_2_naming_the_option(args: list[str], start: str, tmp_path: Path) -> None:
    code, _, se = sweep(EXAMPLE1, *args, "-o", tmp_path / "o")
    assert code == 2, se
    assert se.startswith(start), se
    assert len(se.strip().splitlines()) == 1 and "Traceback" not in se
    assert not (tmp_path / "o").exists()


def test_yes_allows_many_variants() -> None:
    plan = sw.plan_sweep(EXAMPLE1, ["rho=0.01:0.99:101", "horizon=1:100:100"], yes=True)
    assert len(plan.variants) == 10_100
    assert len({v.output for v in plan.variants}) == 10_100


@pytest.mark.slow
def test_table_and_plots(write_game: Callable[..., Path], tmp_path: Path) -> None:
    game = write_game(PARAM_GAME)
    png = tmp_path / "res.png"
    code, so, se = sweep(game, "--set", "rho=0.3,0.6", "-r", "4,8,16", "-o", tmp_path / "a",
                         "--plot", png, "--jobs", "1")  # fmt: skip
    assert code == 0, se
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "upper - lower" in so and "rho" in so and "sweep.csv" in so
    png2 = tmp_path / "values.png"
    code, so, se = sweep(game, "--set", "rho=0.3,0.6", "--set", "define.k=0.2,0.4", "-r", "4",
                         "-o", tmp_path / "b", "--plot", png2, "-q", "-j", "1")  # fmt: skip
    assert code == 0, se
    assert png2.stat().st_size > 1000


def test_fitted_order() -> None:
    # err = 3 R^-2 exactly: order 2; a zero error (the finest itself) is left out
    r = [10.0, 20.0, 40.0, 80.0]
    assert fitted_order(r, [3 * x**-2 for x in r]) == pytest.approx(2.0, abs=1e-12)
    assert fitted_order(r, [0.0, 0.0, 1.0, 0.0]) is None
    assert math.isclose(fitted_order([1, 2], [1.0, 0.5]) or 0, 1.0)


@pytest.mark.slow
def test_dask_cluster_gives_the_local_files(
    write_game: Callable[..., Path], tmp_path: Path
) -> None:
    """Variants as tasks on a two-worker LocalCluster (worker processes, so tasks are pickled)
    write the same files as the in-process run."""
    distributed = pytest.importorskip("distributed")
    game = write_game(PARAM_GAME)
    args = (game, "--set", "rho=0.3,0.6,1.5", "-r", "6")
    local = sweep(*args, "-o", tmp_path / "local", "--jobs", "1", "--json")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        code, so, se = sweep(*args, "-o", tmp_path / "dask", "--scheduler",
                             cluster.scheduler_address, "--json")  # fmt: skip
    assert local[0] == code == 2  # rho = 1.5 fails in both
    assert local[1] and so, (local[2], se)  # the JSON of both (else why not, from stderr)
    a, b = json.loads(local[1])["rows"], json.loads(so)["rows"]
    assert [r["status"] for r in b] == ["ok", "ok", "failed"]
    for ra, rb in zip(a[:2], b[:2], strict=True):
        assert (ra["lower_value"], ra["upper_value"]) == (rb["lower_value"], rb["upper_value"])
        assert_same_results(Path(ra["output"]), Path(rb["output"]))
    assert b[2]["message"].endswith("rho: should be less than 1 (got 1.5)")


@pytest.mark.slow
def test_ctrl_c_stops_the_pool_and_a_rerun_resumes(tmp_path: Path) -> None:
    """The console script with two pool processes, SIGINT once the first results file exists:
    exit 130, no temporary files, no pool process left; the rerun skips what was finished."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "s"
    cmd = [sys.executable, "-c", "from mftg_cli.cli import main; main()", "sweep", str(EXAMPLE1),
           "--set", "rho=0.2:0.8:4", "-r", "250", "-o", str(out), "-j", "2", "-q"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 240
    while not list(out.glob("*.h5")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert proc.poll() is None, "finished before it could be interrupted"
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert b"interrupted" in err
    assert b"leaked semaphore" not in err  # issue 20: pool processes unlink numba's lock
    assert not [p for p in out.iterdir() if ".tmp-" in p.name]
    finished = {p.name for p in out.glob("*.h5")}
    assert 1 <= len(finished) < 4
    time.sleep(1)
    for pid in children.stdout.split():  # the forkserver (parent of the workers) is gone
        status = Path(f"/proc/{pid}/status")
        assert not status.exists() or "zombie" in status.read_text()
    rerun = sweep_json(EXAMPLE1, "--set", "rho=0.2:0.8:4", "-r", "250", "-o", out)
    assert {Path(r["output"]).name for r in rerun if r["status"] == "skipped"} == finished
    assert all(r["status"] in ("ok", "skipped") for r in rerun)


def test_refuses_to_overwrite_the_game_file(tmp_path: Path) -> None:
    game = tmp_path / "rho=0.5_r4.yaml"  # the name the variant file would get
    game.write_text(PARAM_GAME)
    code, _, se = sweep(game, "--set", "rho=0.5", "-r", "4", "-o", tmp_path, "-j", "1")
    assert code == 2 and se.startswith("--output: ") and "game file itself" in se
    assert game.read_text() == PARAM_GAME


def test_unreachable_scheduler_exits_2(write_game: Callable[..., Path], tmp_path: Path) -> None:
    game = write_game(PARAM_GAME)
    code, _, se = sweep(game, "--set", "rho=0.5", "--scheduler", "127.0.0.1:1", "-o", tmp_path)
    assert code == 2 and se.startswith("--scheduler: cannot reach a dask scheduler"), se
