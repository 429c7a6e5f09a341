"""Issue 27 (trust, round 4), the game layer: sub-population shares as names of expressions
(``share_<team>_<sub-population>``) and what a sweep of a share says; messages that name every
place mentioning ``t`` in a stationary game; a misspelt key reported once, with a did-you-mean."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mftg_cli.errors import GameError
from mftg_cli.game.compile import compile_game, constants_read, load_game, sample_mean_fields
from mftg_cli.game.expressions import Scope
from mftg_cli.runtime import variants

from .conftest import BASE_GAME, GAMES_DIR, invoke

TWO_KINDS = GAMES_DIR / "two_kinds.yaml"
SHARE_KEYS = ("blue.populations.fast.share", "blue.populations.slow.share")
#: two_kinds as it was written before the share names: the shares repeated as literals
LITERAL = (
    TWO_KINDS.read_text(encoding="utf-8")
    .replace("share_blue_fast*", "0.3*")
    .replace("share_blue_slow*", "0.7*")
)


def problems(text: str) -> list[str]:
    """The problem lines of a game text that must not load, without the ``<string>:`` head."""
    with pytest.raises(GameError) as e:
        compile_game(text)
    return [p.removeprefix("<string>:") for p in str(e.value).splitlines()]


# ------------------------------------------------------------------------ shares as names


def test_two_kinds_reads_the_shares_and_means_what_the_literals_meant() -> None:
    text = TWO_KINDS.read_text(encoding="utf-8")
    assert "share_blue_fast*mu[f1] + share_blue_slow*mu[s1]" in text and "0.3*mu" not in text
    new, old = load_game(TWO_KINDS), compile_game(LITERAL)
    mu, nu = sample_mean_fields((2, 2), 2)
    # bit for bit: share_blue_fast is the float 0.3 of `share: 0.3`, the literal's value
    for t in range(2):
        for a, b in ((new.blue, old.blue), (new.red, old.red)):
            assert np.array_equal(a.kernel(t, mu, nu), b.kernel(t, mu, nu))
    for t in range(3):
        assert np.array_equal(new.reward_fn(t, mu, nu), old.reward_fn(t, mu, nu))
    assert constants_read(text) == {"share_blue_fast", "share_blue_slow"}
    assert constants_read(LITERAL) == frozenset()


def test_a_share_name_is_its_share_and_a_constant() -> None:
    text = TWO_KINDS.read_text(encoding="utf-8").replace(
        "share: 0.3", "share: 0.25").replace("share: 0.7", "share: 0.75")  # fmt: skip
    game = compile_game(text)
    mu, nu = sample_mean_fields((2, 2), 2)
    m2 = 0.25 * mu[:, 1] + 0.75 * mu[:, 3]  # mu = [f1, f2, s1, s2]
    assert np.allclose(game.reward_fn(2, mu, nu), m2, rtol=0, atol=1e-15)  # rounding only
    # a share is a constant: an expression of shares alone depends on no mean field
    scope = Scope(["f1", "f2"], ["y1"], {"share_blue_fast": 0.25})
    e = scope.compile("share_blue_fast * 2")
    assert e.is_constant and e.constants == {"share_blue_fast"}
    assert scope.evaluate(e, mu[:3, :2], nu[:3, :1], 0, 0.5).tolist() == [0.5, 0.5, 0.5]
    d = scope.define("half", "share_blue_fast / 2")
    assert scope.compile("half + mu[f1]").constants == {"share_blue_fast"} == d.constants


def test_a_define_named_like_a_share_is_refused_at_its_line() -> None:
    text = TWO_KINDS.read_text(encoding="utf-8").replace(
        "define:\n", 'define:\n  share_blue_fast: "0.5"\n')  # fmt: skip
    lines = problems(text)
    assert len(lines) == 1, lines
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "share_blue_fast: " in s)
    assert lines[0].startswith(
        f"{line}: define.share_blue_fast: 'share_blue_fast' is already the name of the share of "
        "sub-population blue.fast (blue.populations.fast.share)"
    ), lines


def test_share_names_exist_only_for_sub_populations() -> None:
    # a team written without populations: has no share names (a plain game is unchanged)
    text = BASE_GAME.replace('2: "mu[x2]"', '2: "share_blue_x + mu[x2]"')
    (line,) = problems(text)
    assert "unknown name 'share_blue_x'" in line
    # and a plain game may still use such a define name
    ok = BASE_GAME.replace("define:\n", 'define:\n  share_blue_x: "0.5"\n')
    assert compile_game(ok).name == "base"


def test_validate_lists_the_share_names() -> None:
    code, out, _ = invoke("validate", TWO_KINDS)
    assert code == 0
    assert "  shares in expressions: share_blue_fast = 0.3, share_blue_slow = 0.7" in out


def test_sweep_notes_a_share_no_expression_reads(tmp_path: Path) -> None:
    literal = tmp_path / "literal.yaml"
    literal.write_text(LITERAL, encoding="utf-8")
    sets = [f"{SHARE_KEYS[0]}=0.3,0.5", f"{SHARE_KEYS[1]}=0.7,0.5"]
    notes = variants.plan_sweep(literal, sets, zip_axes=True).notes
    assert [n.split(":")[0] for n in notes] == [f"--set {k}" for k in SHARE_KEYS]
    assert "no kernel or reward expression reads share_blue_fast" in notes[0]
    assert "only the sizes a finite population is split into change" in notes[0]
    assert variants.plan_sweep(TWO_KINDS, sets, zip_axes=True).notes == []
    assert variants.plan_sweep(TWO_KINDS, ["rho=0.5"]).notes == []  # not a share


def _sweep(text: str, out: Path) -> tuple[list[dict[str, Any]], str]:
    """Both shares swept together (zipped), the file's resolution made 4 (small and quick)."""
    old = "resolution: {blue: {fast: 40, slow: 40}, red: 100}"
    assert text.count(old) == 1
    out.mkdir()
    game = out / "game.yaml"
    game.write_text(text.replace(old, "resolution: 4"), encoding="utf-8")
    code, so, se = invoke(
        "sweep", game, "--set", f"{SHARE_KEYS[0]}=0.3,0.6", "--set", f"{SHARE_KEYS[1]}=0.7,0.4",
        "--zip", "--jobs", "1", "-o", out / "sweep", "--json",
    )  # fmt: skip
    assert code == 0, se
    rows = [r for r in json.loads(so)["rows"] if r["run"] == "current"]
    assert [r["status"] for r in rows] == ["ok", "ok"], rows
    return rows, se


