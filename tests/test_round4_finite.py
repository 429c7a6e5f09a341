"""Issue 27 ("Trust, round 4"), the finite-population layer: strategies that read ``t`` in a
discounted game, sub-population sizes that always sum to ``N``, policy files of sub-populations
that repeat action names, and bounded work before anything runs.

References are derived by hand in each test (deterministic games whose returns are geometric
series), or are the built-in strategies a policy file spells out.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mftg_cli import api
from mftg_cli.errors import ResourceError, UserError
from mftg_cli.finite.best_response import best_response
from mftg_cli.finite.rollouts import STEP_EPISODES, check_episodes
from mftg_cli.finite.strategies import FixedStrategy, load_policy_file, make_strategy
from mftg_cli.finite.teamspace import TeamSpace, split_by_shares
from mftg_cli.game.compile import compile_game, load_game
from mftg_cli.game.compiled import CompiledGame, Team

from .conftest import FINITE_GAMES, invoke, team_split

ROOT = Path(__file__).resolve().parents[1]
GAMES = ROOT / "games"
MFTG = [sys.executable, "-m", "mftg_cli.cli"]

#: Blue moves surely between two nodes (u2) or stays (u1); Red has one state and one action;
#: reward mu(x2), discount 1/2. From every Blue agent at x1, the return of a deterministic
#: play is sum_t (1/2)^t [all at x2 at t].
HAND = """\
format: 1
name: hand
horizon: infinite
discount: 0.5
rho: 0.5
blue:
  states: [x1, x2]
  actions: [u1, u2]
  initial: {x1: 1}
  kernel:
    x1: {u1: {x1: 1}, u2: {x2: 1}}
    x2: {u1: {x2: 1}, u2: {x1: 1}}
red:
  states: [y1]
  actions: [v1]
  initial: {y1: 1}
  kernel:
    y1: {v1: {y1: 1}}
