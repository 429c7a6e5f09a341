"""One CLI (issue 19, item 7) and output that survives a pipe (item 4): ``mftg --version``; an
option shared by several commands has one name and one help text everywhere; ``-q`` prints the
files written; every figure takes .png/.svg/.pdf; tables printed to a pipe keep each row on one
line with whole numbers; ``make test`` reports its slowest tests. Also issue 20, item 6: an
option a figure does not use is refused, including ``--n``; ``gap`` names its own options."""

from __future__ import annotations

import json
import re
from collections import defaultdict
from pathlib import Path

import pytest
import typer

from mftg_cli import cli
from mftg_cli._version import __version__
from mftg_cli.coordinator.solver import solve
from mftg_cli.game.compile import load_game
from mftg_cli.runtime.results_file import write_solution
from tests.conftest import invoke, invoke_json

ROOT = Path(__file__).resolve().parents[1]
GAMES = ROOT / "games"

#: options whose meaning differs by command on purpose (the help says which)
DIFFERENT_ON_PURPOSE = {
    "--n": "an integer N in evaluate/finite, a comma list of N in gap/plot",
    "--output": "a results file (solve), a figure (plot), a folder (sweep), a JSON (certify)",
    "--resolution": "one R (solve), a list of R (sweep), the best response's grid (certify)",
    "--blue": "the strategy rolled out (evaluate), certified (certify), deployed (gap)",
    "--red": "the strategy rolled out (evaluate), certified (certify), deployed (gap)",
    "--blue-resolution": "one R (solve), a list of R (sweep)",
    "--red-resolution": "one R (solve), a list of R (sweep)",
    "--task-timeout": "a block's wait, default 600 s (solve); a variant's, default 3600 s (sweep)",
    "--seed": "Monte Carlo's (evaluate, gap, certify's search), the training's "
              "(learn, sweep --learn)",
    "--iterations": "certify's search steps; the training's outer steps (learn, sweep --learn)",
    "--budget": "a training's wall-clock cap (learn; per variant, sweep --learn)",
}


@pytest.fixture(scope="module")
def e2(tmp_path_factory: pytest.TempPathFactory) -> Path:
    game = load_game(GAMES / "example2.yaml")
    path = tmp_path_factory.mktemp("cli") / "e2.h5"
    write_solution(solve(game, 20, 20), game, path)
    return path


def test_version() -> None:
    code, out, _ = invoke("--version")
    assert code == 0 and out.strip() == f"mftg {__version__}"


def test_shared_options_have_one_name_and_one_help() -> None:
    group = typer.main.get_command(cli.app)
    helps: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    shorts: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for name, cmd in group.commands.items():  # type: ignore[attr-defined]
        for p in cmd.params:
            for opt in (o for o in p.opts if o.startswith("--") and o != "--help"):
                helps[opt][" ".join((p.help or "").split())].append(name)
                # a short form goes with its long form in every command
                shorts[opt][",".join(sorted(o for o in p.opts if not o.startswith("--")))].append(
                    name
                )
    shared = {opt for opt, h in helps.items() if sum(map(len, h.values())) > 1}
    # the options several commands share (the test would pass vacuously without them)
    assert {"--json", "--quiet", "--max-memory", "--seed", "--episodes", "--mu0", "--nu0",
            "--n1", "--n2", "--scheduler", "--plot", "--max-states"} <= shared  # fmt: skip
    for opt in shared:
        assert len(shorts[opt]) == 1, (opt, dict(shorts[opt]))
        if opt not in DIFFERENT_ON_PURPOSE:
            assert len(helps[opt]) == 1, (opt, dict(helps[opt]))
    # the flags the issue names are where a command has the matching output
    for opt, commands in (("--json", {"solve", "evaluate", "gap", "finite", "inspect", "plot",
                                      "sweep", "certify", "learn"}),
                          ("--quiet", {"solve", "gap", "plot", "sweep", "certify",
                                       "learn"})):  # fmt: skip
        assert {c for cs in helps[opt].values() for c in cs} == commands, opt


@pytest.mark.slow  # long-running (make test-slow, CI): keeps make test within its 3 minutes
def test_quiet_prints_only_the_files_written(e2: Path, tmp_path: Path) -> None:
    png, csv = tmp_path / "g.png", tmp_path / "g.csv"
    code, out, err = invoke("gap", e2, "--n", "4", "--plot", png, "--csv", csv, "-q")
    assert code == 0 and out.split() == [str(csv), str(png)] and err == "", (out, err)
    code, out, err = invoke("plot", e2, "trajectory", "-o", tmp_path / "t.pdf", "-q")
    assert code == 0 and out.split() == [str(tmp_path / "t.pdf")] and err == ""