def test_a_share_that_is_read_changes_the_values(tmp_path: Path) -> None:
    rows, err = _sweep(TWO_KINDS.read_text(encoding="utf-8"), tmp_path / "read")
    assert "no kernel or reward expression reads" not in err
    low = [r["lower_value"] for r in rows]
    # the reward is the team's share at node 2 at t = 2, 0.3 mu[f2] + 0.7 mu[s2] against
    # 0.6 mu[f2] + 0.4 mu[s2]: the values differ by far more than rounding
    assert abs(low[0] - low[1]) > 1e-3, low
    # the shares written as literals: the same dynamics for both, and the note says so
    rows, err = _sweep(LITERAL, tmp_path / "lit")
    assert "no kernel or reward expression reads share_blue_fast" in " ".join(err.split())
    assert rows[0]["lower_value"] == rows[1]["lower_value"]
    assert rows[0]["upper_value"] == rows[1]["upper_value"]


# ------------------------------------------------------------- every place mentioning t

STATIONARY = BASE_GAME.replace("horizon: 2", "horizon: infinite\ndiscount: 0.9").replace(
    'default: 0\n  2: "mu[x2]"', 'default: "mu[x2]"'
)


def test_stationary_base_loads() -> None:
    assert compile_game(STATIONARY).horizon is None


def test_every_place_that_writes_t_is_named() -> None:
    text = (
        STATIONARY.replace(
            'define:\n  adv: "rho*mu[x1] - (1-rho)*nu[y1]"',
            'define:\n  d: "0*t"\n  d2: "d + 0*t"\n  adv: "rho*mu[x1] - (1-rho)*nu[y1] + d"',
        )
        .replace('u1: {x1: "0.5*(1 + adv)", x2: "0.5*(1 - adv)"}',
                 'u1: {x1: "0.5*(1 + adv) + 0*t", x2: "0.5*(1 - adv)"}')
        .replace('default: "mu[x2]"', 'default: "mu[x2] + d2 + 0*t"')
    )  # fmt: skip
    lines = problems(text)
    rows = text.splitlines()

    def at(fragment: str) -> int:
        return next(i for i, s in enumerate(rows, 1) if fragment in s)

    want = [
        (at('d: "0*t"'), "define.d"),
        (at("d2: "), "define.d2"),
        (at('x1: "0.5*(1 + adv) + 0*t"'), "blue.kernel.x1.u1.x1"),
        (at("default: "), "reward.default"),
    ]
    assert [tuple(s.split(": ")[:2]) for s in lines] == [(str(n), k) for n, k in want], lines
    assert all("mentions t, but a game with horizon: infinite is stationary" in s for s in lines)
    # adv reads t only through d: not repeated (d's line is the one to fix)
    assert not any("define.adv" in s for s in lines)


