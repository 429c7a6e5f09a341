"""Issue 10, every input bounded and every number a number: rewards near the float limits,
inputs grown by orders of magnitude (in a subprocess under an address-space cap), resolutions
and paths beyond what the machine or the file system holds, and YAML values of the wrong type.
Each must be exit 2 with one line naming the place, within seconds; what is accepted must give
finite results only.
"""

from __future__ import annotations

import json
import math
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mftg_cli.cli import app
from mftg_cli.coordinator.solver import solve
from mftg_cli.errors import ResourceError, UserError
from mftg_cli.finite import rollouts
from mftg_cli.finite.strategies import load_policy_file, make_strategy
from mftg_cli.finite.teamspace import split_population
from mftg_cli.game.compile import MAX_CHECK_EVALUATIONS, compile_game, load_game
from mftg_cli.game.compiled import REWARD_BOUND
from mftg_cli.game.schema import MAX_HORIZON
from mftg_cli.game.yamlload import MAX_FILE_BYTES
from mftg_cli.runtime.results_file import write_solution
from tests.conftest import BASE_GAME

ROOT = Path(__file__).resolve().parent.parent
GAMES = ROOT / "games"
runner = CliRunner()
LONG = "n" * 300  # longer than any file system's 255-byte name limit


def run(*args: object) -> tuple[int, str, str]:
    r = runner.invoke(app, [str(a) for a in args])
    return r.exit_code, r.stdout, r.stderr


def refused(*args: object) -> str:
    """Exit 2, no traceback, exactly one line on stderr: return it."""
    code, out, err = run(*args)
    lines = err.strip().splitlines()
    assert code == 2, (code, out, err)
    assert "Traceback" not in out + err and len(lines) == 1, err
    return lines[0]


def no_inf_nan(text: str) -> object:
    """Parse JSON refusing the non-standard constants NaN, Infinity and -Infinity."""

    def bad(name: str) -> object:
        raise AssertionError(f"{name} in the output")

    return json.loads(text, parse_constant=bad)


