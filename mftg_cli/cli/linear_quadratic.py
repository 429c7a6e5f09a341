"""The commands' bodies for linear-quadratic games and results files (issue 30).

Each ordinary command (``validate``, ``solve``, ``evaluate``, ``gap``, ``plot``, ``inspect``)
hands an LQ game file (:func:`is_lq_game_file`) or an LQ results file
(:func:`mftg_cli.runtime.results_file.is_lq_results`) to the function here. Options that mean
nothing for an LQ game (a grid resolution, policy tables, a scheduler, the finite-state
solvers' tolerances, initial mean fields over states) are refused, exit 2, one line per
option given (:func:`refuse`), so that nothing given is silently ignored.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .app import err, fail, out
from .tables import TextTable, num, print_table

if TYPE_CHECKING:
    from ..finite.gap import GapReport
    from ..linear_quadratic.model import LQGame
    from ..linear_quadratic.riccati import LQSolution
    from ..plots.common import Figure

#: why an option is refused for an LQ game (the game is solved in closed form)
_WHY = {
    "-r/--resolution": "no grid: its solution is in closed form (Riccati equations)",
    "--blue-resolution": "no grid: its solution is in closed form (Riccati equations)",
    "--red-resolution": "no grid: its solution is in closed form (Riccati equations)",
    "--policies": "no policy tables: its strategies are linear gains",
    "--scheduler": "solved in-process, in closed form",
    "--task-timeout": "solved in-process, in closed form",
    "--tolerance": "its stationary Riccati equations are solved to a relative residual of 1e-12",
    "--max-iterations": "its stationary Riccati equations are solved to a relative residual "
                        "of 1e-12",
    "--max-memory": "its work is O(T d^3) and its tables O(T d^2)",
    "--mu0": "its initial means and covariances are the game file's",
    "--nu0": "its initial means and covariances are the game file's",
    "--max-states": "no count states: its exact values take O(T d^3) for any N",
    "--blue": "its gap study deploys the mean-field strategies; mftg evaluate --blue takes others",
    "--red": "its gap study deploys the mean-field strategies; mftg evaluate --red takes others",
    "--exact-up-to": "no count states: every value of its gap study is exact",
    "--episodes": "every value of its gap study is exact",
    "--seed": "its values are exact: nothing is sampled",
    "--reference": "its reference is the coordinator value",
    "--t": "no value tables over mean fields",
    "--mu": "no value tables over mean fields",
    "--nu": "no value tables over mean fields",
    "--slice": "no value tables over mean fields",
    "--surface": "no value tables over mean fields",
    "--over": "no value tables over mean fields",
    "--against": "its coordinator value is the certificate itself (lower = upper = V)",
    "--method": "its best responses are exact, in closed form (Riccati equations)",
    "--no-check": "no grid, so no interpolation error to measure",
    "--starts": "no search: its best responses are exact, in closed form",
    "--iterations": "no search: its best responses are exact, in closed form",
}  # fmt: skip


def is_lq_game_file(path: Path) -> bool:
    """Whether ``path`` is a game file of the linear-quadratic kind; False when it cannot be
    read (the ordinary loader then says why)."""
    from ..errors import GameError
    from ..game.yamlload import read_text
    from ..linear_quadratic.model import is_lq

    try:
        return is_lq(read_text(path, "game file"))
    except GameError:
        return False


def is_lq_results_file(path: Path) -> bool:
    from ..runtime.results_file import is_lq_results

    return is_lq_results(path)


def is_lq_source(path: Path) -> bool:
    """Whether ``path`` (``-``: standard input) is an LQ results file or an LQ game file."""
    from ..api import _is_results_file  # the HDF5 signature: a results file is not read whole

    path = Path("/dev/stdin") if str(path) == "-" else path
    if path.is_file() and _is_results_file(path):  # never sniff a pipe: it is read once
        return is_lq_results_file(path)
    return is_lq_game_file(path)


def _source(path: Path) -> tuple[LQGame, LQSolution]:
    """``(game, solution)`` from an LQ results file (checked on read) or an LQ game file
    (solved here, in closed form)."""
    from ..linear_quadratic.riccati import solve
    from ..runtime.results_file import read_lq_solution

    path = Path("/dev/stdin") if str(path) == "-" else path
    if is_lq_results_file(path):
        sol, game = read_lq_solution(path)
        return game, sol
    game = _load(path)
    return game, solve(game)


def refuse(given: Mapping[str, object]) -> None:
    """One line per option that was given (a value other than None/False) and that an LQ game
    cannot take (exit 2)."""
    bad = [f"{opt}: not used for a linear-quadratic game ({_WHY.get(opt, 'closed form')}); "
           "leave it out" for opt, v in given.items() if v is not None and v is not False]
    if bad:
        fail(bad)


def _load(path: Path) -> LQGame:
    from ..game.yamlload import read_text
    from ..linear_quadratic.model import load_lq

    return load_lq(read_text(path, "game file"), str(path))


def _mat(a: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(f"{x + 0.0:.4g}" for x in row) + "]" for row in a) + "]"


def _vec(a: np.ndarray) -> str:
    return "[" + ", ".join(f"{x + 0.0:.4g}" for x in a) + "]"


def _kind(game: LQGame) -> str:
    if game.horizon is None:
        return f"infinite horizon, gamma = {game.discount:g}"
    return f"T = {game.horizon}" + ("" if game.discount == 1.0 else f", gamma = {game.discount:g}")


def lq_validate(path: Path) -> None:
    """``mftg validate`` of an LQ game file: its summary, or one line per problem (exit 2)."""
    g = _load(path)
    b, r = g.blue, g.red
    lines = [
        f"game {g.name}: linear-quadratic teams ({_kind(g)}, rho = {g.rho:g})",
        f"  blue: state dimension n1 = {b.n}, control dimension p1 = {b.p}, initial mean "
        f"{_vec(b.mean0)}",
        f"  red:  state dimension n2 = {r.n}, control dimension p2 = {r.p}, initial mean "
        f"{_vec(r.mean0)}",
        f"  mean state m = (xbar, ybar): d = {g.d}; reward to Blue (Blue maximizes, Red minimizes)",
    ]
    if g.description:
        lines.insert(1, f"  {g.description}")
    for line in lines:
        out.print(line, markup=False, highlight=False)


def lq_solve(path: Path, output: Path | None, as_json: bool, quiet: bool,
             given: Mapping[str, object]) -> None:  # fmt: skip
    """``mftg solve`` of an LQ game: the Riccati solution to a results file of kind
    ``linear-quadratic`` (default ``results/<name>.h5``)."""
    import time

    from ..linear_quadratic.riccati import solve
    from ..runtime.outputs import check_writable
    from ..runtime.results_file import write_lq_solution

    refuse(given)
    game = _load(path)
    target = Path("results") / f"{game.name}.h5" if output is None else output
    if output is None and not target.parent.is_dir():
        try:  # the default folder, as for a finite-state solve
            target.parent.mkdir(parents=True)
        except OSError as e:
            fail(f"--output: cannot create the default folder {target.parent} ({e.strerror}); "
                 "give -o PATH")  # fmt: skip
    check_writable(target, "--output")
    if target.exists() and target.samefile(path):
        fail(f"--output: {target} is the game file itself (it would be overwritten)")
    start = time.perf_counter()
    sol = solve(game)
    seconds = time.perf_counter() - start
    write_lq_solution(sol, game, target, {"game_path": str(path)}, seconds)
    report = solve_report(game, sol, target, seconds)
    if as_json:
        out.print_json(json.dumps(report))
    elif quiet:
        out.print(str(target), highlight=False, markup=False)
    else:
        for line in solve_text(game, sol, target, seconds):
            out.print(line, highlight=False, markup=False)


def solve_report(game: LQGame, sol: LQSolution, path: Path | None, seconds: float
                 ) -> dict[str, object]:  # fmt: skip
    """What ``mftg solve --json`` prints for an LQ game."""
    return {
        "kind": "linear-quadratic", "output": None if path is None else str(path),
        "game": game.name, "horizon": "infinite" if game.horizon is None else game.horizon,
        "discount": game.discount, "value": sol.value, "lower_value": sol.value,
        "upper_value": sol.value, "mean_value": sol.mean_value, "residual": sol.residual,
        "iterations": sol.iterations, "seconds": seconds,
        "gains_t0": {"K": sol.blue.K[0].tolist(), "L": sol.blue.L[0].tolist(),
                     "G": sol.red.K[0].tolist(), "H": sol.red.L[0].tolist()},
    }  # fmt: skip


def solve_text(game: LQGame, sol: LQSolution, path: Path, seconds: float) -> list[str]:
    b, r = game.blue, game.red
    lines = [
        f"wrote {path}  ({seconds:.2f} s)",
        f"linear-quadratic game {game.name}: {_kind(game)}; Blue n1 = {b.n}, p1 = {b.p}; Red "
        f"n2 = {r.n}, p2 = {r.p}",
    ]
    if sol.residual is not None:
        lines.append(f"stationary Riccati solution: {sol.iterations} iterations, relative "
                     f"residual {sol.residual:.2e}")  # fmt: skip
    lines += [
        f"at xbar0 = {_vec(b.mean0)}, ybar0 = {_vec(r.mean0)} and the initial covariances:  "
        f"lower (max-min) = upper (min-max) = {num(sol.value, '.6f')}  (mean part m0'P_0 m0 = "
        f"{num(sol.mean_value, '.6f')})",
        "mean-field strategies u_i = K_t (x_i - xbar) + L_t m, v_j = G_t (y_j - ybar) + H_t m; "
        f"at t = 0{' (stationary)' if game.horizon is None else ''}:",
        f"  K_0 = {_mat(sol.blue.K[0])}   L_0 = {_mat(sol.blue.L[0])}",
        f"  G_0 = {_mat(sol.red.K[0])}   H_0 = {_mat(sol.red.L[0])}",
    ]
    return lines


def lq_evaluate(result: Path, n: str | None, n1: str | None, n2: str | None, blue: str,
                red: str, episodes: int, seed: int, exact: bool, as_json: bool,
                given: Mapping[str, object]) -> None:  # fmt: skip
    """``mftg evaluate`` of an LQ results file: exactly (any N) or by Monte Carlo."""
    from ..linear_quadratic.study import evaluate, population
    from ..runtime.results_file import read_lq_solution

    refuse(given)
    counts = [_whole(text, opt) for text, opt in ((n, "--n"), (n1, "--n1"), (n2, "--n2"))]
    if not exact and episodes < 2:
        fail(f"--episodes: must be at least 2, not {episodes}")
    if seed < 0:
        fail(f"--seed: must be a non-negative integer, not {seed}")
    sol, game = read_lq_solution(result)
    a1, a2 = population(game, *counts)
    if as_json:
        res = evaluate(game, sol, a1, a2, blue, red, episodes, seed, exact)
        out.print_json(json.dumps(res.to_json()))
        return
    with err.status("exact" if exact else "episodes"):
        res = evaluate(game, sol, a1, a2, blue, red, episodes, seed, exact)
    t = TextTable([("quantity", "left"), ("value", "left")], show_header=False,
                  title=f"evaluate: blue {res.blue} vs red {res.red}")  # fmt: skip
    t.add_row("N1, N2", f"{res.n1:,}, {res.n2:,}")
    if game.horizon is None or game.discount != 1.0:
        t.add_row("horizon, discount", _kind(game))
    if res.exact:
        t.add_row("mode", "exact (the Gaussian means and covariances, O(T d^3) for any N)")
    else:
        t.add_row("episodes, seed", f"{res.episodes:,}, {res.seed}")
        if game.horizon is None:
            t.add_row("episodes cut at H steps", f"H = {res.steps:,} (gamma^H <= 1e-10)")
    t.add_row("mean return", num(res.mean, ".6f"))
    t.add_row("standard error", num(res.stderr, ".6f"))
    t.add_row("95% CI", f"[{num(res.ci95[0], '.6f')}, {num(res.ci95[1], '.6f')}]")
    t.add_row("coordinator lower value", num(res.value, ".6f"))
    t.add_row("coordinator upper value", num(res.value, ".6f"))
    t.add_row("mean - lower", num(res.gap, ".6g"))
    t.add_row("time", f"{res.seconds:.2f} s")
    print_table(out, t)


def _whole(text: str | None, option: str) -> int | None:
    """``--n``/``--n1``/``--n2`` of an LQ game: one whole number of agents (no sub-populations)."""
    if text is None:
        return None
    t = text.strip()
    if not t.lstrip("+").isdigit() or int(t) < 1:
        fail(f"{option}: must be a whole number of agents >= 1 (a linear-quadratic team has no "
             f"sub-populations), not {text!r}")  # fmt: skip
    return int(t)


def lq_finite(source: Path, n: str | None, n1: str | None, n2: str | None, as_json: bool,
              given: Mapping[str, object]) -> None:  # fmt: skip
    """``mftg finite`` of an LQ game or results file: the N-agent game's value ``J^{N*}``
    (:func:`mftg_cli.linear_quadratic.study.finite_value`) and both teams' worst values."""
    from ..linear_quadratic.study import finite_value, population

    refuse(given)
    counts = [_whole(text, opt) for text, opt in ((n, "--n"), (n1, "--n1"), (n2, "--n2"))]
    game, sol = _source(source)
    fv = finite_value(game, sol, *population(game, *counts))
    if as_json:
        out.print_json(json.dumps(fv.to_json()))
        return
    t = TextTable([("quantity", "left"), ("value", "left")], show_header=False,
                  title=f"finite game: N1={fv.n1:,} Blue, N2={fv.n2:,} Red agents")  # fmt: skip
    if game.horizon is None or game.discount != 1.0:
        t.add_row("horizon, discount", _kind(game))
    t.add_row("value J^N* (pure_lower = value = pure_upper)",
              f"{num(fv.value, '.6f')}  (the mean-field strategies' exact return: their pair "
              "is the N-agent game's saddle point)")  # fmt: skip
    t.add_row("Blue mean-field, worst (exact best response)", num(fv.blue_worst, ".6f"))
    t.add_row("Red mean-field, worst (exact best response)", num(fv.red_worst, ".6f"))
    t.add_row("coordinator lower = upper value", num(fv.coordinator, ".6f"))
    t.add_row("J^N* - lower", num(fv.value - fv.coordinator, ".6g"))
    t.add_row("time", f"{fv.seconds:.2f} s")
    print_table(out, t)