reward: "mu[x2]"
"""
STAY = np.array([[1.0, 0.0], [1.0, 0.0]])  # (S, A): u1 at x1 and x2
MOVE = np.array([[0.0, 1.0], [0.0, 1.0]])


def _hand() -> CompiledGame:
    return compile_game(HAND, "hand.yaml")


def _one_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


# --------------------------------------------------------------------------- 1. callables and t
def test_a_callable_that_reads_t_is_evaluated_as_written_in_a_discounted_game() -> None:
    # Every Blue agent moves at t = 0 and stays after: mu_0(x2) = 0 and mu_t(x2) = 1 for t >= 1,
    # so J = sum_{t >= 1} (1/2)^t = 1. Called with t = 0 at every step (the bug), the callable
    # moves for ever: mu_t(x2) = 1 at odd t only, J = (1/2) / (1 - 1/4) = 2/3.
    game = _hand()
    seen: set[int] = set()

    def once_then_stay(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        seen.add(t)
        return MOVE if t == 0 else STAY

    ex = api.evaluate(game, None, n=4, blue=once_then_stay, red="uniform", exact=True)
    assert ex.error_bound is not None and ex.error_bound <= 1e-9
    assert ex.truncation is not None and ex.truncation > 20  # propagated over the true t
    assert abs(ex.mean - 1.0) <= ex.error_bound
    assert max(seen) == ex.truncation - 2  # the last move is made at t = H - 2
    seen.clear()
    mc = api.evaluate(game, None, n=4, blue=once_then_stay, red="uniform", episodes=50, seed=3)
    # deterministic moves: every episode returns sum_{t=1}^{H-1} (1/2)^t = 1 - (1/2)^(H-1)
    assert mc.truncation is not None and mc.bias_bound is not None and mc.stderr == 0.0
    assert mc.mean == pytest.approx(1.0 - 0.5 ** (mc.truncation - 1), abs=1e-15)
    assert abs(mc.mean - 1.0) <= mc.bias_bound
    assert max(seen) == mc.truncation - 2


def test_a_stationary_callable_and_mapping_give_the_hand_value_too() -> None:
    game = _hand()
    # moving for ever: J = sum_{t odd} (1/2)^t = 2/3 (exact route: the law over H steps)
    ex = api.evaluate(game, None, n=4, blue=lambda t, mu, nu: MOVE, red="uniform", exact=True)
    assert ex.error_bound is not None and abs(ex.mean - 2 / 3) <= ex.error_bound
    # the same policy as a mapping is stationary: the linear system, and Monte Carlo at t > 0
    # (a mapping's (1, S, A) policy used to be indexed by t there)
    pol = {"x1": "u2", "x2": "u2"}
    ex2 = api.evaluate(game, None, n=4, blue=pol, red="uniform", exact=True)
    assert ex2.truncation is None and ex2.mean == pytest.approx(2 / 3, abs=1e-12)
    mc = api.evaluate(game, None, n=4, blue=pol, red="uniform", episodes=10)
    assert mc.bias_bound is not None and abs(mc.mean - 2 / 3) <= mc.bias_bound + 1e-15


def test_the_best_response_to_a_strategy_that_may_read_t_is_refused_when_stationary() -> None:
    game = _hand()

    class Reads(FixedStrategy):
        def ignores_t(self) -> bool:  # e.g. a callable: nothing says it ignores t
            return False

    blue = Reads("reads-t", "blue", MOVE[None], stationary=True)
    with pytest.raises(UserError, match="may depend on t"):
        best_response(game, blue, "red", 2, 2)
    with pytest.raises(UserError, match="may depend on t"):
        api.evaluate(game, None, n=4, blue=lambda t, mu, nu: MOVE, red="best-response",
                     exact=True)  # fmt: skip
    # a stationary opponent is fine (Red has one action: the evaluation, 2/3)
    fixed = make_strategy("policy:" + _write_tmp("x1: u2\nx2: u2\n"), "blue", game, None)
    assert best_response(game, fixed, "red", 2, 2).value == pytest.approx(2 / 3, abs=1e-9)


def _write_tmp(text: str) -> str:
    import tempfile

    fd, name = tempfile.mkstemp(suffix=".yaml")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    return name


def test_exact_work_of_a_callable_over_many_steps_is_refused_up_front() -> None:
    # gamma = 0.999999 needs about 3.5e7 steps for the tail to drop below 1e-9: each step's
    # fixed cost alone (EXACT_STEP_COST) is beyond MAX_EXACT_WORK, refused before any step.
    game = compile_game(HAND.replace("discount: 0.5", "discount: 0.999999"), "slow.yaml")
    with pytest.raises(ResourceError, match="may depend on t, so no stationary linear system"):
        api.evaluate(game, None, n=4, blue=lambda t, mu, nu: STAY, red="uniform", exact=True)


# --------------------------------------------------------------------------- 2. sizes
THIRDS = (0.3333333333, 0.3333333333, 0.3333333334 - 1e-10)


def _three(shares: tuple[float, float, float]) -> str:
    pops = "".join(
        f"    {k}:\n      share: {s!r}\n      states: [{k}1]\n      actions: [{k}u]\n"
        f"      initial: {{{k}1: 1}}\n      kernel: {{{k}1: {{{k}u: {{{k}1: 1}}}}}}\n"
        for k, s in zip("abc", shares, strict=True)
    )
    plain = HAND[HAND.index("blue:") : HAND.index("red:")]
    text = HAND.replace(plain, f"blue:\n  populations:\n{pops}")
    return text.replace('reward: "mu[x2]"', "reward: 0")


@pytest.mark.parametrize("n", [3, 10, 1000, 10**6, 10**9 + 7, 10**12 - 1, 10**12])
def test_near_third_shares_split_every_agent(n: int) -> None:
    assert abs(math.fsum(THIRDS) - 1.0) <= 1e-9  # accepted by the game format
    game = compile_game(_three(THIRDS), "thirds.yaml")
    sizes = TeamSpace.of(game.blue, n).sizes
    assert sum(sizes) == n and team_split(game.blue, n) == sizes
    # the quotas n s_k / sum(s) with the shares as written: within 1 agent each
    d = [Fraction(repr(s)) for s in THIRDS]
    for k, size in enumerate(sizes):
        assert abs(size - n * d[k] / sum(d)) < 1
    if n == 10**12:  # the shares as written: 1/3 each exactly after scaling; ties to the first
        assert sizes == (333333333334, 333333333333, 333333333333)


def test_sizes_reach_the_results_and_ties_go_to_the_first_written() -> None:
    assert split_by_shares([0.5, 0.5], 5) == (3, 2)
    assert split_by_shares([0.7, 0.2, 0.1], 5) == (4, 1, 0)  # 3.5, 1, 0.5: the first tie wins
    assert split_by_shares([0.1, 0.2, 0.7], 5) == (1, 1, 3)
    assert split_by_shares([0.3, 0.7], 10) == (3, 7)
    game = compile_game(_three(THIRDS), "thirds.yaml")
    res = api.evaluate(game, None, n1=10**12, n2=1, blue="uniform", red="uniform", episodes=2)
    assert sum(int(p["agents"]) for p in res.populations["blue"]) == 10**12  # type: ignore[call-overload]


@settings(max_examples=300, deadline=None)
@given(
    raw=st.lists(st.floats(0.001, 1.0), min_size=1, max_size=6),
    noise=st.floats(-1e-9, 1e-9),
    n=st.integers(1, 10**12),
)
def test_sizes_always_sum_to_n(raw: list[float], noise: float, n: int) -> None:
    # shares summing to 1 within the format's 1e-9 (the last one absorbs the noise)
    total = math.fsum(raw)
    shares = [x / total for x in raw]
    shares[-1] = shares[-1] + noise
    if shares[-1] <= 0:
        return
    sizes = split_by_shares(shares, n)
    assert sum(sizes) == n and min(sizes) >= 0
    d = [Fraction(float.__repr__(s)) for s in shares]
    quota = [n * x / sum(d) for x in d]
    assert all(abs(k - q) < 1 for k, q in zip(sizes, quota, strict=True))
    # largest remainder: whoever got the extra agent has a remainder >= every other's
    rem = [q - math.floor(q) for q in quota]
    up = [k > math.floor(q) for k, q in zip(sizes, quota, strict=True)]
    if any(up) and not all(up):
        assert min(r for r, u in zip(rem, up, strict=True) if u) >= max(
            r for r, u in zip(rem, up, strict=True) if not u)


# --------------------------------------------------------------------------- 3. policy files
def _uniform_file(team: Team) -> str:
    """A policy file spelling out uniform play: every state, each available action 1/k."""
    lines = []
    for s, state in enumerate(team.states):
        acts = [team.actions[a] for a in np.flatnonzero(team.available[s])]
        lines.append(f"{state}: {{{', '.join(f'{a}: {1 / len(acts)!r}' for a in acts)}}}")
    return "\n".join(lines) + "\n"


def _first_action(team: Team) -> tuple[dict[str, str], np.ndarray]:
    """Each state's first available action, as a mapping and as an ``(S, A)`` local policy."""
    pol, mat = {}, np.zeros(team.available.shape)
    for s, state in enumerate(team.states):
        a = int(np.flatnonzero(team.available[s])[0])
        pol[state], mat[s, a] = team.actions[a], 1.0
    return pol, mat


