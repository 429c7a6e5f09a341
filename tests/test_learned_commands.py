"""The commands on a learned results file (issue 29): evaluate, gap, plot (trajectory, training),
inspect, sweep's refusal, the API, and a tampered file.

No JAX training: the solution is built by hand (random hidden weights, a random output layer so
that the policies are not uniform, a synthetic training curve) on example 1 (two states per
team) and certified at resolution 20 (well under a second; the default R = 500 takes seconds).

References, each independent of the code under test:

- ``evaluate --exact``: a brute-force expectation written here, enumerating every agent's next
  state one agent at a time (not the engine's count convolution) for N1 = N2 = 2;
- the trajectory's value at t = 0: a forward pass of ``sol.local_policies`` through the plain
  mean-field dynamics ``mu'_x' = sum_{x,u} mu_x pi[x, u] F[x, u, x']`` (the game's kernel), the
  rewards summed;
- ``gap``'s reference: the stored certificate's guaranteed value (the file's JSON, read with h5py);
- ``mftg.certify``: the certificate stored when the file was written, at the same resolution.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

import mftg_cli as mftg
from mftg_cli.game.compile import load_game
from mftg_cli.game.compiled import CompiledGame
from mftg_cli.learned.policy import Architecture, init_params
from mftg_cli.learned.solution import CURVE_COLUMNS, LearnedSolution
from mftg_cli.plots.common import layout_problems
from mftg_cli.runtime.learning import certify_learned
from mftg_cli.runtime.results_file import write_learned_solution
from tests.conftest import GAMES_DIR, invoke

#: the certificates' grid resolution (both teams): fast, and what the checks below redo
RES = 20
#: the synthetic training curve: (iteration, seconds, blue bound, red bound, objectives)
CURVE = np.array([[i + 1, 0.1 * (i + 1), 0.56 - 0.01 * i, 0.50 + 0.01 * i, 0.52, 0.53]
                  for i in range(6)])  # fmt: skip


def _learned(game: CompiledGame, seed: int = 3) -> LearnedSolution:
    rng = np.random.default_rng(seed)
    params, arch = {}, {}
    for side, team in (("blue", game.blue), ("red", game.red)):
        a = Architecture(sets=game.horizon or 1, inputs=game.blue.n_states + game.red.n_states,
                         hidden=8, states=team.n_states, actions=team.n_actions)  # fmt: skip
        p = init_params(a, rng)
        p["W3"] = rng.normal(0.0, 0.8, size=p["W3"].shape)  # not uniform
        params[side], arch[side] = p, a
    return LearnedSolution(
        params=params, arch=arch, available={"blue": game.blue.available,
                                             "red": game.red.available},
        horizon=game.horizon, discount=game.discount, curve=CURVE.copy(), seed=seed,
        options={"iterations": 6, "iterations_done": 6, "stopped": None},
        game_yaml=game.source_text, game_name=game.name, seconds=0.6,
    )  # fmt: skip


@pytest.fixture(scope="module")
def learned_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, CompiledGame,
                                                                    LearnedSolution]:  # fmt: skip
    game = load_game(GAMES_DIR / "example1.yaml")
    sol = _learned(game)
    certify_learned(game, sol, resolution=(RES, RES))
    path = tmp_path_factory.mktemp("learned") / "e1-learned.h5"
    write_learned_solution(sol, game, path)
    return path, game, sol


def _stored_certificates(path: Path) -> dict[str, Any]:
    with h5py.File(path, "r") as f:
        raw = f.attrs["certificates"]
    got = json.loads(raw if isinstance(raw, str) else raw.decode())
    assert isinstance(got, dict)
    return got


def _brute_force(game: CompiledGame, sol: LearnedSolution, blue0: list[int],
                 red0: list[int]) -> float:  # fmt: skip
    """The finite game's expected total reward, every agent's next state enumerated one agent
    at a time (``blue0``/``red0``: each agent's initial state index)."""
    assert game.horizon is not None
    n1, n2 = len(blue0), len(red0)
    X, Y = game.blue.n_states, game.red.n_states
    dist: dict[tuple[tuple[int, ...], tuple[int, ...]], float] = {(tuple(blue0), tuple(red0)): 1.0}
    total = 0.0
    for t in range(game.horizon + 1):
        new: dict[tuple[tuple[int, ...], tuple[int, ...]], float] = {}
        for (b, r), p in dist.items():
            mu = np.bincount(b, minlength=X)[None] / n1
            nu = np.bincount(r, minlength=Y)[None] / n2
            total += p * float(game.reward(t, mu, nu)[0])
            if t == game.horizon:
                continue
            moves = []
            for side, team, own in (("blue", game.blue, b), ("red", game.red, r)):
                pi = sol.local_policies(side, t, mu, nu)[0]  # (S, A)
                F = game.kernel(team, t, mu, nu)[0]  # (S, A, S')
                q = np.einsum("sa,sat->st", pi, F)  # each agent's next-state law
                moves.append([q[s] for s in own])
            laws = moves[0] + moves[1]
            for nxt in itertools.product(*(range(len(q)) for q in laws)):
                w = p * float(np.prod([q[k] for q, k in zip(laws, nxt, strict=True)]))
                key = (tuple(nxt[:n1]), tuple(nxt[n1:]))
                new[key] = new.get(key, 0.0) + w
        dist = new
    return total


def _forward_value(game: CompiledGame, sol: LearnedSolution, mu0: np.ndarray,
                   nu0: np.ndarray) -> float:  # fmt: skip
    """The learned pair's value from ``(mu0, nu0)``: the plain mean-field dynamics."""
    assert game.horizon is not None
    mu, nu, total = mu0[None], nu0[None], 0.0
    for t in range(game.horizon):
        total += game.discount**t * float(game.reward(t, mu, nu)[0])
        pi, sg = sol.local_policies("blue", t, mu, nu)[0], sol.local_policies("red", t, mu, nu)[0]
        F, G = game.kernel(game.blue, t, mu, nu)[0], game.kernel(game.red, t, mu, nu)[0]
        mu = np.einsum("s,sa,sat->t", mu[0], pi, F)[None]
        nu = np.einsum("s,sa,sat->t", nu[0], sg, G)[None]
    return total + game.discount**game.horizon * float(game.reward(game.horizon, mu, nu)[0])


# --------------------------------------------------------------------------- evaluate, gap
def test_evaluate_exact_equals_a_brute_force_expectation(learned_file: Any) -> None:
    path, game, sol = learned_file
    code, out, err = invoke("evaluate", path, "--exact", "--n", 4, "--json")
    assert code == 0, err
    got = json.loads(out)
    assert (got["n1"], got["n2"]) == (2, 2) and got["exact"] is True
    assert (got["blue"], got["red"]) == ("learned-blue", "learned-red")  # the default: networks
    # initial counts: mu0 = (0.96, 0.04) -> both Blue agents at x1; nu0 -> both Red at y2
    want = _brute_force(game, sol, [0, 0], [1, 1])
    # both exact sums of the same finitely many terms: only float rounding differs
    assert got["mean"] == pytest.approx(want, abs=1e-12)
    api = mftg.evaluate(game, sol, n=4, exact=True)
    assert api.mean == pytest.approx(want, abs=1e-12)


def test_evaluate_refuses_reply_in_one_line(learned_file: Any) -> None:
    path, _, _ = learned_file
    code, out, err = invoke("evaluate", path, "--n", 4, "--blue", "reply")
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--blue" in lines[0] and "learned" in lines[0], err
    assert "Traceback" not in out + err


def test_gap_reference_is_the_stored_certificate(learned_file: Any) -> None:
    path, _, _ = learned_file
    stored = _stored_certificates(path)
    code, out, err = invoke("gap", path, "--side", "red", "--n", 4, "--json")
    assert code == 0, err
    row = json.loads(out)["rows"][0]
    assert row["reference_kind"] == "certificate"
    # the same float read back from the file's JSON: equal to the last bit
    assert row["reference"] == stored["red"]["guaranteed"]
    assert set(row["values"]) == {"learned", "best-response"}
    # Red minimises: the exact best response beats its own learned opponent (or ties)
    assert row["values"]["best-response"] >= row["values"]["learned"] - 1e-12


# --------------------------------------------------------------------------- plot
def test_plot_trajectory_of_a_learned_file(learned_file: Any, tmp_path: Path) -> None:
    path, game, sol = learned_file
    png = tmp_path / "traj.png"
    code, out, err = invoke("plot", path, "trajectory", "-o", png, "--json")
    assert code == 0, err
    assert png.stat().st_size > 1000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    meta = json.loads(out)
    assert meta["what"] == "trajectory"
    value0 = next(p for p in meta["panels"] if p["kind"] == "value")["points"][0]
    mu0 = np.asarray(game.blue.initial, dtype=np.float64)
    nu0 = np.asarray(game.red.initial, dtype=np.float64)
    want = _forward_value(game, sol, mu0, nu0)
    # the same products and sums in another order: float rounding only
    assert value0["t"] == 0 and value0["value"] == pytest.approx(want, abs=1e-12)
    # the data function itself, and its figure laid out without overlaps
    from mftg_cli.plots.trajectory import learned_trajectory_data, render_trajectory

    data = learned_trajectory_data(game, sol, mu0, nu0)
    assert data.panel("value").arrays["learned"][0] == pytest.approx(want, abs=1e-12)
    assert data.panel("blue").arrays["learned"].shape == (game.horizon + 1, 2)
    assert layout_problems(render_trajectory(data, game)) == []


def test_plot_trajectory_at_a_given_pair(learned_file: Any, tmp_path: Path) -> None:
    path, game, sol = learned_file
    code, out, err = invoke("plot", path, "trajectory", "-o", tmp_path / "t.png", "--mu",
                            "x1=0.3,x2=0.7", "--nu", "y1=0.5,y2=0.5", "--json")  # fmt: skip
    assert code == 0, err
    value0 = next(p for p in json.loads(out)["panels"] if p["kind"] == "value")["points"][0]
    want = _forward_value(game, sol, np.array([0.3, 0.7]), np.array([0.5, 0.5]))
    assert value0["mu"] == pytest.approx([0.3, 0.7]) and value0["value"] == pytest.approx(
        want, abs=1e-12)  # fmt: skip


def test_plot_training_data_and_figure(learned_file: Any, tmp_path: Path) -> None:
    path, _, sol = learned_file
    from mftg_cli.plots.training import render_training, training_data

    data = training_data(sol)
    a = data.panel("training").arrays
    for k, name in enumerate(CURVE_COLUMNS):
        assert np.array_equal(a[name], CURVE[:, k]), name
    stored = _stored_certificates(path)
    for side in ("blue", "red"):
        assert a[f"{side}_guaranteed"][0] == stored[side]["guaranteed"]
    fig = render_training(data, sol)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "iteration"
    assert any(lb.startswith("Blue's certified guarantee") for lb in data.legend), data.legend
    assert any(lb.startswith("Red's certified guarantee") for lb in data.legend), data.legend
    assert layout_problems(fig) == []
    png = tmp_path / "training.png"
    code, _, err = invoke("plot", path, "training", "-o", png, "--data", tmp_path / "tr.npz")
    assert code == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    saved = np.load(tmp_path / "tr.npz")
    assert np.array_equal(saved["panel0/blue_bound"], CURVE[:, 2])
    assert np.array_equal(saved["panel0/red_bound"], CURVE[:, 3])


def test_training_figure_without_certificates(learned_file: Any) -> None:
    _, game, _ = learned_file
    from mftg_cli.plots.training import render_training, training_data

    bare = _learned(game)
    data = training_data(bare)
    assert "blue_guaranteed" not in data.panel("training").arrays
    assert any(n.startswith("blue: not certified") for n in data.notes)
    fig = render_training(data, bare)
    assert not any("guarantee $" in lb or "certified" in lb for lb in data.legend), data.legend
    assert layout_problems(fig) == []


@pytest.mark.parametrize("what", ["values", "reachable", "convergence"])
def test_plot_refuses_table_figures_of_a_learned_file(
    learned_file: Any, tmp_path: Path, what: str
) -> None:
    path, _, _ = learned_file
    code, _, err = invoke("plot", path, what, "-o", tmp_path / "x.png")
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "value tables" in lines[0] and "trajectory" in lines[0] and "training" in lines[0]
    assert not (tmp_path / "x.png").exists()


def test_plot_refuses_options_a_learned_figure_does_not_use(
    learned_file: Any, tmp_path: Path
) -> None:
    path, _, _ = learned_file
    for args, opt in ((("training", "--mu", "x1=1"), "--mu"), (("trajectory", "--t", "0"), "--t"),
                      (("trajectory", "--steps", "3"), "--steps")):  # fmt: skip
        code, _, err = invoke("plot", path, *args, "-o", tmp_path / "x.png")
        assert code == 2, args
        assert len(err.strip().splitlines()) == 1 and err.startswith(opt), err


def test_plot_training_of_a_grid_file_is_refused(tmp_path: Path) -> None:
    from mftg_cli.coordinator.solver import solve
    from mftg_cli.runtime.results_file import write_solution

    game = load_game(GAMES_DIR / "example1.yaml")
    grid = tmp_path / "grid.h5"
    write_solution(solve(game, 8, 8), game, grid)
    code, _, err = invoke("plot", grid, "training", "-o", tmp_path / "x.png")
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "learned results file" in lines[0], err


# --------------------------------------------------------------------------- inspect, sweep
def test_inspect_text_and_json(learned_file: Any) -> None:
    path, _, _ = learned_file
    stored = _stored_certificates(path)
    code, out, err = invoke("inspect", path)
    assert code == 0, err
    assert "kind learned" in out and "example1 (T = 2)" in out
    assert any(ln.split() == ["seed", "3"] for ln in out.splitlines()), out
    assert "6 iterations in 0.6 s" in out
    assert "4 inputs, 8 hidden, 2 x 2 outputs, 2 weight sets" in out
    blue_line = next(ln for ln in out.splitlines() if ln.strip().startswith("blue ")
                     and "guaranteed" in ln)  # fmt: skip
    assert (f"guaranteed {stored['blue']['guaranteed']:.6f} (secures at least), exact, grid DP, "
            f"R={RES}") in blue_line
    assert f"{stored['exploitability']:.6f}" in out
    assert "/params/blue/W3" in out and "/training/curve" in out
    code, out, err = invoke("inspect", path, "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["kind"] == "learned" and info["seed"] == 3 and info["horizon"] == 2
    assert info["architecture"]["red"]["hidden"] == 8
    assert info["training"]["iterations"] == len(CURVE)
    assert info["certificates"]["red"]["guaranteed"] == stored["red"]["guaranteed"]


def test_inspect_checks_the_game_file(learned_file: Any) -> None:
    path, _, _ = learned_file
    code, out, err = invoke("inspect", path, "--game", GAMES_DIR / "example1.yaml")
    assert code == 0, err
    assert "same text as the embedded game" in out
    code, _, err = invoke("inspect", path, "--game", GAMES_DIR / "example2.yaml")
    assert code == 2 and len(err.strip().splitlines()) == 1, err


def test_sweep_refuses_a_learned_results_file(learned_file: Any, tmp_path: Path) -> None:
    path, _, _ = learned_file
    code, _, err = invoke("sweep", path, "--resolution", 4, "-o", tmp_path / "sw")
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and "not a game file" in lines[0], err
    assert not (tmp_path / "sw").exists()


# --------------------------------------------------------------------------- the API, tampering
def test_api_reads_the_learned_solution(learned_file: Any) -> None:
    path, game, sol = learned_file
    got, g = mftg.read_solution(path)
    assert isinstance(got, LearnedSolution) and isinstance(g, CompiledGame)
    assert got.seed == sol.seed and g.source_text == game.source_text
    for side in ("blue", "red"):
        for k, v in sol.params[side].items():
            assert np.array_equal(got.params[side][k], v)  # float64 stored: bit for bit
    mu, nu = [0.3, 0.7], [0.8, 0.2]
    for side, t in (("blue", 0), ("red", 1)):
        pol = mftg.local_policy(g, got, side, t, mu, nu)  # type: ignore[operator]
        want = sol.local_policies(side, t, np.array([mu]), np.array([nu]))[0]
        assert np.array_equal(pol, want)  # the same numpy formula on the same weights
        assert not np.allclose(pol, 0.5)  # W3 random: not the uniform policy


def test_api_certify_agrees_with_the_stored_certificate(learned_file: Any) -> None:
    path, _, _ = learned_file
    stored = _stored_certificates(path)
    got, g = mftg.read_solution(path)
    for side in ("blue", "red"):
        cert = mftg.certify(g, "learned", side, solution=got, resolution=RES)  # type: ignore[operator]
        assert cert.exact is True
        # the same DP on the same weights and grid: equal up to float rounding
        assert cert.guaranteed == pytest.approx(stored[side]["guaranteed"], abs=1e-12)


def test_a_tampered_learned_file_is_refused(learned_file: Any, tmp_path: Path) -> None:
    path, _, _ = learned_file
    bad = tmp_path / "tampered.h5"
    bad.write_bytes(path.read_bytes())
    with h5py.File(bad, "r+") as f:
        text = f.attrs["game_yaml"]
        text = text if isinstance(text, str) else text.decode()
        f.attrs["game_yaml"] = text.replace("rho: 0.6", "rho: 0.7")
    for args in (("inspect", bad), ("evaluate", bad, "--n", 4),
                 ("plot", bad, "training", "-o", tmp_path / "x.png")):  # fmt: skip
        code, _, err = invoke(*args)
        assert code == 2, args
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "game_sha256" in lines[0], (args, err)
    with pytest.raises(mftg.UserError, match="game_sha256"):
        mftg.read_solution(bad)
    # attributes that contradict the embedded game: one line each, naming the attribute
    other = tmp_path / "renamed.h5"
    other.write_bytes(path.read_bytes())
    with h5py.File(other, "r+") as f:
        f.attrs["game_name"] = "another"
        f.attrs["discount"] = 0.5
    code, _, err = invoke("inspect", other)
    assert code == 2
    assert err.strip().splitlines() == [
        f"{other}: attribute 'discount' is 0.5, but the embedded game's is 1.0",
        f"{other}: attribute 'game_name' is 'another', but the embedded game's is 'example1'",
    ], err


def test_stationary_trajectory_values_are_discounted_sums(tmp_path: Path) -> None:
    """A discounted game's learned trajectory: ``--steps`` decisions drawn, each point's value
    the discounted sum of the rewards along the networks' path from it (summed here over 400
    steps: 0.9^400 < 1e-18 of the reward scale left out)."""
    game = load_game(GAMES_DIR / "example1_discounted.yaml")
    assert game.horizon is None
    sol = _learned(game)
    path = tmp_path / "disc.h5"
    write_learned_solution(sol, game, path)  # no certificates: the trajectory needs none
    code, _, err = invoke("plot", path, "trajectory", "--steps", 4, "-o", tmp_path / "t.png",
                          "--data", tmp_path / "t.npz")  # fmt: skip
    assert code == 0, err
    saved = np.load(tmp_path / "t.npz")
    assert saved["panel0/learned"].shape == (5, game.blue.n_states)  # mu_0..mu_4
    mu = np.asarray(game.blue.initial, dtype=np.float64)[None]
    nu = np.asarray(game.red.initial, dtype=np.float64)[None]
    rewards, path_mu = [], [mu[0]]
    for t in range(404):
        rewards.append(float(game.reward(0, mu, nu)[0]))
        pi, sg = sol.local_policies("blue", t, mu, nu)[0], sol.local_policies("red", t, mu, nu)[0]
        F, G = game.kernel(game.blue, 0, mu, nu)[0], game.kernel(game.red, 0, mu, nu)[0]
        mu = np.einsum("s,sa,sat->t", mu[0], pi, F)[None]
        nu = np.einsum("s,sa,sat->t", nu[0], sg, G)[None]
        path_mu.append(mu[0])
    r = np.asarray(rewards)
    want = [float(r[k : k + 400] @ game.discount ** np.arange(400)) for k in range(5)]
    # the figure sums H steps with a tail of at most 1e-10 of the reward scale left out
    assert np.allclose(saved["panel2/learned"], want, rtol=0, atol=1e-8)
    assert np.allclose(saved["panel0/learned"], path_mu[:5], rtol=0, atol=1e-12)
    assert json.loads(str(saved["meta"]))["what"] == "trajectory"
    code, _, err = invoke("plot", path, "training", "-o", tmp_path / "tr.png")
    assert code == 0, err  # no certificates: the curve alone


def test_plot_gap_of_a_learned_file(learned_file: Any, tmp_path: Path) -> None:
    path, _, _ = learned_file
    stored = _stored_certificates(path)
    code, out, err = invoke("plot", path, "gap", "--n", 4, "-o", tmp_path / "g.png", "--json")
    assert code == 0, err
    meta = json.loads(out)
    assert meta["what"] == "gap" and "learned strategies" in meta["title"]
    code, out, err = invoke("gap", path, "--n", 4, "--json")
    assert code == 0, err
    row = json.loads(out)["rows"][0]
    mark = meta["panels"][0]["points"][0]
    # the figure's gap is the table's: the stored guarantee minus the worst value
    assert mark["value"] == pytest.approx(row["gap"], abs=1e-12)
    assert row["gap"] == pytest.approx(stored["blue"]["guaranteed"] - row["value"], abs=1e-12)


def test_gap_caption_of_a_learned_file_with_the_finite_reference(learned_file: Any) -> None:
    """``--reference finite`` named the fallback reference "the Blue's certified guarantee
    coordinator value": a learned file has no coordinator value, its fallback is the
    certificate (column "cert.")."""
    path, _, _ = learned_file
    code, out, err = invoke("gap", path, "--n", 4, "--reference", "finite", "--exact-up-to", 5)
    assert code == 0, err
    g = _stored_certificates(path)["blue"]["guaranteed"]
    assert f"cert. {g:.5f}" in out and "coordinator value" not in out, out
    assert "finite reference skipped (the certified guarantee used)" in out, out