def lq_certify(source: Path, blue: str | None, red: str | None, n1: str | None,
               n2: str | None, given: Mapping[str, object]) -> dict[str, Any]:  # fmt: skip
    """``mftg certify`` of an LQ game or results file: the certificates' JSON
    (:func:`mftg_cli.linear_quadratic.study.certify`), which the command prints as it prints a
    finite-state game's. As there, a results file certifies both teams (each by default its
    mean-field strategy) and a game file only the teams given (both mean-field when neither
    is: the game is solved here, in closed form)."""
    from ..linear_quadratic.study import certify

    refuse(given)
    a1, a2 = _whole(n1, "--n1"), _whole(n2, "--n2")
    game, sol = _source(source)
    if is_lq_results_file(source) or (blue is None and red is None):
        blue, red = blue or "mean-field", red or "mean-field"
    report = certify(game, sol, blue, red, a1, a2)
    return {"kind": "linear-quadratic", **report.to_json()}


def lq_gap_report(result: Path, ns: list[int] | None, side: str, quiet: bool,
                  given: Mapping[str, object]) -> GapReport:  # fmt: skip
    """``mftg gap`` of an LQ results file: the exact study
    (:func:`mftg_cli.linear_quadratic.study.gap_study`), printed by the ordinary gap table."""
    from ..linear_quadratic.study import gap_study
    from ..runtime.results_file import read_lq_solution

    refuse(given)
    sol, game = read_lq_solution(result)
    if quiet:
        return gap_study(game, sol, ns, side)
    with err.status("gap"):
        return gap_study(game, sol, ns, side)