@pytest.fixture(scope="module")
def shipped(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Path]:
    """``shipped(name)``: games/<name>.yaml solved at resolution 2 into a results file (once;
    the solution only names the game to ``evaluate`` here)."""
    base = tmp_path_factory.mktemp("shipped")
    done: dict[str, Path] = {}

    def make(name: str) -> Path:
        if name not in done:
            game = load_game(GAMES / f"{name}.yaml")
            loose: dict[str, Any] = {"tolerance": 1e-3} if game.horizon is None else {}
            done[name] = api.write_solution(api.solve(game, resolution=2, **loose),
                                            base / f"{name}.h5", game)  # fmt: skip
        return done[name]

    return make


@pytest.mark.parametrize("name", sorted(f.stem for f in FINITE_GAMES))
def test_policy_files_of_every_shipped_game(name: str, shipped: Callable[[str], Path],
                                            tmp_path: Path) -> None:  # fmt: skip
    game = load_game(GAMES / f"{name}.yaml")
    files = {}
    for team in (game.blue, game.red):
        files[team.name] = tmp_path / f"{team.name}.yaml"
        files[team.name].write_text(_uniform_file(team))
        # the file reads back as uniform play, per state in its own sub-population's slots
        pol = load_policy_file(files[team.name], team, game.horizon)
        assert np.allclose(pol, team.uniform_local()[None], rtol=0, atol=1e-15)
    n = "5"  # two_kinds: 3 Blue agents (fast 1, slow 2), 2 Red
    common = ("--n", n, "--exact", "--json")
    code, out, err = invoke("evaluate", shipped(name), *common, "--blue", "uniform",
                            "--red", "uniform")  # fmt: skip
    assert code == 0, err
    want = json.loads(out)["mean"]
    as_files = ("--blue", f"policy:{files['blue']}", "--red", f"policy:{files['red']}")
    code, out, err = invoke("evaluate", shipped(name), *common, *as_files)
    assert code == 0, err
    assert json.loads(out)["mean"] == pytest.approx(want, abs=1e-12)
    # the API's mapping form, first actions against the same as fixed (S, A) policies
    sol, g = api.read_solution(shipped(name))
    (bp, bm), (rp, rm) = _first_action(g.blue), _first_action(g.red)
    steps = 1 if g.horizon is None else g.horizon
    fixed = [FixedStrategy(side, side, np.broadcast_to(m, (steps, *m.shape)).copy(),
                           stationary=g.horizon is None)
             for side, m in (("blue", bm), ("red", rm))]  # fmt: skip
    a = api.evaluate(g, sol, n=5, blue=bp, red=rp, exact=True)
    b = api.evaluate(g, sol, n=5, blue=fixed[0], red=fixed[1], exact=True)
    assert a.mean == pytest.approx(b.mean, abs=1e-12)


