"""`mftg solve --policies full|targets|none`: what the file keeps, what readers see, and the
memory estimate following the choice."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
from typer.testing import CliRunner

from mftg_cli.cli import app
from mftg_cli.coordinator.solver import memory_estimate
from mftg_cli.game.compile import load_game
from mftg_cli.runtime.results_file import read_solution

GAMES = Path(__file__).resolve().parents[1] / "games"


def _datasets(path: Path) -> set[str]:
    names: set[str] = set()
    with h5py.File(path) as f:
        f.visit(lambda n: names.add(n) if isinstance(f[n], h5py.Dataset) else None)
    return names


def test_policies_modes_keep_what_they_say(tmp_path: Path) -> None:
    """The value tables are the same bit for bit in every mode; `targets` drops the local
    policies, `none` the policy group; options, --json, read_solution and inspect say so; and
    evaluate and gap run on a value-only file."""
    runner = CliRunner()
    game = GAMES / "example2.yaml"
    files = {}
    for mode in ("full", "targets", "none"):
        out = tmp_path / f"{mode}.h5"
        r = runner.invoke(app, ["solve", str(game), "-r", "12", "-o", str(out), "--json",
                                "--policies", mode])  # fmt: skip
        assert r.exit_code == 0, r.output
        assert json.loads(r.stdout)["policies"] == mode
        files[mode] = out
    full, targets, none = (_datasets(files[m]) for m in ("full", "targets", "none"))
    assert {n for n in full if n.endswith("/local")} and not any(
        n.startswith("policies") for n in none
    )
    assert targets == {n for n in full if not n.endswith("/local")}
    assert none == {n for n in full if not n.startswith("policies")}
    with (
        h5py.File(files["full"]) as a,
        h5py.File(files["none"]) as b,
        h5py.File(files["targets"]) as c,
    ):
        for n in ("values/lower", "values/upper"):
            np.testing.assert_array_equal(a[n][()], b[n][()])
            np.testing.assert_array_equal(a[n][()], c[n][()])
        np.testing.assert_array_equal(a["policies/blue_maxmin/target"][()],
                                      c["policies/blue_maxmin/target"][()])  # fmt: skip
        assert json.loads(b.attrs["options"])["policies"] == "none"
    sol_t, _ = read_solution(files["targets"])
    assert sol_t.policies and all(p.local is None for p in sol_t.policies.values())
    sol_n, _ = read_solution(files["none"])
    assert sol_n.policies == {}
    r = runner.invoke(app, ["inspect", str(files["none"])])
    assert r.exit_code == 0, r.output
    assert "value tables only" in r.stdout
    r = runner.invoke(app, ["inspect", str(files["targets"])])
    assert r.exit_code == 0 and "no /policies/*/local" in r.stdout, r.output
    for args in (["evaluate", str(files["none"]), "--n", "10", "--episodes", "50", "--json"],
                 ["gap", str(files["none"]), "--n", "4", "--json"]):  # fmt: skip
        r = runner.invoke(app, args)
        assert r.exit_code == 0, r.output


def test_memory_estimate_follows_the_policies_kept() -> None:
    """The estimate drops by exactly the policy tables not kept: 8 bytes per number, four tables
    of T x G_mu x G_nu targets (and local policies for `full`)."""
    game = load_game(GAMES / "example2.yaml")
    R = 40
    full, tg, none = (memory_estimate(game, R, R, policies=m) for m in ("full", "targets", "none"))
    X, U, Y, V = game.blue.n_states, game.blue.n_actions, game.red.n_states, game.red.n_actions
    cells = game.horizon * (R + 1) * (R + 1)
    assert full - tg == 2 * cells * 8 * (X * U + Y * V)
    assert tg - none == 2 * cells * 8 * (X + Y)
