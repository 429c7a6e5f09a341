"""``mftg evaluate RESULT.h5``: finite-population rollouts of team strategies."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .app import (
    EpisodesOpt,
    JsonFlag,
    MaxMemoryOpt,
    MaxStatesOpt,
    Mu0Opt,
    N1Opt,
    N2Opt,
    NTotalOpt,
    Nu0Opt,
    ResultArg,
    SeedOpt,
    app,
    err,
    fail,
    out,
    parse_agents,
    parse_bytes,
    parse_total,
)
from .tables import TextTable, num, print_table


def sizes_text(populations: dict[str, list[dict[str, object]]]) -> str:
    """``blue: fast 3, slow 7`` for the teams written with sub-populations."""
    return "; ".join(f"{team}: " + ", ".join(f"{p['name']} {p['agents']}" for p in pops)
                     for team, pops in populations.items())  # fmt: skip

_BLUE_HELP = (
    "Blue team strategy: maxmin (the coordinator's max-min policy, default; a learned results "
    "file: Blue's network), reply (Blue's reply in the min-max), learned (Blue's network of a "
    "learned results file), uniform, policy:FILE (fixed local policies, see README), "
    "best-response (exact finite-population best response to Red's strategy, small N)."
)
_RED_HELP = (
    "Red team strategy: minmax (the coordinator's min-max policy, default; a learned results "
    "file: Red's network), response (Red's reply in the max-min), learned, uniform, "
    "policy:FILE, best-response (exact best response to Blue's strategy, small N)."
)


def _read_result(path: Path) -> tuple[object, object]:
    """``(Solution or LearnedSolution, CompiledGame)`` from a results file (a seam for tests):
    a learned results file (``results_kind``) is read by its own reader."""
    from ..runtime.results_file import (
        LEARNED_KIND,
        read_learned_solution,
        read_solution,
        results_kind,
    )

    if results_kind(path) == LEARNED_KIND:
        return read_learned_solution(path)
    return read_solution(path, load_policies=False)  # rollouts need only the value tables


def certified_values(solution: object) -> dict[str, float | None]:
    """A learned solution's certified guaranteed values per side (None: not certified)."""
    certs = getattr(solution, "certificates", {})
    got: dict[str, float | None] = {}
    for side in ("blue", "red"):
        c = certs.get(side) if isinstance(certs, dict) else None
        v = c.get("guaranteed") if isinstance(c, dict) else None
        got[side] = float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None
    return got