def test_two_kinds_names_resolve_within_each_sub_population(tmp_path: Path) -> None:
    game = load_game(GAMES / "two_kinds.yaml")
    f = tmp_path / "p.yaml"
    f.write_text("f1: u1\nf2: u2\ns1: u2\ns2: {u1: 0.25, u2: 0.75}\n")
    pol = load_policy_file(f, game.blue, game.horizon)[0]
    # slots: fast's u1, u2 are 0, 1; slow's are 2, 3
    assert pol.tolist() == [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1], [0, 0, 0.25, 0.75]]
    f.write_text("f1: u1\nf2: u2\ns1: u3\ns2: u1\n")
    with pytest.raises(UserError, match=r"s1\.u3: not a blue\.slow action \(actions: u1, u2\)"):
        load_policy_file(f, game.blue, game.horizon)


# --------------------------------------------------------------------------- 4. bounded work
ONE_ACTION = """\
format: 1
name: one_action
horizon: 2
rho: 0.6
blue:
  states: [x1, x2]
  actions: [u1]
  initial: {x1: 0.96, x2: 0.04}
  kernel:
    x1: {u1: {x1: "0.5*(1 + 0.2*nu[y1])", x2: "0.5*(1 - 0.2*nu[y1])"}}
    x2: {u1: {x1: "0.5*(1 - 0.2*nu[y2])", x2: "0.5*(1 + 0.2*nu[y2])"}}
red:
  states: [y1, y2]
  actions: [v1]
  initial: {y1: 0.04, y2: 0.96}
  kernel:
    y1: {v1: {y1: "0.5*(1 + 0.2*mu[x1])", y2: "0.5*(1 - 0.2*mu[x1])"}}
    y2: {v1: {y1: "0.5*(1 - 0.2*mu[x2])", y2: "0.5*(1 + 0.2*mu[x2])"}}
reward: {default: 0, 2: "mu[x2]"}
"""