# ------------------------------------------------------------------ misspelt keys


@pytest.mark.parametrize(
    ("old", "new", "key", "guess"),
    [
        ("  populations:", "  population:", "blue.population", "populations"),
        ("horizon: 2", "horizn: 2", "horizn", "horizon"),
        ("blue:\n", "blu:\n", "blu", "blue"),
        ("rho: 0.6", "Rho: 0.6", "Rho", "rho"),
        ("reward:\n", "rewards:\n", "rewards", "reward"),
        ("      share: 0.3", "      shares: 0.3", "blue.populations.fast.shares", "share"),
        ("  states: [y1, y2]", "  state: [y1, y2]", "red.state", "states"),
        ("  kernel:\n    y1:", "  kernal:\n    y1:", "red.kernal", "kernel"),
        ("      states: [s1, s2]", "      State: [s1, s2]", "blue.populations.slow.State",
         "states"),
        ("solver:", "solvr:", "solvr", "solver"),
    ],
)  # fmt: skip
def test_a_misspelt_key_is_one_line_with_a_did_you_mean(
    old: str, new: str, key: str, guess: str
) -> None:
    base = TWO_KINDS.read_text(encoding="utf-8")
    assert base.count(old) == 1, old
    text = base.replace(old, new)
    lines = problems(text)
    assert len(lines) == 1, lines
    first = new.strip().splitlines()[0]
    line = next(i for i, s in enumerate(text.splitlines(), 1) if first in s)
    assert lines[0].startswith(f"{line}: {key}: unknown key; did you mean {guess}? "), lines
    assert "required key is missing" not in lines[0]


def test_unknown_team_key_lists_populations() -> None:
    text = BASE_GAME.replace("  actions: [v1]", "  actions: [v1]\n  colour: red")
    (line,) = problems(text)
    assert line.endswith(
        "red.colour: unknown key (allowed here: populations, states, actions, initial, kernel)"
    ), line


def test_an_unrelated_unknown_key_keeps_the_missing_lines() -> None:
    # no close match: both problems are real and both are said
    text = TWO_KINDS.read_text(encoding="utf-8").replace("red:\n", "zzz:\n")
    lines = problems(text)
    assert len(lines) == 2, lines
    assert any("red: required key is missing" in s for s in lines)
    assert any("zzz: unknown key (allowed here:" in s and "did you mean" not in s for s in lines)


def test_a_misspelt_reward_default() -> None:
    text = BASE_GAME.replace("  default: 0", "  defualt: 0")
    (line,) = problems(text)
    assert "reward.defualt: not a time step; did you mean default? (keys: 0..2 or default)" in line


def test_validate_cli_exit_2_one_line(write_game: Callable[..., Path]) -> None:
    path = write_game(
        TWO_KINDS.read_text(encoding="utf-8").replace("  populations:", "  population:")
    )
    code, out, err = invoke("validate", path)
    assert code == 2
    text = (out + err).strip().splitlines()
    assert len(text) == 1 and "blue.population: unknown key; did you mean populations?" in text[0]


def test_a_share_key_without_populations_says_where_it_is() -> None:
    code, _, err = invoke("sweep", TWO_KINDS, "--set", "blue.fast.share=0.3")
    assert code == 2
    assert " ".join(err.split()).endswith(
        "has no 'fast' (it has populations); write blue.populations.fast.share"
    ), err


def test_a_misspelt_sub_population_in_solver_resolution_is_one_line() -> None:
    text = TWO_KINDS.read_text(encoding="utf-8").replace(
        "{fast: 40, slow: 40}", "{fsat: 40, slow: 40}"
    )
    (line,) = problems(text)
    assert line.endswith(
        "solver.resolution.blue.fsat: 'fsat' is not a sub-population of blue; did you mean fast? "
        "(fast, slow)"
    ), line
    # a name that misspells nothing: both problems are said
    text = TWO_KINDS.read_text(encoding="utf-8").replace(
        "{fast: 40, slow: 40}", "{zzz: 40, slow: 40}"
    )
    lines = problems(text)
    assert len(lines) == 2 and "no resolution for fast" in lines[1], lines
