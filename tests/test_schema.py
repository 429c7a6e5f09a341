"""The game-file layer's validation: every problem found, each one line FILE:LINE: key.path: msg."""

from __future__ import annotations

import re

import numpy as np
import pytest

from mftg_cli.errors import GameError
from mftg_cli.game.compile import compile_game

PATH = "g.yaml"
LINE_FORMAT = re.compile(r"^g\.yaml:\d+: \S.*$")


def problems(text: str) -> list[str]:
    with pytest.raises(GameError) as info:
        compile_game(text, PATH)
    for p in info.value.problems:
        assert LINE_FORMAT.match(p) and "\n" not in p, p
    return info.value.problems


def line_of(text: str, fragment: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if fragment in line)


def mutate(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def test_base_game_compiles(base_game: str) -> None:
    g = compile_game(base_game, PATH)
    assert (g.name, g.horizon, g.rho, g.source_path, g.source_text) == (
        "base",
        2,
        0.5,
        PATH,
        base_game,
    )
    assert g.blue.available.tolist() == [[True, True], [True, False]]
    assert g.red.available.tolist() == [[True], [True]]
    assert g.blue.uses_mu and g.blue.uses_nu and not g.blue.uses_t
    assert not (g.red.uses_mu or g.red.uses_nu or g.red.uses_t)
    assert g.default_resolution is None
    assert g.blue.initial is not None
    np.testing.assert_allclose(g.blue.initial, np.array([0.5, 0.5]))


def test_all_problems_are_reported_in_file_order(base_game: str) -> None:
    text = mutate(base_game, "rho: 0.5", "rho: 1.5")
    text = mutate(text, "  actions: [u1, u2]", "  actions: [u1, u2]\n  colour: blue")
    text = mutate(text, "horizon: 2\n", "")
    got = problems(text)
    assert got == [
        "g.yaml:1: horizon: required key is missing",
        "g.yaml:2: rho: should be less than 1 (got 1.5)",
        "g.yaml:8: blue.colour: unknown key (allowed here: populations, states, actions, "
        "initial, kernel)",
    ]


def test_cross_field_problems_are_all_reported(base_game: str) -> None:
    text = mutate(base_game, "u2: {x2: 1}", "u3: {x3: 1}")
    text = mutate(text, "states: [y1, y2]", "states: [y1, y2, y1]")
    text = mutate(text, "    x2:\n      u1: {x2: 1}\n", "    x2: {}\n")
    text = mutate(text, '  2: "mu[x2]"', '  3: "mu[x2]"')
    got = problems(text)
    assert any(":13: blue.kernel.x1.u3: 'u3' is not a blue action (u1, u2)" in p for p in got)
    assert any(":13: blue.kernel.x1.u3.x3: 'x3' is not a blue state (x1, x2)" in p for p in got)
    assert any(
        ":14: blue.kernel.x2: state 'x2' needs at least one available action" in p for p in got
    )
    assert any(":16: red.states[2]: 'y1' is listed twice" in p for p in got)
    assert any(":24: reward.3: time step 3 is outside 0..2" in p for p in got)
    assert len(got) == 5


def test_state_without_kernel_entry(base_game: str) -> None:
    text = mutate(base_game, "    x2:\n      u1: {x2: 1}\n", "")
    assert problems(text) == [
        f"g.yaml:{line_of(text, '  kernel:')}: blue.kernel.x2: state 'x2' has no entry "
        "(list its actions)"
    ]


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("name: base", "name: 'two words'", "1: name: 'two words' is not a short name"),
        ("horizon: 2", "horizon: 0", "2: horizon: should be greater than or equal to 1 (got 0)"),
        ("horizon: 2", "horizon: 2.5",
         "2: horizon: should be a valid integer or 'infinite' (got 2.5)"),
        ("horizon: 2", "horizon: true",
         "2: horizon: should be a valid integer or 'infinite' (got True)"),
        ("rho: 0.5", "rho: 0", "3: rho: should be greater than 0 (got 0)"),
        ("rho: 0.5", "rho: 1", "3: rho: should be less than 1 (got 1)"),
        ("rho: 0.5", "rho: '0.5'", "3: rho: should be a valid number (got '0.5')"),
        ("name: base", "name: base\nformat: 2", "2: format: should be 1 (got 2)"),
        ("  states: [x1, x2]", "  states: [x1, 2]", "7: blue.states[1]: should be a valid string"),
        ("  states: [x1, x2]", "  states: [x1, x-2]", "7: blue.states[1]: 'x-2' is not a name"),
        ("  states: [x1, x2]", "  states: [x1, if]", "7: blue.states[1]: 'if' is a Python keyword"),
        ("  actions: [u1, u2]", "  actions: []", "8: blue.actions: should list at least one name"),
        ("{x1: 0.5, x2: 0.5}", "{x1: 0.5, x2: 0.6}", "9: blue.initial: sums to 1.1, not 1"),
        ("{x1: 0.5, x2: 0.5}", "{x1: 1.5, x2: -0.5}", "9: blue.initial.x2: is negative (-0.5)"),
        (
            "{x1: 0.5, x2: 0.5}",
            "{x1: 0.5, x3: 0.5}",
            "9: blue.initial.x3: 'x3' is not a blue state",
        ),
        ("u2: {x2: 1}", "u2: {x2: true}", "13: blue.kernel.x1.u2.x2: should be a number or an"),
        ("u2: {x2: 1}", "u2:", "13: blue.kernel.x1.u2: should be a mapping (got nothing)"),
        (
            "u2: {x2: 1}",
            "u2: {x2: 1, x2: 0}",
            "13: blue.kernel.x1.u2.x2: duplicate key (first given",
        ),
        (
            "  default: 0",
            "  default: [0]",
            "24: reward.default: should be a number or an expression",
        ),
        ("  default: 0\n", "", "23: reward: no expression for t = 0, 1: add 'default'"),
        ('  2: "mu[x2]"', "  soon: 1", "25: reward.soon: not a time step (keys: 0..2 or default)"),
        ("  adv:", "  rho:", "5: define.rho: 'rho' is a built-in name"),
        ("  adv:", "  'a b':", "5: define.a b: key 'a b' is not a name"),
    ],
)
def test_schema_problem(base_game: str, old: str, new: str, expected: str) -> None:
    got = problems(mutate(base_game, old, new))
    assert any(p.startswith(f"g.yaml:{expected}") for p in got), got