@pytest.mark.slow  # long-running (make test-slow, CI): keeps make test within its 3 minutes
def test_every_figure_option_takes_the_same_formats(e2: Path, tmp_path: Path) -> None:
    """One check of the extension for plot -o, gap --plot and sweep --plot: each refuses .gif
    with the same words before any work, and each writes the format its name says (sweep's
    .svg in test_sweep.py)."""
    for args in (("plot", e2, "values", "-o"), ("gap", e2, "--n", "4", "--plot"),
                 ("sweep", GAMES / "example1.yaml", "-o", tmp_path / "sw", "--plot")):  # fmt: skip
        code, _, err = invoke(*args, tmp_path / "f.gif")
        assert code == 2 and "f.gif: the format follows the extension: .png, .svg or .pdf" in err
    assert sorted(p.name for p in tmp_path.iterdir()) in ([], ["sw"])
    code, _, err = invoke("gap", e2, "--n", "4", "--plot", tmp_path / "g.svg", "-q")
    assert code == 0 and b"<svg" in (tmp_path / "g.svg").read_bytes()[:1000], err
    code, _, err = invoke("plot", e2, "trajectory", "-o", tmp_path / "t.pdf", "-q")
    assert code == 0 and (tmp_path / "t.pdf").read_bytes()[:5] == b"%PDF-", err


def _table_lines(out: str) -> list[str]:
    return [ln for ln in out.splitlines() if re.match(r"^\s*\d+\s+\d+\s+\d+\s", ln)]


def test_a_piped_gap_table_has_no_wrapped_cell(e2: Path) -> None:
    """CliRunner's stdout is not a terminal, like a pipe: each row is one line, each number
    whole (the values the JSON reports, at the table's precision)."""
    code, out, err = invoke("gap", e2, "--n", "8,16,40", "--reference", "finite",
                            "--exact-up-to", "60", "--episodes", "200")  # fmt: skip
    assert code == 0, err
    rows = _table_lines(out)
    assert len(rows) == 3, out
    data = invoke_json("gap", e2, "--n", "8,16,40", "--reference", "finite", "--exact-up-to",
                       "60", "--episodes", "200")  # fmt: skip
    for line, row in zip(rows, data["rows"], strict=True):  # type: ignore[arg-type]
        cells = line.split()
        assert cells[:3] == [str(row["n"]), str(row["n1"]), str(row["n2"])]
        assert f"{row['value']:.5f}" in cells and f"{row['reference']:.5f}" in cells
        if row["stderr"] > 0:  # Monte Carlo: the standard error on the same line
            assert f"±{row['stderr']:.1g}" in cells
    assert all(len(ln) > 80 for ln in rows)  # longer than a terminal: nothing was wrapped
    assert "…" not in out and "-0.000000" not in out


def test_piped_tables_of_other_commands_are_plain(e2: Path) -> None:
    code, out, _ = invoke("finite", e2, "--n1", "3", "--n2", "5")
    assert code == 0 and "pure_lower                                " in out
    assert not any(ch in out for ch in "│┃━─")  # no box drawing outside a terminal
    code, out, _ = invoke("evaluate", e2, "--n", "8", "--exact")
    assert code == 0 and re.search(r"^mean return\s+-0\.\d{6}$", out, re.M), out


def test_gap_and_finite_take_mu0_nu0(e2: Path, tmp_path: Path) -> None:
    """The start point as in evaluate: rounded to counts; the JSON shows the counts used."""
    data = invoke_json("gap", e2, "--n", "8", "--mu0", "x1=0.5,x2=0.5", "--nu0", "y1=1")
    row = data["rows"][0]  # type: ignore[index]
    ref = invoke_json("evaluate", e2, "--n", "8", "--exact", "--mu0", "x1=0.5,x2=0.5",
                      "--nu0", "y1=1", "--red", "best-response")  # fmt: skip
    assert row["values"]["best-response"] == pytest.approx(ref["mean"], abs=1e-12)
    fin = invoke_json("finite", e2, "--n", "8", "--mu0", "x1=0.5,x2=0.5", "--nu0", "y1=1")
    assert fin["blue_counts"] == [2, 1] and fin["red_counts"] == [5, 0]  # N1 = 3, N2 = 5
    # a game without initial mean fields says to give them
    text = (GAMES / "example2.yaml").read_text().replace("  initial:", "  # initial:")
    path = tmp_path / "noinit.yaml"
    path.write_text(text)
    code, _, err = invoke("finite", path, "--n", "8")
    assert code == 2 and err.startswith("--mu0: the game has no blue.initial; give --mu0"), err
    code, _, err = invoke("finite", path, "--n", "8", "--mu0", "x1=1")
    assert code == 2 and err.startswith("--nu0: the game has no red.initial"), err


