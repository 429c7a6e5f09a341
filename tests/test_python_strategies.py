"""A user's Python function as a strategy on the command line: ``--blue python:FILE.py:NAME``
(issue 29 item 1: every place that takes a strategy takes a grid solution's, a learned one's
and a user's callable). The references: the API given the same function object (another path
into the same numbers, so agreement is exact), and the rules of the user-mistake contract
(exit 2, one line naming the option and the place, no traceback)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import mftg_cli as mftg
from mftg_cli.coordinator.solver import solve
from mftg_cli.game.compile import load_game
from mftg_cli.runtime.results_file import write_solution
from tests.conftest import invoke

GAMES = Path(__file__).resolve().parents[1] / "games"

STRATEGY = '''
from dataclasses import dataclass

import numpy as np

def tilted(t, mu, nu):
    # a feedback strategy of Example 1 (2 states, 2 actions): lean on u1 in x1 by mu(x1)
    p = 0.25 + 0.5 * float(mu[0])
    return np.array([[p, 1 - p], [1 - p, p]])

def as_mapping(t, mu, nu):
    return {"x1": {"u1": 0.5, "u2": 0.5}, "x2": "u2"}

def broken(t, mu, nu):
    raise ValueError("no policy here")

def wrong_shape(t, mu, nu):
    return [[1.0, 0.0]]

not_a_function = 3


@dataclass
class Fixed:  # a dataclass in the user's file: its module must be importable by name
    p: float

    def __call__(self, t, mu, nu):
        return np.array([[self.p, 1 - self.p], [1 - self.p, self.p]])


fixed = Fixed(0.7)
'''


def _tilted(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
    p = 0.25 + 0.5 * float(mu[0])
    return np.array([[p, 1 - p], [1 - p, p]])


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("py")
    code = tmp / "my_strategy.py"
    code.write_text(STRATEGY)
    # Example 1 at solver.resolution 60 (not 500): the certificates' grid DP is the cost
    text = (GAMES / "example1.yaml").read_text()
    assert "resolution: 500" in text
    game_file = tmp / "example1-r60.yaml"
    game_file.write_text(text.replace("resolution: 500", "resolution: 60"))
    g = load_game(game_file)
    res = write_solution(solve(g, 20, 20), g, tmp / "e1-r20.h5")
    return code, res


def test_certify_and_evaluate_take_a_python_function(files: tuple[Path, Path]) -> None:
    code, res = files
    g = load_game(code.with_name("example1-r60.yaml"))
    spec = f"python:{code}:tilted"
    rc, out, err = invoke("certify", str(GAMES / "example1.yaml"), "--blue", spec, "-r", "20",
                          "--json")  # fmt: skip
    assert rc == 0, err
    got = json.loads(out)["blue"]
    ref = mftg.certify(g, _tilted, "blue", resolution=20)
    assert got["exact"] is True and ref.exact
    assert got["guaranteed"] == pytest.approx(ref.guaranteed, abs=1e-12)
    assert got["strategy"] == spec

    rc, out, err = invoke("evaluate", str(res), "--n1", "4", "--n2", "3", "--exact", "--blue",
                          spec, "--red", "best-response", "--json")  # fmt: skip
    assert rc == 0, err
    ev = json.loads(out)
    sol, _ = mftg.read_solution(res)
    want = mftg.evaluate(g, sol, n1=4, n2=3, blue=_tilted, red="best-response", exact=True)
    assert ev["mean"] == pytest.approx(want.mean, abs=1e-12)
    # the exact best response is the worst any Red does against it: not above the uniform's
    rc, out, err = invoke("evaluate", str(res), "--n1", "4", "--n2", "3", "--exact", "--blue",
                          spec, "--red", "uniform", "--json")  # fmt: skip
    assert rc == 0, err
    assert ev["mean"] <= json.loads(out)["mean"] + 1e-12

    # a callable object (a dataclass instance) works as a function does
    rc, out, err = invoke("evaluate", str(res), "--n1", "2", "--n2", "2", "--exact", "--blue",
                          f"python:{code}:fixed", "--red", "uniform", "--json")  # fmt: skip
    assert rc == 0, err
    want = mftg.evaluate(g, sol, n1=2, n2=2, blue={"x1": {"u1": 0.7, "u2": 0.3},
                                                   "x2": {"u1": 0.3, "u2": 0.7}},
                         red="uniform", exact=True)  # fmt: skip
    assert json.loads(out)["mean"] == pytest.approx(want.mean, abs=1e-12)
    # a {state: {action: p}} answer, as a policy file's stationary form
    rc, out, err = invoke("evaluate", str(res), "--n1", "2", "--n2", "2", "--exact", "--blue",
                          f"python:{code}:as_mapping", "--red", "uniform", "--json")  # fmt: skip
    assert rc == 0, err
    pol = {"x1": {"u1": 0.5, "u2": 0.5}, "x2": "u2"}
    want = mftg.evaluate(g, sol, n1=2, n2=2, blue=pol, red="uniform", exact=True)
    assert json.loads(out)["mean"] == pytest.approx(want.mean, abs=1e-12)


@pytest.mark.parametrize(("spec", "message"), [
    ("python:{code}", "expected python:FILE.py:NAME"),
    ("python:{dir}/missing.py:f", "no such file"),
    ("python:{code}:nothing", "nothing is not defined in"),
    ("python:{code}:not_a_function", "not_a_function is a int, not a function"),
    # the grid DP asks the strategy backward in t, at the grid's first pair first
    ("python:{code}:broken", "raised ValueError at t=1, mu=[0.0, 1.0], nu=[0.0, 1.0]: no "
                             "policy here"),
    ("python:{code}:wrong_shape", "the callable returned list [[1.0, 0.0]]; expected"),
    ("python:{bad}:f", "bad_module.py:3 raised ZeroDivisionError: division by zero"),
])  # fmt: skip
def test_a_python_function_that_is_wrong_is_one_line(
    files: tuple[Path, Path], spec: str, message: str
) -> None:
    code, _ = files
    bad = code.with_name("bad_module.py")
    bad.write_text("import math\n\nx = 1 / 0\n")
    spec = spec.format(code=code, dir=code.parent, bad=bad)
    rc, out, err = invoke("certify", str(GAMES / "example1.yaml"), "--blue", spec, "-r", "10")
    assert rc == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("--blue"), err
    assert message in lines[0], lines[0]
    assert "Traceback" not in err


def test_the_spec_is_listed_with_its_argument() -> None:
    rc, _, err = invoke("certify", str(GAMES / "example1.yaml"), "--blue", "python", "-r", "10")
    assert rc == 2 and "python needs an argument: python:FILE.py:NAME" in err
    rc, _, err = invoke("certify", str(GAMES / "example1.yaml"), "--blue", "nonsense", "-r", "10")
    assert rc == 2 and "python:FILE.py:NAME" in err and "policy:FILE" in err


def test_gap_deploys_a_python_function(files: tuple[Path, Path]) -> None:
    # `mftg gap GAME --blue python:...` is mftg.gap_study of the function itself: the same
    # certificate as the reference and the same exact values (N small enough for exact rows)
    code, res = files
    game_file = code.with_name("example1-r60.yaml")
    g = load_game(game_file)
    spec = f"python:{code}:tilted"
    rc, out, err = invoke("gap", str(game_file), "--blue", spec, "--n", "4,8", "--json")
    assert rc == 0, err
    got = json.loads(out)
    want = mftg.gap_study(g, _tilted, [4, 8], side="blue").to_json()
    assert [r["reference"] for r in got["rows"]] == pytest.approx(
        [r["reference"] for r in want["rows"]], abs=1e-12)
    assert [r["value"] for r in got["rows"]] == pytest.approx(
        [r["value"] for r in want["rows"]], abs=1e-12)
    assert all(r["reference_kind"] == "certificate" for r in got["rows"])
    # a results file's game works the same way (the same game text)
    rc, out2, err = invoke("gap", str(res), "--blue", spec, "--n", "4,8", "--json")
    assert rc == 0, err
    assert json.loads(out2)["rows"] == got["rows"]
    rc, _, err = invoke("gap", str(game_file), "--blue", spec, "--side", "both")
    assert rc == 2 and err.strip() == "--side both: give --red SPEC too (deployed: --blue)"
    rc, _, err = invoke("gap", str(res), "--red", "best-response", "--n", "4")
    assert rc == 2 and "not a team strategy to deploy" in err and len(err.strip().splitlines()) == 1


def test_gap_of_a_linear_quadratic_game_refuses_deployed_strategies(tmp_path: Path) -> None:
    rc, _, err = invoke("solve", str(GAMES / "lq_pursuit.yaml"), "-o", str(tmp_path / "lq.h5"),
                        "-q")  # fmt: skip
    assert rc == 0, err
    rc, _, err = invoke("gap", str(tmp_path / "lq.h5"), "--blue", "zero")
    assert rc == 2 and err.strip() == ("--blue: not used for a linear-quadratic game (its gap "
                                       "study deploys the mean-field strategies; mftg evaluate "
                                       "--blue takes others); leave it out")  # fmt: skip


def test_gap_of_one_deployed_strategy_needs_the_best_response() -> None:
    # the exact best response is the only opponent of one deployed strategy: --exact-up-to 0
    # (no best response) is refused up front, not run into an empty row
    rc, _, err = invoke("gap", str(GAMES / "example1.yaml"), "--blue", "uniform",
                        "--exact-up-to", "0")  # fmt: skip
    assert rc == 2 and err.strip().startswith("--exact-up-to 0: skips the exact best response")
    text = (GAMES / "example1.yaml").read_text()  # at solver.resolution 60: a quick certificate
    g = mftg.compile_game(text.replace("resolution: 500", "resolution: 60"))
    with pytest.raises(mftg.UserError, match="no opponent of blue's strategy could be evaluated"):
        mftg.gap_study(g, {"blue": "uniform"}, [4], side="blue", exact_up_to=0,
                       reference="coordinator")  # fmt: skip