def test_missing_team(base_game: str) -> None:
    start = base_game.index("red:")
    text = base_game[:start] + base_game[base_game.index("reward:") :]
    assert problems(text) == ["g.yaml:1: red: required key is missing"]


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        (
            '"0.5*(1 - adv)"',
            '"0.5*(1 - adv2)"',
            "12: blue.kernel.x1.u1.x2: expression \"0.5*(1 - adv2)\": unknown name 'adv2'",
        ),
        (
            '"rho*mu[x1] - (1-rho)*nu[y1]"',
            '"mu[y1]"',
            "5: define.adv: expression \"mu[y1]\": 'y1' in mu[y1] is not a Blue state (x1, x2)",
        ),
        (
            '  2: "mu[x2]"',
            '  2: "mu[x2].real"',
            '25: reward.2: expression "mu[x2].real": attribute access',
        ),
        (
            'reward:\n  default: 0\n  2: "mu[x2]"',
            'reward: "exec(1)"',
            "23: reward: expression \"exec(1)\": calling 'exec' is not allowed",
        ),
    ],
)
def test_expression_problem(base_game: str, old: str, new: str, expected: str) -> None:
    got = problems(mutate(base_game, old, new))
    assert any(p.startswith(f"g.yaml:{expected}") for p in got), got


def test_broken_define_is_reported_once(base_game: str) -> None:
    # The define is wrong; the two kernel entries using it must not add misleading problems.
    got = problems(mutate(base_game, '"rho*mu[x1] - (1-rho)*nu[y1]"', '"rho*mu[x1] -"'))
    assert (
        len(got) == 1
        and got[0].startswith("g.yaml:5: define.adv: expression")
        and "syntax" in got[0]
    )


def test_non_finite_expression_names_place_t_and_mean_fields(base_game: str) -> None:
    text = mutate(base_game, '  2: "mu[x2]"', '  2: "log(mu[x2])"')
    assert problems(text) == [
        'g.yaml:25: reward.2: expression "log(mu[x2])" is -inf at t=2, mu=[1, 0], nu=[1, 0]'
    ]
    text = mutate(base_game, '"rho*mu[x1] - (1-rho)*nu[y1]"', '"1/(mu[x1] - nu[y1])"')
    got = problems(text)
    assert len(got) == 2 and all("(define adv is not finite there)" in p for p in got), got
    assert got[0].startswith('g.yaml:12: blue.kernel.x1.u1.x1: expression "0.5*(1 + adv)" is')


