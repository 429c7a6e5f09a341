"""Issue 27 ("Trust, round 4"), results files and the stationary solve's options and messages.

1. A results file's record (the convergence of a stationary solve, its horizon and discount,
   its provenance attributes) is checked against itself and against its embedded game by every
   reader: ``read_solution``, ``describe`` (so ``mftg inspect``) and the commands built on them
   (``plot ... convergence``). A tampered file is refused with exit 2, one line per problem,
   each naming the file and the attribute; the untouched file reads back exactly.
2. A stationary solve whose error bound stalls at the float64 floor says so and suggests a
   larger ``--tolerance`` (not "raise --max-iterations").
3. Numbers are echoed as written (``0``, not ``0.0``).
4. ``--max-iterations`` beyond 64 bits is refused before any work, exit 2, in every command.

The tampering is done with h5py, as in tests/test_fuzz_results.py.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest

from mftg_cli.coordinator.solution import Solution
from mftg_cli.coordinator.solver import solve
from mftg_cli.coordinator.stationary import rounding
from mftg_cli.errors import UserError
from mftg_cli.game.compile import load_game
from mftg_cli.runtime.results_file import describe, read_solution, write_solution

from .conftest import invoke

GAMES = Path(__file__).resolve().parents[1] / "games"
Edit = Callable[[h5py.File], object]


@pytest.fixture(scope="module")
def stationary_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Solution]:
    """``example1_discounted`` (gamma = 0.9) at R = 6 with its target policies, written as
    ``mftg solve`` writes it (options and timings included)."""
    game = load_game(GAMES / "example1_discounted.yaml")
    sol = solve(game, 6, 6, policies="targets")
    assert sol.convergence is not None and sol.convergence.iterations >= 3
    path = tmp_path_factory.mktemp("round4") / "d.h5"
    options = {"resolution_blue": 6, "resolution_red": 6, "policies": "targets"}
    write_solution(sol, game, path, options=options, timings={"solve": 0.1, "summary": 0.0})
    return path, sol


@pytest.fixture(scope="module")
def finite_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``example1`` (T = 2, undiscounted) at R = 6, no policy tables."""
    game = load_game(GAMES / "example1.yaml")
    sol = solve(game, 6, 6, policies="none")
    path = tmp_path_factory.mktemp("round4f") / "f.h5"
    write_solution(sol, game, path, options={"resolution_blue": 6, "policies": "none"})
    return path


def variant(src: Path, dst: Path, *edits: Edit) -> Path:
    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        for edit in edits:
            edit(f)
    return dst


def set_attr(key: str, value: object) -> Edit:
    return lambda f: f.attrs.__setitem__(key, value)


def del_attr(key: str) -> Edit:
    return lambda f: f.attrs.__delitem__(key)


def edit_history(row: int, col: int, value: float | Callable[[float], float]) -> Edit:
    def edit(f: h5py.File) -> None:
        h = f["convergence/history"][()]
        h[row, col] = value(float(h[row, col])) if callable(value) else value
        del f["convergence/history"]
        f.create_dataset("convergence/history", data=h)

    return edit


def scale_attr(key: str, factor: float) -> Edit:
    return lambda f: f.attrs.__setitem__(key, float(f.attrs[key]) * factor)


def refused(path: Path, fragment: str, commands: tuple[tuple[str, ...], ...] = ()) -> list[str]:
    """read_solution and describe raise a UserError whose lines each name the file, one of
    them ``fragment``; ``mftg inspect`` (and each of ``commands``, run on the file) exits 2
    with those lines on stderr, no traceback. Returns describe's lines."""
    lines: list[str] = []
    for read in (read_solution, describe):
        with pytest.raises(UserError) as e:
            read(path)
        lines = e.value.problems
        assert all(p.startswith(f"{path}: ") and "\n" not in p for p in lines), lines
        assert any(fragment in p for p in lines), (fragment, lines)
    for cmd in (("inspect",), *commands):
        code, out, err = invoke(cmd[0], path, *cmd[1:])
        assert code == 2, (cmd, code, out, err)
        assert "Traceback" not in out + err and err.strip()
        assert all(line.startswith(f"{path}: ") for line in err.strip().splitlines()), err
        assert fragment in err, err
    return lines