def game_file(tmp_path: Path, text: str, name: str = "g.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def with_reward(default: str, last: str = '"mu[x2]"') -> str:
    return BASE_GAME.replace("  default: 0", f"  default: {default}").replace(
        '  2: "mu[x2]"', f"  2: {last}"
    )


# --------------------------------------------------------------------------- numbers
@pytest.mark.parametrize(
    ("default", "last", "where"),
    [
        ("0", "1.7e308", "reward.2: is 1.7e+308, beyond |r_t| <= 1e300 at t=2"),
        ('"1e308*mu[x1]"', '"mu[x2]"', "reward.default: is 1e+308, beyond |r_t| <= 1e300 at t=0"),
        ('"1e300*(1 + mu[x1])"', "0", "reward.default: is 2e+300, beyond"),
        ("0", "-1.7e308", "reward.2: is -1.7e+308, beyond"),
        ("0", ".inf", "reward.2: expression"),
    ],
)
def test_rewards_beyond_the_bound_are_refused_at_load(
    tmp_path: Path, default: str, last: str, where: str
) -> None:
    line = refused("validate", game_file(tmp_path, with_reward(default, last)))
    assert where in line, line


def test_rewards_at_the_bound_give_finite_results_everywhere(tmp_path: Path) -> None:
    """|r_t| <= 1e300 at every t: returns up to 3e300 (T = 2), so the squares behind a plain
    standard error would overflow (inf) and the CI would be empty; every printed number must be
    finite. The reference standard error is statistics.stdev, exact in rational arithmetic."""
    path = game_file(tmp_path, with_reward('"1e300*mu[x1]"', '"-1e300*mu[x2]"'))
    out = tmp_path / "big.h5"
    code, text, err = run("solve", path, "-r", "6", "-o", out, "--json")
    assert code == 0, err
    solved = no_inf_nan(text)
    assert isinstance(solved, dict) and math.isfinite(solved["lower_value"])
    code, text, err = run("evaluate", out, "--n", "12", "--episodes", "500", "--json")
    assert code == 0, err
    res = no_inf_nan(text)
    assert isinstance(res, dict)
    assert all(math.isfinite(v) for v in (res["mean"], res["stderr"], *res["ci95"]))
    assert res["ci95"][0] < res["mean"] < res["ci95"][1]
    game = load_game(path)
    sol = solve(game, 6, 6)
    n1, n2 = split_population(game.rho, 12)
    k0 = rollouts.initial_counts(game.blue, game.blue.initial, n1)
    l0 = rollouts.initial_counts(game.red, game.red.initial, n2)
    cache = rollouts.StepCache(game, sol)
    bs = make_strategy("maxmin", "blue", game, sol, cache=cache)
    rs = make_strategy("minmax", "red", game, sol, cache=cache)
    returns = rollouts.simulate(game, bs, rs, k0, l0, 500, 0)
    assert np.max(np.abs(returns)) > 1e299  # the case the scaling exists for
    ref = statistics.stdev(returns.tolist()) / math.sqrt(500)
    assert res["stderr"] == pytest.approx(ref, rel=1e-12)
    assert res["mean"] == pytest.approx(statistics.fmean(returns.tolist()), rel=1e-12)
    code, text, err = run("gap", out, "--n", "8,16", "--json")
    assert code == 0, err
    no_inf_nan(text)


#: Beyond the bound only for mu(x1) in (0.2999, 0.3001): the load-time sample (vertices,
#: centres, 64 seeded random points) misses the window, the grid k/10 and the counts 3/10 hit it.
SPIKE = '"1e299*(1 + 100*(mu[x1] > 0.2999)*(mu[x1] < 0.3001))"'


def test_rewards_beyond_the_bound_at_new_points_are_refused_during_solve_and_evaluate(
    tmp_path: Path,
) -> None:
    path = game_file(tmp_path, with_reward(SPIKE))
    assert run("validate", path)[0] == 0
    line = refused("solve", path, "-r", "10", "-o", tmp_path / "s.h5", "--json")
    assert line.startswith(f"{path}:") and "reward: is 1.01e+301, beyond |r_t| <= 1e300" in line
    assert "at t=" in line
    game = load_game(path)  # the grid k/7 misses the window: solved, then evaluated at 3/10
    write_solution(solve(game, 7, 7), game, tmp_path / "r7.h5")
    line = refused("evaluate", tmp_path / "r7.h5", "--n1", "10", "--n2", "3", "--mu0",
                   "x1=0.3,x2=0.7", "--episodes", "10")  # fmt: skip
    assert "reward: is 1.01e+301, beyond |r_t| <= 1e300 at t=0" in line


def test_reward_bound_is_the_documented_one() -> None:
    assert REWARD_BOUND == 1e300
    # the horizon bound keeps every sum of rewards finite, with room to spare
    assert (MAX_HORIZON + 1) * REWARD_BOUND < np.finfo(np.float64).max / 100


# --------------------------------------------------------------------------- sizes
@pytest.mark.slow
def test_horizons_beyond_the_limit_are_refused_at_once(tmp_path: Path) -> None:
    for horizon in (10**12, MAX_HORIZON + 1):
        start = time.perf_counter()
        text = BASE_GAME.replace("horizon: 2", f"horizon: {horizon}")
        line = refused("validate", game_file(tmp_path, text))
        assert f"horizon: should be less than or equal to {MAX_HORIZON}" in line
        assert time.perf_counter() - start < 5
    # a t-dependent game is checked at every step: its cost is estimated and refused first
    text = (
        BASE_GAME.replace("horizon: 2", "horizon: 100000")
        .replace('"0.5*(1 + adv)"', '"0.5*(1 + adv*(t < 5))"')
        .replace('"0.5*(1 - adv)"', '"0.5*(1 - adv*(t < 5))"')
    )
    start = time.perf_counter()
    line = refused("validate", game_file(tmp_path, text))
    assert "2: horizon: 100,000 steps of t-dependent expressions need" in line
    assert f"above the limit of {MAX_CHECK_EVALUATIONS:,}" in line
    assert time.perf_counter() - start < 5
    # within the estimate it loads, and is checked at every step (test_solve_cli has the rest)
    text = text.replace("horizon: 100000", "horizon: 3000")
    assert compile_game(text).horizon == 3000
    # without a default the missing steps are listed, but not all million of them
    text = BASE_GAME.replace("horizon: 2", f"horizon: {MAX_HORIZON}").replace("  default: 0\n", "")
    line = refused("validate", game_file(tmp_path, text))
    assert "no expression for t = 0, 1, 3, 4" in line and ", ..." in line and len(line) < 300


@pytest.mark.parametrize(
    "text",
    [
        BASE_GAME + "extra: &a [*a]\n",
        BASE_GAME.replace("define:\n", "define: &d\n  self: *d\n"),
        BASE_GAME + "x: &a {b: [1, {c: *a}]}\n",
    ],
)
def test_aliases_that_refer_to_themselves_are_refused(tmp_path: Path, text: str) -> None:
    line = refused("validate", game_file(tmp_path, text))
    assert "an alias (*name) refers to the value that contains it" in line


def test_files_above_the_size_limit_are_refused_without_reading_them_whole(
    tmp_path: Path, results: Path
) -> None:
    big = tmp_path / "big.yaml"
    with open(big, "w") as f:
        f.write(BASE_GAME)
        f.write(("# padding " + "x" * 90 + "\n") * (MAX_FILE_BYTES // 100 + 10))
    assert big.stat().st_size > MAX_FILE_BYTES
    assert "larger than 16 MiB, too large for a game file" in refused("validate", big)
    assert "too large for a game file" in refused("validate", "/dev/zero")
    line = refused("inspect", results, "--game", "/dev/zero")
    assert line == "--game: /dev/zero: larger than 16 MiB, too large for a game file"
    line = refused("evaluate", results, "--n", "4", "--blue", "policy:/dev/zero")
    assert line.startswith("/dev/zero: cannot read policy file: larger than 16 MiB")


def test_episode_counts_are_bounded_by_work_and_memory(
    results: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    start = time.perf_counter()
    line = refused("evaluate", results, "--n", "10", "--episodes", str(10**12))
    assert "above the limit of 1e+09" in line and time.perf_counter() - start < 10
    game = load_game(GAMES / "example1.yaml")
    rollouts.check_episodes(game, rollouts.MAX_EPISODE_STEPS // game.horizon)  # at the limit
    with pytest.raises(ResourceError, match="episode-steps"):
        rollouts.check_episodes(game, rollouts.MAX_EPISODE_STEPS // game.horizon + 1)
    # memory: 10^6 episodes hold 8 MB of returns alone
    assert rollouts.monte_carlo_memory(game, 10**6) >= 8 * 10**6
    monkeypatch.setattr(rollouts, "memory_limit", lambda _: 4 * 10**6)
    with pytest.raises(ResourceError, match="of memory, over the limit"):
        rollouts.check_episodes(game, 10**6)


def test_exact_mode_is_bounded_over_the_whole_horizon() -> None:
    """The per-step limit (--max-states) times a long horizon: the total is estimated too."""
    text = BASE_GAME.replace("horizon: 2", "horizon: 500000")
    game = compile_game(text.replace('  2: "mu[x2]"\n', ""))
    _, work = rollouts.exact_cost(game, 60, 60)
    assert work * game.horizon > rollouts.MAX_EXACT_WORK
    with pytest.raises(ResourceError, match="500,000 steps need about"):
        rollouts.check_exact_size(game, 60, 60, max_states=10**6)
    rollouts.check_exact_size(game, 4, 4, max_states=10**6)  # small N: fine


# --------------------------------------------------------------------------- under a cap
#: Address-space cap of the subprocess tests: the issue's 4 GB. `mftg validate` runs in under
#: 1 GB and `mftg evaluate` (numba, llvmlite) in under 1 GB of address space (measured).
CAP = 4 * 1024**3


def capped(*args: str, timeout: float = 120) -> tuple[int, float, str]:
    """``mftg ARGS`` in a subprocess under RLIMIT_AS = CAP: (exit code, seconds, stderr)."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (CAP, CAP))

    exe = Path(sys.executable).parent / "mftg"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "mftg_cli.cli"]
    start = time.perf_counter()
    r = subprocess.run(
        [*cmd, *args], preexec_fn=limit, capture_output=True, text=True, timeout=timeout
    )
    return r.returncode, time.perf_counter() - start, r.stderr


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    game = load_game(GAMES / "example1.yaml")
    path = tmp_path_factory.mktemp("inputs") / "ex1.h5"
    write_solution(solve(game, 8, 8), game, path)
    return path


@pytest.mark.slow
def test_grown_inputs_exit_2_within_seconds_under_a_4gb_cap(tmp_path: Path, results: Path) -> None:
    """Each of these grew to many GB before (killed by the OOM killer, or exit 1 under a cap).
    Seconds are wall time on a shared 2-core machine (process start-up and imports included)."""
    alias = game_file(tmp_path, BASE_GAME + "extra: &a [*a]\n", "alias.yaml")
    horizon = game_file(
        tmp_path, BASE_GAME.replace("horizon: 2", "horizon: 1000000000000"), "T.yaml"
    )
    t_horizon = game_file(
        tmp_path,
        BASE_GAME.replace("horizon: 2", f"horizon: {MAX_HORIZON}").replace(
            "default: 0", "default: t"
        ),
        "Tt.yaml",
    )
    ok = capped("validate", str(GAMES / "example1.yaml"))
    assert ok[0] == 0, ok  # the cap leaves room for ordinary work
    cases = {
        "alias": ("validate", str(alias)),
        "horizon": ("validate", str(horizon)),
        "t-dependent horizon": ("validate", str(t_horizon)),
        "/dev/zero": ("validate", "/dev/zero"),
        "episodes 10^12": ("evaluate", str(results), "--n", "10", "--episodes", str(10**12)),
        # within the work limit, but 3 GB of returns do not fit in what the cap leaves
        "episodes 4e8": ("evaluate", str(results), "--n", "10", "--episodes", str(4 * 10**8)),
    }
    for name, args in cases.items():
        code, seconds, err = capped(*args)
        assert code == 2, (name, code, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, (name, err)
        assert seconds < 30, (name, seconds)


# --------------------------------------------------------------------------- resolutions, paths
def test_resolutions_of_2_64_and_more_are_refused(tmp_path: Path) -> None:
    game = GAMES / "example1.yaml"
    for opt in ("--resolution", "--blue-resolution", "--red-resolution"):
        line = refused("solve", game, opt, str(2**64), "-o", tmp_path / "x.h5")
        assert line.startswith(f"{opt}: {2**64} is too large (at most 1,000,000,000)")
    text = BASE_GAME + f"solver: {{resolution: {2**64}}}\n"
    code, _, err = run("validate", game_file(tmp_path, text))
    assert code == 2 and "Traceback" not in err
    for team in ("blue", "red"):
        assert f"solver.resolution.{team}: should be less than or equal to 1000000000" in err
    # within 10^9, but a grid no memory holds: refused from its exact size
    four = ROOT / "bench" / "games" / "four_state_independent.yaml"
    line = refused("solve", four, "-r", str(10**9), "-o", tmp_path / "x.h5")
    assert "gives a grid of 1.67e+26 points, which no memory holds" in line


def test_paths_too_long_for_the_file_system_are_exit_2(tmp_path: Path, results: Path) -> None:
    long_game = game_file(tmp_path, BASE_GAME.replace("name: base", f"name: {LONG}"), "l.yaml")
    import os

    os.chdir(tmp_path)  # the default output goes to ./results/
    try:
        assert "File name too long" in refused("solve", long_game, "-r", "3")
    finally:
        os.chdir(ROOT)
    too_long = tmp_path / f"{LONG}.h5"
    assert refused("solve", GAMES / "example1.yaml", "-r", "3", "-o", too_long).startswith(
        "--output: "
    )
    assert refused("gap", results, "--n", "8", "--csv", tmp_path / f"{LONG}.csv").startswith(
        "--csv: "
    )
    assert "File name too long" in refused("evaluate", too_long, "--n", "4")
    assert "File name too long" in refused("inspect", too_long)
    assert "File name too long" in refused("validate", tmp_path / f"{LONG}.yaml")
    line = refused("evaluate", results, "--n", "4", "--blue", f"policy:{tmp_path / LONG}.yaml")
    assert "cannot read policy file: File name too long" in line


# --------------------------------------------------------------------------- types, grammar
@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("name: base", "format: true\nname: base", "1: format: should be 1 (got True)"),
        ("name: base", "format: 1.0\nname: base", "1: format: should be 1 (got 1.0)"),
        ("horizon: 2", "horizon: true", "2: horizon: "),
        ("rho: 0.5", "rho: true", "3: rho: should be a valid number"),
        ("{x1: 0.5, x2: 0.5}", "{x1: true, x2: false}", "9: blue.initial.x1: "),
        ("  default: 0", "  default: false", "24: reward.default: should be a number"),
        ("x2: 1}", "x2: true}", "13: blue.kernel.x1.u2.x2: should be a number"),
    ],
)
def test_booleans_are_not_numbers(tmp_path: Path, old: str, new: str, expected: str) -> None:
    assert old in BASE_GAME
    lines = run("validate", game_file(tmp_path, BASE_GAME.replace(old, new, 1)))[2]
    assert any(f"g.yaml:{expected}" in line for line in lines.splitlines()), lines
    text = BASE_GAME + "solver: {resolution: true}\n"
    assert "solver.resolution: should be a positive integer" in refused(
        "validate", game_file(tmp_path, text)
    )


def test_policy_files_share_the_game_files_number_grammar(tmp_path: Path) -> None:
    team = load_game(GAMES / "example1.yaml").blue
    plain = tmp_path / "plain.yaml"
    plain.write_text("x1: {u1: 0.1, u2: 0.9}\nx2: u1\n")
    for i, (a, b) in enumerate([("1e-1", "9e-1"), ("1E-1", "0.9"), ("10e-2", "+9.0e-1")]):
        exp = tmp_path / f"exp{i}.yaml"
        exp.write_text(f"x1: {{u1: {a}, u2: {b}}}\nx2: u1\n")
        np.testing.assert_array_equal(
            load_policy_file(exp, team, 2), load_policy_file(plain, team, 2)
        )
        # the same literal is a number in a game file too
        assert compile_game(with_reward(a)).reward(0, [[1.0, 0.0]], [[1.0, 0.0]])[0] == float(a)
    boolean = tmp_path / "bool.yaml"
    boolean.write_text("x1: {u1: true}\nx2: u1\n")
    with pytest.raises(UserError, match="probability must be a number >= 0, not True"):
        load_policy_file(boolean, team, 2)
    dup = tmp_path / "dup.yaml"
    dup.write_text("x1: u1\nx2: u1\nx1: u2\n")
    with pytest.raises(UserError) as e:
        load_policy_file(dup, team, 2)
    assert f"{dup}:3: x1: duplicate key (first given at line 1)" in e.value.problems


def test_null_keys_are_reported_at_their_line_as_null(tmp_path: Path) -> None:
    text = BASE_GAME.replace("  actions: [v1]\n", "  actions: [v1]\n  ~: 3\n")
    line = refused("validate", game_file(tmp_path, text))
    null_line = text.splitlines().index("  ~: 3") + 1
    assert line.startswith(f"{tmp_path / 'g.yaml'}:{null_line}: red.null: "), line
    text = BASE_GAME.replace("reward:\n", "reward:\n  null: 1\n")
    line = refused("validate", game_file(tmp_path, text))
    null_line = text.splitlines().index("  null: 1") + 1
    assert line.startswith(f"{tmp_path / 'g.yaml'}:{null_line}: reward.null: not a time step")