@pytest.mark.parametrize("game", ["example1_discounted", "one_action", "two_node"])
def test_finite_at_large_n_refuses_with_the_estimate(game: str, tmp_path: Path) -> None:
    # One count state's next states are the pairs of its teams' supports: 600,001 x 400,001
    # at N = 10^6, which used to be listed (1.75 TiB) before the state or memory limits.
    path = GAMES / f"{game}.yaml"
    if game == "one_action":
        path = tmp_path / "one_action.yaml"
        path.write_text(ONE_ACTION)
    code, _, err = invoke("finite", path, "--n", "1000000")
    assert code == 2, err
    line = _one_line(err)
    assert "joint count states" in line and ("limit" in line or "memory" in line), line


def test_finite_tolerance_below_float64_is_refused_up_front() -> None:
    code, _, err = invoke("finite", GAMES / "example1_discounted.yaml", "--n", "6",
                          "--tolerance", "1e-20")  # fmt: skip
    assert code == 2
    assert "below what float64 rounding certifies" in _one_line(err)
    # the same rule as solve's: its least tolerance is accepted and certified
    code, out, err = invoke("finite", GAMES / "example1_discounted.yaml", "--n", "6",
                            "--tolerance", "2e-12", "--json")  # fmt: skip
    assert code == 0, err
    assert json.loads(out)["error_bound"] <= 2e-12


def test_monte_carlo_step_limit_holds_for_few_episodes(
    monkeypatch: pytest.MonkeyPatch, shipped: Callable[[str], Path]
) -> None:
    # gamma = 0.999999 cuts episodes at about 3.5e7 steps; each step costs at least
    # STEP_EPISODES episode-steps, so even 2 episodes are ~7e10: refused before any step.
    slow = compile_game(
        (GAMES / "example1_discounted.yaml").read_text().replace("discount: 0.9",
                                                                 "discount: 0.999999"),
        "slow.yaml")  # fmt: skip
    from mftg_cli.cli import evaluate as cli_evaluate

    sol, _ = api.read_solution(shipped("example1_discounted"))
    monkeypatch.setattr(cli_evaluate, "_read_result", lambda path: (sol, slow))
    code, _, err = invoke("evaluate", shipped("example1_discounted"), "--n", "10",
                          "--episodes", "2")  # fmt: skip
    assert code == 2
    line = _one_line(err)
    assert "34,538,760 steps" in line and "above the limit of 1e+09" in line, line
    # finite horizons: T * max(episodes, STEP_EPISODES)
    game = load_game(GAMES / "example1.yaml")
    check_episodes(game, 10)
    with pytest.raises(ResourceError, match="an episode has 600,000 steps"):
        check_episodes(dataclasses.replace(game, horizon=600_000), 2)
    check_episodes(dataclasses.replace(game, horizon=10**9 // STEP_EPISODES), 2)  # at the limit


def _stdin_run(arg: str) -> subprocess.CompletedProcess[str]:
    text = (GAMES / "example1.yaml").read_text()
    return subprocess.run([*MFTG, "finite", arg, "--n", "6", "--json"], input=text,
                          capture_output=True, text=True, timeout=300, cwd=ROOT)  # fmt: skip


@pytest.mark.parametrize("arg", ["-", "/dev/stdin"])
def test_finite_reads_a_game_from_a_pipe(arg: str) -> None:
    r = _stdin_run(arg)
    assert r.returncode == 0, r.stderr
    want = api.finite_value(GAMES / "example1.yaml", n=6)
    assert json.loads(r.stdout)["value"] == pytest.approx(want.value, abs=1e-15)