def test_the_untouched_files_read_back_exactly(
    stationary_file: tuple[Path, Solution], finite_file: Path, tmp_path: Path
) -> None:
    path, sol = stationary_file
    back, _ = read_solution(path)
    assert back.convergence is not None and sol.convergence is not None
    np.testing.assert_array_equal(back.convergence.history, sol.convergence.history)
    assert back.convergence.error_bound == sol.convergence.error_bound
    info = describe(path)
    assert info["convergence"]["iterations"] == sol.convergence.iterations  # type: ignore[index]
    code, out, err = invoke("inspect", path)
    assert code == 0 and "convergence" in out, err
    code, out, err = invoke("plot", path, "convergence", "-o", tmp_path / "c.png")
    assert code == 0, err
    for p in (finite_file,):
        read_solution(p)
        assert describe(p)["horizon"] == 2


def test_the_bound_of_the_file_is_the_solver_formula_of_its_residual(
    stationary_file: tuple[Path, Solution],
) -> None:
    """The reference the reader checks against, recomputed here from the derivation in
    coordinator/stationary.py (module docstring, "the certified stop"): ``bound = (gamma delta
    + eps) / (1 - gamma)``, ``eps = rounding(game, max |stored values|)`` (the stored tables
    are the last sweep's output), and the history's last row is the stop."""
    _, sol = stationary_file
    game = load_game(GAMES / "example1_discounted.yaml")
    conv = sol.convergence
    assert conv is not None
    scale = max(float(np.abs(sol.lower).max()), float(np.abs(sol.upper).max()))
    g = game.discount
    assert conv.error_bound == (g * conv.residual + rounding(game, scale)) / (1 - g)
    assert conv.history[-1, 1] == conv.residual and conv.history[-1, 2] == conv.error_bound
    assert conv.history[-1, 0] == conv.iterations + conv.evaluations
    assert np.all(conv.history[:-1, 2] > conv.tolerance)


# --------------------------------------------------------------------------- the record