@app.command(
    short_help="Roll out team strategies with N1 Blue, N2 Red agents: the expected return.",
)
def evaluate(
    result: ResultArg,
    n: NTotalOpt = None,
    n1: N1Opt = None,
    n2: N2Opt = None,
    blue: Annotated[str, typer.Option("--blue", help=_BLUE_HELP)] = "maxmin",
    red: Annotated[str, typer.Option("--red", help=_RED_HELP)] = "minmax",
    # the defaults are rollouts.DEFAULT_EPISODES / DEFAULT_MAX_STATES (tests check they agree)
    episodes: EpisodesOpt = 10_000,
    seed: SeedOpt = 0,
    exact: Annotated[
        bool, typer.Option("--exact", help="Exact expectation over count vectors (small N).")
    ] = False,
    mu0: Mu0Opt = None,
    nu0: Nu0Opt = None,
    max_states: MaxStatesOpt = 20_000,
    max_memory: MaxMemoryOpt = None,
    as_json: JsonFlag = False,
) -> None:
    """Roll out team strategies in a finite population (N1 Blue, N2 Red agents) and report the
    expected return (Monte Carlo, or exact with --exact)."""
    import json

    from ..finite import rollouts
    from ..finite.teamspace import resolve_population
    from .linear_quadratic import is_lq_results_file, lq_evaluate

    if is_lq_results_file(result):
        given = {"--mu0": mu0, "--nu0": nu0, "--max-memory": max_memory,
                 "--max-states": None if max_states == 20_000 else max_states}
        lq_evaluate(result, n, n1, n2, blue, red, episodes, seed, exact, as_json, given)
        return
    if n is not None and (n1 is not None or n2 is not None):
        fail("--n: give either --n or both --n1 and --n2, not both")
    if n is None and (n1 is None or n2 is None):
        fail("--n: give the population size: --n N, or --n1 N1 --n2 N2")
    total, a1, a2 = parse_total(n), parse_agents(n1, "--n1"), parse_agents(n2, "--n2")
    if not exact and episodes < 2:
        fail(f"--episodes: must be at least 2, not {episodes}")
    if max_states <= 0:
        fail(f"--max-states: must be positive, not {max_states}")
    if seed < 0:
        fail(f"--seed: must be a non-negative integer, not {seed}")
    limit = parse_bytes(max_memory, "--max-memory")
    solution, game = _read_result(result)
    from ..coordinator.solution import Solution
    from ..game.compiled import CompiledGame
    from ..learned.solution import LearnedSolution

    assert isinstance(game, CompiledGame)
    assert isinstance(solution, Solution | LearnedSolution)
    learned = certified_values(solution) if isinstance(solution, LearnedSolution) else None
    agents1, agents2 = resolve_population(game, total, a1, a2)
    mu = rollouts.parse_distribution(mu0, game.blue, "--mu0") if mu0 is not None else None
    nu = rollouts.parse_distribution(nu0, game.red, "--nu0") if nu0 is not None else None
    if as_json:
        res = rollouts.evaluate(
            game, solution, agents1, agents2, blue, red, episodes, seed, exact, mu, nu,
            max_states, max_memory=limit,
        )  # fmt: skip
        got = res.to_json()
        if learned is not None:  # no coordinator values: the strategies' certified ones
            got |= {"solution_kind": "learned", "certified": learned}
        out.print_json(json.dumps(got))
        return
    from rich.progress import Progress

    with Progress(console=err, transient=True) as bar:
        task = bar.add_task("exact" if exact else "episodes", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        res = rollouts.evaluate(
            game, solution, agents1, agents2, blue, red, episodes, seed, exact, mu, nu,
            max_states, progress, max_memory=limit,
        )  # fmt: skip
    print_table(out, _evaluate_table(res, learned))


def _evaluate_table(res: object, learned: dict[str, float | None] | None = None) -> TextTable:
    from ..finite.rollouts import EvalResult
    from .tables import by_population

    assert isinstance(res, EvalResult)

    def dist(states: tuple[str, ...], p: list[float], k: list[int], team: str) -> str:
        items = [f"{s}={v:.6g} ({c})" for s, v, c in zip(states, p, k, strict=True)]
        return by_population(items, res.populations.get(team))  # blocks named

    def value(v: float | None) -> str:
        return "-" if v is None else num(v, ".6f")

    t = TextTable([("quantity", "left"), ("value", "left")], show_header=False,
                  title=f"evaluate: blue {res.blue} vs red {res.red}")  # fmt: skip
    t.add_row("N1, N2", f"{res.n1}, {res.n2}")
    if res.populations:
        t.add_row("agents per sub-population", sizes_text(res.populations))
    if res.horizon is None or res.discount != 1.0:
        kind = "infinite" if res.horizon is None else f"T = {res.horizon}"
        t.add_row("horizon, discount", f"{kind}, gamma = {res.discount:g}")
    mu0 = dist(res.blue_states, res.mu0.tolist(), res.mu0_counts.tolist(), "blue")
    nu0 = dist(res.red_states, res.nu0.tolist(), res.nu0_counts.tolist(), "red")
    t.add_row("initial mu (counts)", mu0)
    t.add_row("initial nu (counts)", nu0)
    if res.exact:
        t.add_row("mode", f"exact ({res.exact_support:,} joint count vectors at most)")
        if res.error_bound is not None and res.truncation is not None:
            # an infinite horizon whose strategy may read t: the law over H steps, not a solve
            t.add_row("law propagated over H steps (a strategy may depend on t), certified "
                      "error bound", f"H = {res.truncation:,}, {res.error_bound:.3g}")  # fmt: skip
        elif res.error_bound is not None:
            t.add_row("linear solve: iterations, certified error bound",
                      f"{res.iterations}, {res.error_bound:.3g}")  # fmt: skip
    else:
        t.add_row("episodes, seed", f"{res.episodes:,}, {res.seed}")
        if res.truncation is not None and res.bias_bound is not None:
            assert res.reward_bound is not None
            est = "" if res.reward_bound_exact else ", an estimate over a grid"
            t.add_row("episodes cut at H steps, bias bound",
                      f"H = {res.truncation:,}, gamma^H max|r| / (1 - gamma) = "
                      f"{num(res.bias_bound, '.3g')} (max|r| = {num(res.reward_bound, '.6g')}"
                      f"{est})")  # fmt: skip
    t.add_row("mean return", value(res.mean))
    t.add_row("standard error", value(res.stderr))
    t.add_row("95% CI", f"[{num(res.ci95[0], '.6f')}, {num(res.ci95[1], '.6f')}]")
    if learned is not None:  # a learned solution: no value tables, its certificates instead
        t.add_row("Blue's certified guarantee", value(learned["blue"]))
        t.add_row("Red's certified guarantee", value(learned["red"]))
    else:
        t.add_row("coordinator lower value", value(res.lower_value))
        t.add_row("coordinator upper value", value(res.upper_value))
        t.add_row("mean - lower", value(res.gap))
    t.add_row("time", f"{res.seconds:.2f} s")
    return t