def test_gap_exact_up_to_zero_is_monte_carlo_only(e2: Path) -> None:
    code, out, err = invoke("gap", e2, "--n", "4,8", "--exact-up-to", "0", "--episodes", "100")
    assert code == 0, err
    assert "best-response skipped: --exact-up-to 0: no exact values" in out
    data = invoke_json("gap", e2, "--n", "4", "--exact-up-to", "0", "--episodes", "100",
                       "--reference", "finite")  # fmt: skip
    row = data["rows"][0]  # type: ignore[index]
    assert row["all_exact"] is False and not any(row["exact"].values())
    assert row["reference_skipped"] == "--exact-up-to 0: no exact values"


def test_gap_limit_messages_name_gaps_own_options(
    e2: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Exact values above the exact mode's work limit become Monte Carlo: gap chooses, so no
    message tells the user to drop an `--exact` it does not have (it did)."""
    from mftg_cli.finite import rollouts

    monkeypatch.setattr(rollouts, "MAX_EXACT_WORK", 10)
    code, out, err = invoke("gap", e2, "--n", "4", "--episodes", "100")
    assert code == 0, err
    assert "--exact:" not in out + err and "drop --exact" not in out + err
    code, out, _ = invoke("gap", e2, "--n", "40", "--exact-up-to", "2", "--episodes", "100")
    assert "exceed the limit 2 (--exact-up-to)" in out, out


@pytest.mark.parametrize("args,start", [
    (["values", "--n", "abc"], "--n: 'abc' is not a whole number"),
    (["values", "--n", "8"], "--n: not used by values (only by gap)"),
    (["trajectory", "--t", "0"], "--t: not used by trajectory"),
    (["gap", "--n", "8,16x"], "--n: '16x' is not a whole number"),
    (["gap", "--n", "8,,16"], "--n: an empty item in '8,,16'"),
    (["values", "--data", "d.csv"], "--data: d.csv: the arrays are written as .npz"),
])  # fmt: skip
def test_plot_refuses_what_it_does_not_use(
    e2: Path, tmp_path: Path, args: list[str], start: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = invoke("plot", e2, *args, "-o", tmp_path / "f.png")
    assert code == 2 and err.startswith(start) and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_plot_data_npz_holds_the_arrays_drawn(e2: Path, tmp_path: Path) -> None:
    import numpy as np

    from mftg_cli.runtime.results_file import read_solution

    npz = tmp_path / "v.npz"
    code, _, err = invoke("plot", e2, "values", "--t", "0,2", "-o", tmp_path / "v.png",
                          "--data", npz)  # fmt: skip
    assert code == 0 and f"wrote {npz}" in err, err
    sol, _ = read_solution(e2)
    with np.load(npz) as d:
        meta = json.loads(str(d["meta"]))
        assert [p["t"] for p in meta["panels"]] == [0, 2]
        np.testing.assert_array_equal(d["panel0/z"], sol.lower[0])
        np.testing.assert_array_equal(d["panel1/z"], sol.lower[2])
        np.testing.assert_array_equal(d["panel0/x"], sol.grid_blue[:, 0])


def test_make_test_reports_its_slowest_tests_and_install_says_what_it_does() -> None:
    import shutil
    import subprocess

    text = (ROOT / "Makefile").read_text()
    if shutil.which("make"):  # the command `make test` runs, variables expanded
        dry = subprocess.run(["make", "-n", "test"], cwd=ROOT, capture_output=True, text=True)
        assert dry.returncode == 0, dry.stderr
        assert "--durations=15" in dry.stdout and '-m "not slow"' in dry.stdout, dry.stdout
    else:
        assert "--durations" in text[text.index("\nPYTEST =") :].split("\n")[1]
    install = text[text.index("\ninstall:") :].split("\n\n")[0]
    assert "numba" in install and "echo" in install