@pytest.mark.parametrize(
    ("edits", "fragment"),
    [
        # the cases
        (
            [set_attr("error_bound", 0.5), edit_history(-1, 2, 0.5)],
            "attributes 'error_bound' 0.5 and 'tolerance' 1e-09 disagree",
        ),
        ([scale_attr("tolerance", 1e-3)], "and 'tolerance' 1e-12 disagree"),
        (
            [lambda f: f.attrs.__setitem__("max_iterations", int(f.attrs["iterations"]) - 1)],
            "attribute 'max_iterations' is",
        ),
        ([edit_history(-1, 1, lambda v: v * 2)], "attribute 'residual' is"),
        ([edit_history(-1, 2, lambda v: v / 2)], "attribute 'error_bound' is"),
        (
            [scale_attr("residual", 4.0), edit_history(-1, 1, lambda v: v * 4)],
            "attributes 'residual'",
        ),
        # the other attributes of the record
        ([set_attr("iterations", 0)], "attribute 'iterations' is 0, not at least 1"),
        (
            [lambda f: f.attrs.__setitem__("iterations", int(f.attrs["iterations"]) + 1)],
            "attribute 'iterations' is 5, but /convergence/history has 4 rows",
        ),
        (
            [lambda f: f.attrs.__setitem__("evaluations", int(f.attrs["evaluations"]) + 1)],
            "attribute 'evaluations' is",
        ),
        ([edit_history(0, 0, 0.0)], "column 0 is not the sweeps so far"),
        (
            [set_attr("tolerance", 5.0)],
            "[1]: bound 4.44 is already at most attribute 'tolerance' 5",
        ),
        ([edit_history(0, 1, lambda v: v * 1e3)], "/convergence/history[0]: bound"),
        ([set_attr("tolerance", 0.0)], "attribute 'tolerance' is 0, not a number > 0"),
        # the kind against the game
        ([del_attr("discount")], "attribute 'discount' is missing (its game's is 0.9)"),
        ([set_attr("discount", 0.5)], "attribute 'discount' is 0.5, but its game's is 0.9"),
        ([del_attr("horizon")], "attribute 'horizon' is missing (its game's is infinite)"),
        # provenance shown by inspect
        ([set_attr("game_name", "other")], "attribute 'game_name' is 'other'"),
        ([set_attr("created", "yesterday")], "attribute 'created' is 'yesterday'"),
        (
            [set_attr("options", json.dumps({"resolution_blue": 7}))],
            "attribute 'options' gives resolution_blue 7, but the file's is 6",
        ),
        (
            [
                set_attr("policies", "targets"),
                set_attr("options", json.dumps({"policies": "full"})),
            ],
            "attribute 'options' gives policies 'full', but the file's is 'targets'",
        ),
        ([set_attr("timings", json.dumps({"solve": -3}))], "attribute 'timings' gives 'solve'"),
        (
            [lambda f: f["grid/blue"].attrs.__setitem__("states", ["x2", "x1"])],
            "/grid/blue attribute 'states' is ['x2', 'x1'], but its game's blue states are x1, x2",
        ),
        (
            [lambda f: f["policies/red_minmax"].attrs.__setitem__("actions", ["v1", "w"])],
            "/policies/red_minmax attribute 'actions'",
        ),
        (
            [
                set_attr(
                    "populations",
                    json.dumps(
                        {
                            "blue": [
                                {"name": "a", "share": 1.0, "states": ["x1", "x2"], "resolution": 6}
                            ]
                        }
                    ),
                )
            ],
            "attribute 'populations' names sub-populations of blue, but its game's team has none",
        ),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_a_tampered_stationary_record_is_refused_by_every_reader(
    stationary_file: tuple[Path, Solution], tmp_path: Path, edits: list[Edit], fragment: str
) -> None:
    path = variant(stationary_file[0], tmp_path / "t.h5", *edits)
    lines = refused(path, fragment, (("plot", "convergence", "-o", str(tmp_path / "c.png")),))
    # a missing attribute is named, never blamed on a table's shape
    if "missing" in fragment:
        assert not any("shape" in line for line in lines), lines


def test_plot_convergence_never_prints_a_false_claim(
    stationary_file: tuple[Path, Solution], tmp_path: Path
) -> None:
    path = variant(stationary_file[0], tmp_path / "t.h5", set_attr("error_bound", 0.5),
                   edit_history(-1, 2, 0.5))  # fmt: skip
    code, out, err = invoke("plot", path, "convergence", "-o", tmp_path / "c.png")
    assert code == 2 and "0.5 <= tolerance" not in out + err and not (tmp_path / "c.png").exists()


def test_a_record_edited_consistently_but_not_from_its_game_is_refused(
    stationary_file: tuple[Path, Solution], tmp_path: Path
) -> None:
    """Residual, bound and history's last row all edited together, self-consistent except for
    the formula: only recomputing the bound from the residual catches it."""
    path0, sol = stationary_file
    conv = sol.convergence
    assert conv is not None
    fake = conv.error_bound * 0.9

    path = variant(path0, tmp_path / "t.h5", set_attr("error_bound", fake),
                   edit_history(-1, 2, fake))  # fmt: skip
    refused(path, "disagree: the bound of that residual at gamma = 0.9")


# --------------------------------------------------------------------------- finite horizons
@pytest.mark.parametrize(
    ("edits", "fragment"),
    [
        ([set_attr("horizon", 5)], "attribute 'horizon' is 5, but its game's is 2"),
        ([set_attr("discount", 0.5)], "attribute 'discount' is 0.5, but its game's is 1.0"),
        ([set_attr("iterations", 3)], "attribute 'iterations' is for an infinite horizon"),
        ([set_attr("error_bound", 1e-12)], "attribute 'error_bound' is for an infinite horizon"),
        (
            [lambda f: f.create_dataset("convergence/history", data=np.ones((2, 4)))],
            "dataset /convergence/history is for an infinite horizon",
        ),
        ([set_attr("game_name", "example2")], "attribute 'game_name' is 'example2'"),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_a_tampered_finite_record_is_refused_by_every_reader(
    finite_file: Path, tmp_path: Path, edits: list[Edit], fragment: str
) -> None:
    refused(variant(finite_file, tmp_path / "t.h5", *edits), fragment)


def test_tables_and_horizon_cut_together_are_refused_against_the_game(
    finite_file: Path, tmp_path: Path
) -> None:
    """Tables and the horizon attribute agree with each other (T = 1) but not with the game
    (T = 2): describe, too, checks them against the game now."""

    def cut(f: h5py.File) -> None:
        for name in ("values/lower", "values/upper"):
            data = f[name][()]
            del f[name]
            f.create_dataset(name, data=data[1:])
        f.attrs["horizon"] = 1

    lines = refused(variant(finite_file, tmp_path / "t.h5", cut),
                    "attribute 'horizon' is 1, but its game's is 2")  # fmt: skip
    assert (
        len(lines) == 2
        and "/values/lower has shape (2, 7, 7), expected (3, 7, 7) (its game's horizon T = 2)"
        in lines[1]
    ), lines


def test_an_older_finite_file_without_horizon_and_discount_still_reads(
    finite_file: Path, tmp_path: Path
) -> None:
    path = variant(finite_file, tmp_path / "t.h5", del_attr("horizon"), del_attr("discount"))
    read_solution(path)
    assert describe(path)["horizon"] == 2


# --------------------------------------------------------------------------- 2. a stalled bound
def test_a_bound_stalled_at_the_float_floor_suggests_a_larger_tolerance(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A tolerance below what float64 certifies: the bound ``(gamma delta + eps) / (1 -
    gamma)`` is at least ``eps / (1 - gamma)`` whatever the residual, so it stalls. The solve's
    up-front refusal (check_tolerance) is bypassed to reach the stop: with a tolerance it
    admits (at least twice that floor at the largest possible values) the bound meets it once
    the residual is below about ``eps / gamma``, ``eps`` at least 24 roundings of the values'
    scale, so no game of ours stalls there. The message says the bound stalled and names a
    tolerance that is then certified, never "raise --max-iterations"."""
    from mftg_cli.coordinator import stationary

    game = load_game(GAMES / "example1_discounted.yaml")
    monkeypatch.setattr(stationary, "check_tolerance", lambda *args: None)
    with pytest.raises(UserError) as e:
        solve(game, 6, 6, policies="none", tolerance=1e-14, max_iterations=30)
    (line,) = e.value.problems
    assert "the error bound has stalled at the float64 floor" in line, line
    assert "--max-iterations" not in line and "> --tolerance 1e-14" in line, line
    suggested = float(line.split("use --tolerance ")[1].split()[0])
    monkeypatch.undo()
    sol = solve(game, 6, 6, policies="none", tolerance=suggested)  # admitted, and certified
    assert sol.convergence is not None and sol.convergence.error_bound <= suggested


def test_a_solve_still_converging_at_its_limit_says_raise_max_iterations() -> None:
    game = load_game(GAMES / "example1_discounted.yaml")
    with pytest.raises(UserError) as e:
        solve(game, 6, 6, policies="none", tolerance=1e-10, max_iterations=2)
    (line,) = e.value.problems
    assert "raise --max-iterations" in line and "stalled" not in line, line


def test_the_stall_needs_a_residual_at_round_off_and_a_bound_that_stopped_decreasing() -> None:
    """At gamma = 0.999 the residual may be below ``eps / (1 - gamma)`` while the bound still
    decreases every sweep: not a stall (more iterations do help)."""
    from mftg_cli.coordinator.stationary import _stalled

    eps, g = 1e-14, 0.999
    at = eps / (1 - g)  # the round-off level of the residual
    falling = [(1.0, 2e-11, 2e-8, 0.0), (9.0, 1e-11, 1e-8, 0.0)]
    flat = [(1.0, 5e-12, 5e-9, 0.0), (9.0, 5e-12, 5e-9, 0.0)]
    assert not _stalled(falling, 1e-11, eps, g) and _stalled(flat, 5e-12, eps, g)
    assert not _stalled(flat, 2 * at, eps, g)  # a residual above round-off can still shrink


def test_the_least_tolerance_suggested_up_front_is_admitted(tmp_path: Path) -> None:
    """ "use at least X" rounds X up (it rounded 2.4e-12 down to 2e-12, which it refused)."""
    game = GAMES / "example1_discounted.yaml"
    code, _, err = invoke("solve", game, "-r", "6", "-o", tmp_path / "a.h5", "--tolerance",
                          "1e-30", "--policies", "none")  # fmt: skip
    assert code == 2 and "use at least " in err, err
    least = err.split("use at least ")[1].split()[0]
    code, _, err = invoke("solve", game, "-r", "6", "-o", tmp_path / "b.h5", "--tolerance", least,
                          "--policies", "none", "-q")  # fmt: skip
    assert code == 0, err


# --------------------------------------------------------------------------- 3. echoes
@pytest.mark.parametrize(("typed", "shown"), [("0", "0"), ("0.0", "0"), ("-2.5", "-2.5"),
                                              ("nan", "nan")])  # fmt: skip
def test_the_tolerance_is_echoed_as_written(tmp_path: Path, typed: str, shown: str) -> None:
    code, _, err = invoke("solve", GAMES / "example1_discounted.yaml", "-r", "6", "-o",
                          tmp_path / "a.h5", "--tolerance", typed)  # fmt: skip
    assert code == 2 and err.strip() == f"--tolerance: must be a number > 0, not {shown}", err


def test_the_solver_echoes_a_tolerance_as_written() -> None:
    game = load_game(GAMES / "example1_discounted.yaml")
    with pytest.raises(UserError, match=r"must be a number > 0, not 0$"):
        solve(game, 6, 6, tolerance=0.0)
    with pytest.raises(UserError, match=r"--tolerance: 1e-30 is below"):
        solve(game, 6, 6, tolerance=1e-30)


# --------------------------------------------------------------------------- 4. 64 bits
HUGE = str(10**30)


@pytest.mark.parametrize("command", [["solve", "-r", "6"], ["finite", "--n", "4"]])
def test_max_iterations_beyond_64_bits_is_refused_before_work(
    tmp_path: Path, command: list[str]
) -> None:
    out = tmp_path / "a.h5"
    code, _, err = invoke(command[0], GAMES / "example1_discounted.yaml", *command[1:],
                          *(["-o", out] if command[0] == "solve" else []),
                          "--max-iterations", HUGE)  # fmt: skip
    assert code == 2 and not out.exists(), err
    assert err.strip() == (f"--max-iterations: {HUGE} is too large (at most "
                           "9,223,372,036,854,775,807, a 64-bit integer: the results file "
                           "stores it as one)"), err  # fmt: skip


def test_max_iterations_at_the_64_bit_limit_is_solved_and_written(tmp_path: Path) -> None:
    import mftg_cli as api

    with pytest.raises(UserError, match="--max-iterations: 9223372036854775808 is too large"):
        api.solve(GAMES / "example1_discounted.yaml", resolution=6, max_iterations=2**63)
    code, _, err = invoke("solve", GAMES / "example1_discounted.yaml", "-r", "6", "-o",
                          tmp_path / "a.h5", "--max-iterations", str(2**63 - 1), "-q",
                          "--policies", "none")  # fmt: skip
    assert code == 0, err
    sol, _ = read_solution(tmp_path / "a.h5")
    assert sol.convergence is not None and sol.convergence.max_iterations == 2**63 - 1