def test_kernel_violations_name_team_state_action_t_and_mean_fields(base_game: str) -> None:
    text = mutate(
        base_game,
        "y2: {v1: {y1: 0.5, y2: 0.5}}",
        'y2: {v1: {y1: "where(t == 1, 0.7, 0.5)", y2: 0.5}}',
    )
    text = mutate(text, '"0.5*(1 - adv)"', '"0.5*(1 - adv) - 0.1*mu[x2]"')
    assert problems(text) == [
        "g.yaml:12: blue.kernel.x1.u1: row sums to 0.9, not 1 at t=0, mu=[0, 1], nu=[1, 0]",
        "g.yaml:22: red.kernel.y2.v1: row sums to 1.2, not 1 at t=1, mu=[1, 0], nu=[1, 0]",
    ]


def test_negative_entry_somewhere_in_the_simplex_only(base_game: str) -> None:
    # Fine at the centre, negative only near mu(x1) = 0: the sample's vertices must catch it.
    text = mutate(
        base_game, '"0.5*(1 + adv)", x2: "0.5*(1 - adv)"', '"mu[x1] - 0.2", x2: "1.2 - mu[x1]"'
    )
    assert problems(text) == [
        "g.yaml:12: blue.kernel.x1.u1: row has a negative entry x1=-0.2 "
        "at t=0, mu=[0, 1], nu=[1, 0]"
    ]


def test_yaml_12_booleans_and_exponent_floats(base_game: str) -> None:
    text = mutate(base_game, "rho: 0.5", "rho: 5e-1")
    text = text.replace("y1", "on").replace("y2", "off")  # YAML 1.1 would read these as booleans
    g = compile_game(text, PATH)
    assert g.rho == 0.5 and g.red.states == ("on", "off")


def test_optional_parts_and_degenerate_team(base_game: str) -> None:
    text = mutate(base_game, "  initial: {x1: 0.5, x2: 0.5}\n", "")
    start, end = text.index("red:"), text.index("reward:")
    text = (
        text[:start]
        + "red:\n  states: [y]\n  actions: [v]\n  kernel: {y: {v: {y: 1}}}\n"
        + text[end:]
    )
    text = text.replace("nu[y1]", "nu[y]").replace('  2: "mu[x2]"', '  "2": "mu[x2]"')
    text += "solver: {resolution: {blue: 7, red: 1}}\ndescription: |\n  first line\n  second\n"
    g = compile_game(text, PATH)
    assert g.blue.initial is None and g.red.n_states == 1 and g.red.pure_policies.shape == (1, 1)
    assert g.default_resolution == (7, 1) and g.description == "first line\nsecond"
    np.testing.assert_allclose(g.reward(2, np.array([[0.25, 0.75]]), np.array([[1.0]])), [0.75])


def test_initial_sum_tolerance_and_missing_states_are_zero(base_game: str) -> None:
    ok = compile_game(mutate(base_game, "{x1: 0.5, x2: 0.5}", "{x1: 0.5, x2: 0.5000000001}"), PATH)
    assert ok.blue.initial is not None
    g = compile_game(mutate(base_game, "{x1: 0.5, x2: 0.5}", "{x1: 1}"), PATH)
    np.testing.assert_array_equal(g.blue.initial, [1.0, 0.0])
    assert problems(mutate(base_game, "{x1: 0.5, x2: 0.5}", "{x1: 0.5, x2: 0.50000001}"))


def test_resolution_forms(base_game: str) -> None:
    assert compile_game(base_game + "solver: {resolution: 9}\n", PATH).default_resolution == (9, 9)
    for bad in ("0", "2.5", "{blue: 3}", "{blue: 3, red: 0}", "{blue: 3, red: 2, green: 1}"):
        got = problems(base_game + f"solver: {{resolution: {bad}}}\n")
        assert all(p.startswith("g.yaml:26: solver.resolution") for p in got), got


def test_yaml_syntax_error_and_empty_and_non_mapping() -> None:
    assert problems("name: a\nblue: [x1, x2\n")[0].startswith("g.yaml:3: YAML syntax error:")
    assert (
        problems("")[0] == "g.yaml:1: the file is empty (a game is a mapping: docs/game-format.md)"
    )
    assert problems("# only a comment\n")[0].startswith("g.yaml:1: the file is empty")
    assert problems("- a\n- b\n")[0].startswith("g.yaml:1: the top level must be a mapping")
