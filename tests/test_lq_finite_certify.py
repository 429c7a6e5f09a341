"""``mftg finite`` and ``mftg certify`` of linear-quadratic games (issue 30).

The reference for the N-agent game's value ``J^{N*}`` is written here and shares nothing with
the code under test: the zero-sum LQ game on the joint state ``Z = (x_1..x_N1, y_1..y_N2)`` of
all agents (the operators of :func:`tests.test_linear_quadratic.joint_system`), each team
controlling all its agents' controls ``U = (u_1..u_N1)``, ``V = (v_1..v_N2)``, solved by the
feedback saddle-point Riccati recursion of Basar and Olsder (no mean/deviation split): with
Blue's reward ``Z'Om Z + c'Rj c`` (``c = (U, V)``, ``Rj = diag(-R1 (x) I / N1, R2 (x) I / N2)``)
and ``Z' = A Z + Bj c + noise(W)``, ``V_t(Z) = Z'P_t Z + k_t`` where

    Hc = Rj + g Bj'P_{t+1} Bj,  c* = -Hc^-1 g Bj'P_{t+1} A Z,
    P_t = Om + g A'P_{t+1} A - g^2 A'P_{t+1} Bj Hc^-1 Bj'P_{t+1} A,
    k_t = g (tr(P_{t+1} W) + k_{t+1}),

a saddle point when Hc's U block is negative definite and its V block positive definite (asserted
at every step). The joint controllers see all of ``Z``; the saddle gains it finds are the
mean-field strategies' (asserted), which use only the team's own states and the means, so they
are also the saddle point of the game where each team sees its own agents and the means. A
discounted infinite horizon iterates the same map from ``P = 0`` to a relative change of 1e-14.

Tolerances: 1e-9 relative (the issue's): both sides are closed forms of a few hundred float64
operations on matrices of norm ~10 (rounding ~1e-13); a discounted fixed point stops at a
relative change of 1e-14, which bounds its error by ~1e-14 / (1 - gamma) ~ 1e-13.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from mftg_cli.errors import UserError
from mftg_cli.linear_quadratic import LinearStrategy, LQGame, LQSolution, load_lq, solve
from mftg_cli.linear_quadratic.finite import best_response, exact_return
from mftg_cli.linear_quadratic.study import certify, finite_value

from .conftest import GAMES_DIR, invoke, invoke_json
from .test_linear_quadratic import (
    close,
    feedback,
    joint_best_response,
    joint_system,
    random_game,
    ref_value,
    stage_form,
)

EXAMPLE = GAMES_DIR / "lq_pursuit.yaml"


def joint_saddle(game: LQGame, n1: int, n2: int) -> tuple[float, list[np.ndarray]]:
    """``(J^{N*}, the joint saddle gains c* = gain_t Z per t)`` (module docstring)."""
    J = joint_system(game, n1, n2)
    A, W, g = J["A"], J["W"], game.discount
    Bj = np.hstack([J["Bu"], J["Bv"]])
    N, k1 = A.shape[0], J["Bu"].shape[1]
    Rj = scipy.linalg.block_diag(-np.kron(np.eye(n1), game.blue.R) / n1,
                                 np.kron(np.eye(n2), game.red.R) / n2)  # fmt: skip
    Om = stage_form(game, J, np.zeros((k1, N)), np.zeros((Bj.shape[1] - k1, N)), False)

    def step(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Hc = Rj + g * Bj.T @ P @ Bj
        assert (np.linalg.eigvalsh(Hc[:k1, :k1]) < 0).all()  # Blue maximizes
        assert (np.linalg.eigvalsh(Hc[k1:, k1:]) > 0).all()  # Red minimizes
        gain = -np.linalg.solve(Hc, g * Bj.T @ P @ A)
        Pn = Om + g * A.T @ P @ A + g * A.T @ P @ Bj @ gain
        return (Pn + Pn.T) / 2, gain

    if game.horizon is not None:
        P, k, gains = stage_form(game, J, np.zeros(0), np.zeros(0), True), 0.0, []
        for _ in range(game.horizon):
            k = g * (float(np.trace(P @ W)) + k)
            P, gain = step(P)
            gains.append(gain)
        gains = gains[::-1]
    else:
        P = np.zeros((N, N))
        for _ in range(20_000):
            Pn, gain = step(P)
            done = np.abs(Pn - P).max() <= 1e-14 * (1.0 + np.abs(Pn).max())
            P = Pn
            if done:
                break
        else:
            raise AssertionError("the joint saddle iteration did not converge")
        gains, k = [gain], g / (1.0 - g) * float(np.trace(P @ W))
    return float(J["mu"] @ P @ J["mu"] + np.trace(P @ J["Sig"]) + k), gains


GAMES = [(5, 1.0), (4, 0.9), (None, 0.8)]


@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize("horizon,discount", GAMES)
@pytest.mark.parametrize("n1,n2", [(1, 1), (2, 1), (1, 2)])
def test_finite_value_is_the_joint_saddle_point(seed: int, horizon: int | None, discount: float,
                                                n1: int, n2: int) -> None:  # fmt: skip
    game = random_game(700 + seed, horizon, discount)
    sol = solve(game)
    fv = finite_value(game, sol, n1, n2)
    ref, gains = joint_saddle(game, n1, n2)
    assert close(fv.value, ref)
    # the saddle point of the joint game is the mean-field strategy pair at every t
    J = joint_system(game, n1, n2)
    for t, gain in enumerate(gains):
        mf = np.vstack([feedback(game, J, sol.blue, t, "blue"),
                        feedback(game, J, sol.red, t, "red")])  # fmt: skip
        assert np.allclose(gain, mf, atol=1e-9)
    # both teams' exact best responses attain it (the saddle point check)
    assert close(fv.blue_worst, ref) and close(fv.red_worst, ref)
    assert fv.coordinator == sol.value


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("lqfc") / "lq.h5"
    code, _, err = invoke("solve", EXAMPLE, "-o", path, "-q")
    assert code == 0, err
    return path


def _example() -> tuple[LQGame, LQSolution]:
    game = load_lq(EXAMPLE.read_text(), str(EXAMPLE))
    return game, solve(game)


@pytest.mark.parametrize("args,n1,n2", [(("--n", "4"), 2, 2), (("--n1", "3", "--n2", "1"), 3, 1)])
def test_finite_command(solved: Path, args: tuple[str, ...], n1: int, n2: int) -> None:
    game, sol = _example()
    want = exact_return(game, sol.blue, sol.red, n1, n2)
    ref, _ = joint_saddle(game, n1, n2)
    for source in (EXAMPLE, solved):
        data = invoke_json("finite", source, *args)
        assert data["kind"] == "linear-quadratic" and (data["n1"], data["n2"]) == (n1, n2)
        assert data["pure_lower"] == data["value"] == data["pure_upper"] == want
        assert close(float(data["value"]), ref)  # type: ignore[arg-type]
        for key in ("blue_worst", "red_worst"):
            assert close(float(data[key]), want)  # type: ignore[arg-type]
        assert data["lower_value"] == data["upper_value"] == sol.value
        assert data["horizon"] == 30 and data["discount"] == 0.98
    code, out, err = invoke("finite", EXAMPLE, *args)
    assert code == 0, err
    assert f"finite game: N1={n1} Blue, N2={n2} Red agents" in out
    assert f"{want:.6f}" in out


def test_finite_reads_an_lq_game_from_a_pipe() -> None:
    r, w = os.pipe()
    os.write(w, EXAMPLE.read_bytes())
    os.close(w)
    try:
        code, out, err = invoke("finite", f"/dev/fd/{r}", "--n", "2", "--json")
    finally:
        os.close(r)
    assert code == 0, err
    game, sol = _example()
    assert json.loads(out)["value"] == exact_return(game, sol.blue, sol.red, 1, 1)


@pytest.mark.parametrize("args,line", [
    (("--mu0", "[1]"), "--mu0: not used for a linear-quadratic game"),
    (("--max-states", "5"), "--max-states: not used for a linear-quadratic game"),
    (("--max-memory", "1G"), "--max-memory: not used for a linear-quadratic game"),
    (("--tolerance", "1e-3"), "--tolerance: not used for a linear-quadratic game"),
    (("--max-iterations", "3"), "--max-iterations: not used for a linear-quadratic game"),
])  # fmt: skip
def test_finite_refuses_the_count_solver_options(args: tuple[str, ...], line: str) -> None:
    code, _, err = invoke("finite", EXAMPLE, "--n", "4", *args)
    assert code == 2 and err.splitlines() == [err.splitlines()[0]], err
    assert err.startswith(line) and "Traceback" not in err, err


@pytest.mark.parametrize("args,line", [
    (("--n", "2.5"), "--n: must be a whole number of agents >= 1"),
    (("--n1", "0", "--n2", "2"), "--n1: must be a whole number of agents >= 1"),
    (("--n", "4", "--n1", "2"), "--n: give either --n or both --n1 and --n2, not both"),
    ((), "--n: give the population size"),
])  # fmt: skip
def test_finite_refuses_bad_populations(args: tuple[str, ...], line: str) -> None:
    code, _, err = invoke("finite", EXAMPLE, *args)
    assert code == 2 and err.startswith(line), err


def test_certify_the_mean_field_strategies(solved: Path, tmp_path: Path) -> None:
    """Coordinator game: both certificates are the value V, against the nested-elimination
    reference; finite game: both are J^{N*}, against the joint LQR best responses."""
    game, sol = _example()
    V, _, _ = ref_value(game, "maxmin")
    n1, n2 = 2, 3
    blue_ref, _ = joint_best_response(game, "red", sol.blue, n1, n2)
    red_ref, _ = joint_best_response(game, "blue", sol.red, n1, n2)
    saddle, _ = joint_saddle(game, n1, n2)
    for source in (EXAMPLE, solved):
        data = invoke_json("certify", source, "--n1", str(n1), "--n2", str(n2))
        assert data["kind"] == "linear-quadratic"
        for side, fref in (("blue", blue_ref), ("red", red_ref)):
            c = data[side]
            assert isinstance(c, dict)
            assert c["strategy"] == "mean-field" and c["exact"] is True
            assert c["method"] == "closed form (Riccati)"
            assert close(c["guaranteed"], V) and c["bound"] == c["guaranteed"]
            f = c["finite"]
            assert f["exact"] is True and (f["n1"], f["n2"]) == (n1, n2)
            assert f["method"] == (f"finite game N1={n1}, N2={n2}: exact best response over "
                                   "all agents' states")  # fmt: skip
            assert close(f["guaranteed"], fref) and close(f["guaranteed"], saddle)
        assert abs(float(data["exploitability"])) <= 1e-9 * (1 + abs(V))  # type: ignore[arg-type]
    out_file = tmp_path / "cert.json"
    code, out, err = invoke("certify", solved, "-o", out_file, "-q")
    assert code == 0 and out.strip() == str(out_file), err
    assert close(json.loads(out_file.read_text())["blue"]["guaranteed"], V)
    code, out, err = invoke("certify", solved, "--n1", "2", "--n2", "3")
    assert code == 0, err
    assert "closed form (Riccati)" in out and "exact best response over all agents' states" in out


@pytest.mark.parametrize("horizon,discount", GAMES)
def test_exploitability_is_zero_at_every_n(horizon: int | None, discount: float) -> None:
    game = random_game(710, horizon, discount)
    sol = solve(game)
    coord = certify(game, sol)
    assert coord.blue is not None and coord.red is not None
    assert close(coord.blue.guaranteed, sol.value) and close(coord.red.guaranteed, sol.value)
    for n1, n2 in ((1, 1), (2, 1), (3, 2), (10**6, 10**5)):
        rep = certify(game, sol, n1=n1, n2=n2)
        assert rep.blue is not None and rep.red is not None
        fb, fr = rep.blue.finite, rep.red.finite
        assert fb is not None and fr is not None
        assert abs(fr.guaranteed - fb.guaranteed) <= 1e-9 * (1 + abs(fb.guaranteed))
        assert close(fb.guaranteed, exact_return(game, sol.blue, sol.red, n1, n2))
        if n1 < 10:  # the joint reference: state dimension (n1 + n2) * 2
            assert close(fb.guaranteed, joint_saddle(game, n1, n2)[0])


def test_certify_a_strategy_that_is_not_the_saddle_point(tmp_path: Path) -> None:
    """Blue's mean-field gains shifted: the opponent's best response exploits it, in the
    coordinator game (below V) and in the finite game (the joint LQR best response's value).
    (A large shift can make Red's best response unbounded, which is refused, exit 2.)"""
    game, sol = _example()
    K, L = sol.blue.K[0], sol.blue.L[0] + 0.02
    gains = tmp_path / "g.yaml"
    gains.write_text(f"K: {K.tolist()}\nL: {L.tolist()}\n")
    data = invoke_json("certify", EXAMPLE, "--blue", f"gains:{gains}", "--n1", "1", "--n2", "2")
    assert data["red"] is None and data["exploitability"] is None
    c = data["blue"]
    assert isinstance(c, dict) and c["strategy"] == f"gains:{gains}"
    assert c["guaranteed"] < sol.value - 1e-6
    ref, _ = joint_best_response(game, "red", LinearStrategy(K[None], L[None], True), 1, 2)
    assert close(c["finite"]["guaranteed"], ref)
    assert c["finite"]["guaranteed"] < exact_return(game, sol.blue, sol.red, 1, 2) - 1e-6
    # the coordinator certificate is the best response in the infinite population
    s = LinearStrategy(K[None], L[None], True)
    assert close(c["guaranteed"], best_response(game, "red", s, None, None).value)
    code, _, err = invoke("certify", EXAMPLE, "--red", "best-response")
    assert code == 2 and err.startswith("--red: best-response answers the other team's"), err
    with pytest.raises(UserError, match="give both --n1 and --n2"):
        certify(game, sol, n1=2)  # type: ignore[arg-type]


@pytest.mark.parametrize("args,line", [
    (("--mu0", "[1]"), "--mu0: not used"),
    (("-r", "4"), "-r/--resolution: not used"),
    (("--method", "grid"), "--method: not used"),
    (("--no-check",), "--no-check: not used"),
    (("--seed", "1"), "--seed: not used"),
    (("--starts", "2"), "--starts: not used"),
    (("--iterations", "5"), "--iterations: not used"),
    (("--tolerance", "1e-3"), "--tolerance: not used"),
    (("--max-states", "7"), "--max-states: not used"),
])  # fmt: skip
def test_certify_refuses_the_grid_and_search_options(args: tuple[str, ...], line: str) -> None:
    code, _, err = invoke("certify", EXAMPLE, *args)
    assert code == 2 and err.startswith(line) and len(err.splitlines()) == 1, err


def test_certify_refuses_against_and_names_every_option(solved: Path) -> None:
    code, _, err = invoke("certify", solved, "--against", solved, "--seed", "3")
    assert code == 2 and "Traceback" not in err, err
    assert [x.split(":")[0] for x in err.splitlines()] == ["--against", "--seed"], err


def test_the_api_takes_lq_games_in_finite_value_and_certify() -> None:
    """mftg.finite_value and mftg.certify of an LQ game are the commands' numbers (the study's
    functions), for a path and for the LQGame; options with no meaning for LQ are refused."""
    import mftg_cli as mftg
    from mftg_cli.errors import UserError
    from mftg_cli.linear_quadratic import load_lq, solve, study

    path = Path(__file__).resolve().parent.parent / "games" / "lq_pursuit.yaml"
    game = load_lq(path.read_text(), str(path))
    sol = solve(game)
    ref = study.finite_value(game, sol, 3, 2)
    for g in (path, game):
        fv = mftg.finite_value(g, n1=3, n2=2)
        assert fv.value == pytest.approx(ref.value, rel=1e-12)
    rep = study.certify(game, sol, n1=3, n2=2)
    for team in ("blue", "red"):
        c = mftg.certify(game, "mean-field", team, n1=3, n2=2)
        want = rep.blue if team == "blue" else rep.red
        assert want is not None
        assert c.guaranteed == pytest.approx(want.guaranteed, rel=1e-12)
        assert c.guaranteed == pytest.approx(sol.value, rel=1e-9)  # the mean-field pair's value
    with pytest.raises(UserError, match="mu0: not used for a linear-quadratic game"):
        mftg.finite_value(game, n=4, mu0=[0.5, 0.5])