def lq_figure(result: Path, what: str, ns: list[int] | None, steps: int | None,
              given: Mapping[str, object]) -> tuple[Figure, Any]:  # fmt: skip
    """``mftg plot`` of an LQ results file: ``(data, render)``. ``--n N`` draws the
    trajectory with N1 = round(rho N), N2 = N - N1 agents (default: the infinite population)."""
    from ..finite.teamspace import split_population
    from ..plots.linear_quadratic import lq_figure_for
    from ..runtime.results_file import read_lq_solution

    refuse(given)
    sol, game = read_lq_solution(result)
    n1 = n2 = None
    if what == "trajectory" and ns is not None:
        if len(ns) != 1:
            fail("--n: the trajectory figure takes one population (e.g. --n 20)")
        n1, n2 = split_population(game.rho, ns[0])
        ns = None
    data, render = lq_figure_for(game, sol, what, ns=ns, n1=n1, n2=n2, steps=steps)
    return data, render


def lq_inspect(result: Path, game: Path | None, as_json: bool) -> None:
    """``mftg inspect`` of an LQ results file."""
    from ..runtime.results_file import describe_lq
    from .provenance import check_game_or_print_json, header_rows

    info = describe_lq(result)
    if check_game_or_print_json(info, game, result, as_json):
        return
    dims = info["dimensions"]
    assert isinstance(dims, dict)
    hz, g = info["horizon"], info["discount"]
    kind = f"infinite horizon, gamma = {g:g}" if hz == "infinite" else f"T = {hz}" + (
        "" if g == 1.0 else f", gamma = {g:g}")  # fmt: skip
    rows = header_rows(info, game, f"{info['file_bytes']:,} bytes", kind)
    rows += [
        ("dimensions", f"n1 = {dims['n1']}, p1 = {dims['p1']}, n2 = {dims['n2']}, p2 = "
                       f"{dims['p2']}, d = {dims['d']}"),
        ("value", f"lower = upper = {info['value']!r} (mean part {info['mean_value']!r})"),
    ]  # fmt: skip
    if info["residual"] is not None:
        rows.append(("stationary solution", f"{info['iterations']} iterations, relative "
                     f"residual {info['residual']:.3g}"))  # fmt: skip
    rows.append(("solve_seconds", str(info["solve_seconds"])))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        out.print(f"{key:<{width}}  {value}", markup=False, highlight=False)
    out.print("tables:", highlight=False)
    datasets = info["datasets"]
    assert isinstance(datasets, list)
    for d in datasets:
        shape = str(tuple(d["shape"]))
        out.print(f"  {d['path']:<16} {shape:<16} {d['dtype']}  {d['stored_bytes']:,} bytes",
                  markup=False, highlight=False)  # fmt: skip


__all__ = ["is_lq_game_file", "is_lq_results_file", "is_lq_source", "lq_certify", "lq_evaluate",
           "lq_figure", "lq_finite", "lq_gap_report", "lq_inspect", "lq_solve",
           "lq_validate"]  # fmt: skip
