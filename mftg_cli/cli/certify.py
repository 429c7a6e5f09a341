"""``mftg certify RESULT_OR_GAME``: what a team strategy guarantees against a best response."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from .app import (
    JsonFlag,
    MaxStatesOpt,
    Mu0Opt,
    N1Opt,
    N2Opt,
    Nu0Opt,
    QuietFlag,
    SeedOpt,
    ToleranceOpt,
    app,
    err,
    fail,
    out,
    parse_agents,
)
from .tables import TextTable, num, print_table

_SPEC = (
    "{team} strategy to certify: {own} (a grid results file's own, its default; a learned "
    "file's: learned), uniform, "
    "policy:FILE, ... as evaluate takes them; with a game file, only the teams given are "
    "certified."
)


@app.command(short_help="Certify team strategies: their value against an exact best response.")
def certify(
    source: Annotated[
        Path,
        typer.Argument(help="Results file of `mftg solve` or `mftg learn` (its strategies), or "
                       "a game file."),
    ],
    blue: Annotated[
        str | None,
        typer.Option("--blue", help=_SPEC.format(team="Blue's", own="maxmin")),
    ] = None,
    red: Annotated[
        str | None,
        typer.Option("--red", help=_SPEC.format(team="Red's", own="minmax")),
    ] = None,
    mu0: Mu0Opt = None,
    nu0: Nu0Opt = None,
    n1: N1Opt = None,
    n2: N2Opt = None,
    against: Annotated[
        Path | None,
        typer.Option(
            "--against",
            help="A results file of the same game: each certificate against its lower (Blue) "
            "and upper (Red) value at the initial pair.",
        ),
    ] = None,
    resolution: Annotated[
        int | None,
        typer.Option(
            "--resolution",
            "-r",
            help="Resolution R of the joint grid the best response is computed on (default: "
            "the results file's, else the game's solver.resolution).",
        ),
    ] = None,
    method: Annotated[
        str,
        typer.Option(
            "--method",
            help="auto (the grid where the joint grid fits, else the search), grid or search.",
        ),
    ] = "auto",
    check: Annotated[
        bool,
        typer.Option(
            "--check/--no-check",
            help="Measure the grid's interpolation error at a second resolution (default: on).",
        ),
    ] = True,
    seed: SeedOpt = 0,
    starts: Annotated[
        int, typer.Option("--starts", help="Search: starts (uniform, pure actions, random).")
    ] = 32,  # certificates.core.DEFAULT_STARTS (tests check they agree)
    iterations: Annotated[
        int, typer.Option("--iterations", help="Search: gradient steps per start.")
    ] = 200,  # certificates.core.DEFAULT_ITERATIONS
    tolerance: ToleranceOpt = None,
    max_states: MaxStatesOpt = 20_000,
    output: Annotated[
        Path | None,
        typer.Option("--output", "-o", help="Also write the certificate's JSON to PATH."),
    ] = None,
    as_json: JsonFlag = False,
    quiet: QuietFlag = False,
) -> None:
    """Certify team strategies: each one's guaranteed value (its value against the opponent's
    best response in the coordinator game, and in the finite game with --n1/--n2) and the
    exploitability, the gap between the two."""
    from ..api import _is_results_file  # the HDF5 signature test the API's `game` uses
    from ..certificates import certify_pair, refuse_best_response
    from ..coordinator.solution import Solution
    from ..finite.rollouts import parse_distribution
    from ..finite.strategies import make_strategy
    from ..finite.teamspace import resolve_population
    from ..game.compile import load_game
    from ..game.kind import DEFAULT_TOLERANCE
    from ..runtime.outputs import check_writable
    from ..runtime.results_file import (
        is_learned_results,
        read_learned_solution,
        read_solution,
    )

    problems = []
    if (n1 is None) != (n2 is None):
        problems.append("--n1: give both --n1 and --n2 for the finite game's certificate")
    if starts < 1:
        problems.append(f"--starts: must be at least 1, not {starts}")
    if iterations < 0:
        problems.append(f"--iterations: must be at least 0, not {iterations}")
    if seed < 0:
        problems.append(f"--seed: must be a non-negative integer, not {seed}")
    if resolution is not None and resolution < 1:
        problems.append(f"--resolution: must be at least 1, not {resolution}")
    if method not in ("auto", "grid", "search"):
        problems.append(f"--method: must be auto, grid or search, not {method!r}")
    if quiet and output is None:
        problems.append("--quiet: prints only the files written; give --output PATH")
    if max_states <= 0:
        problems.append(f"--max-states: must be positive, not {max_states}")
    if problems:
        fail(problems)
    if output is not None:
        check_writable(output)
    from .linear_quadratic import is_lq_source, lq_certify

    if is_lq_source(source):  # exact in closed form: the grid's and the search's options go
        lq_given = {"--mu0": mu0, "--nu0": nu0, "--against": against,
                    "-r/--resolution": resolution, "--no-check": not check,
                    "--method": None if method == "auto" else method, "--seed": seed or None,
                    "--starts": None if starts == 32 else starts,
                    "--iterations": None if iterations == 200 else iterations,
                    "--tolerance": tolerance,
                    "--max-states": None if max_states == 20_000 else max_states}  # fmt: skip
        _emit(lq_certify(source, blue, red, n1, n2, lq_given), output, as_json, quiet)
        return
    solution: Any = None
    if _is_results_file(source) and is_learned_results(source):
        solution, game = read_learned_solution(source)
        specs: dict[str, str | None] = {"blue": blue or "learned", "red": red or "learned"}
    elif _is_results_file(source):
        solution, game = read_solution(source, load_policies=False)
        specs = {"blue": blue or "maxmin", "red": red or "minmax"}
    else:
        game = load_game(source)
        if blue is None and red is None:
            fail(f"{source}: a game file: give --blue and/or --red strategies to certify")
        specs = {"blue": blue, "red": red}
    sol_against = None
    if against is not None:
        sol_against, _ = read_solution(against, load_policies=False)
    mu = parse_distribution(mu0, game.blue, "--mu0") if mu0 is not None else None
    nu = parse_distribution(nu0, game.red, "--nu0") if nu0 is not None else None
    for name, given, team in (("--mu0", mu, game.blue), ("--nu0", nu, game.red)):
        if given is None and team.initial is None:
            fail(f"{name}: the game file has no {team.name}.initial; give {name}")
    m = mu if mu is not None else game.blue.initial
    v = nu if nu is not None else game.red.initial
    agents: tuple[Any, Any] = (None, None)
    if n1 is not None and n2 is not None:
        agents = resolve_population(game, None, parse_agents(n1, "--n1"),
                                    parse_agents(n2, "--n2"))  # fmt: skip
    for side, spec in specs.items():
        refuse_best_response(spec, side)
    strategies: dict[str, Any] = {
        side: None if spec is None else make_strategy(spec, side, game, solution)
        for side, spec in specs.items()
    }
    R = None
    if resolution is not None:
        R = (resolution, resolution)
    elif isinstance(solution, Solution):
        R = (solution.resolution_blue, solution.resolution_red)
    options: dict[str, Any] = dict(
        method=method, resolution=R, check=check, seed=seed, starts=starts,
        iterations=iterations, n1=agents[0], n2=agents[1], max_states=max_states,
        tolerance=DEFAULT_TOLERANCE if tolerance is None else tolerance,
    )  # fmt: skip
    assert m is not None and v is not None
    if as_json or quiet:
        report = certify_pair(game, strategies, m, v, sol_against, **options)
    else:
        from rich.progress import Progress

        with Progress(console=err, transient=True) as bar:
            task = bar.add_task("certify", total=None)

            def progress(stage: str, done: int, total: int) -> None:
                bar.update(task, description=stage, completed=done, total=total)

            report = certify_pair(game, strategies, m, v, sol_against, progress=progress,
                                  **options)  # fmt: skip
    _emit(report.to_json(), output, as_json, quiet)


def _emit(data: dict[str, Any], output: Path | None, as_json: bool, quiet: bool) -> None:
    """The certificates to ``--output`` (atomically), then to stdout: the table, the JSON
    (``--json``) or only the file written (``--quiet``)."""
    from ..runtime.outputs import write_atomic

    if output is not None:
        text = json.dumps(data, indent=2) + "\n"

        def write(tmp: Path) -> None:
            tmp.write_text(text, encoding="utf-8")

        write_atomic(output, write)
    if quiet:
        out.print(str(output), highlight=False, soft_wrap=True)
    elif as_json:
        out.print_json(json.dumps(data))
    else:
        print_table(out, _table(data))


def _table(data: dict[str, Any]) -> TextTable:
    from ..certificates.core import exploitability_words, guarantee_words

    t = TextTable([("quantity", "left"), ("value", "left")], show_header=False,
                  title=f"certify: {data['game']}")  # fmt: skip
    for side in ("blue", "red"):
        c = data[side]
        if c is None:
            continue
        what = guarantee_words(side, bool(c["exact"]))
        t.add_row(f"{side}: strategy", str(c["strategy"]))
        t.add_row(f"{side}: guaranteed ({what})", num(c["guaranteed"], ".6f"))
        t.add_row(f"{side}: exact, method", f"{'yes' if c['exact'] else 'no (a bound)'}, "
                  f"{c['method']}")  # fmt: skip
        if "interpolation_error" in c:
            chk = c["interpolation_check"]
            t.add_row(f"{side}: interpolation error (measured at R={chk['resolution']})",
                      num(c["interpolation_error"], ".3g"))  # fmt: skip
        if c.get("error_bound"):
            t.add_row(f"{side}: value iteration error bound", num(c["error_bound"], ".3g"))
        t.add_row(f"{side}: safe-side bound", num(c["bound"], ".6f"))
        f = c.get("finite")
        if f is not None:
            t.add_row(f"{side}: finite game N1={f['n1']}, N2={f['n2']}",
                      f"{num(f['guaranteed'], '.6f')} ({f['method'].partition(': ')[2]})")
    if data["exploitability"] is not None:
        t.add_row(exploitability_words(bool(data["blue"]["exact"]), bool(data["red"]["exact"])),
                  num(data["exploitability"], ".6f"))  # fmt: skip
    a = data.get("against")
    if a is not None:
        t.add_row("against: lower, upper", f"{num(a['lower'], '.6f')}, {num(a['upper'], '.6f')}")
        if "blue_below_lower" in a:
            t.add_row("blue: below the lower value by", num(a["blue_below_lower"], ".6f"))
        if "red_above_upper" in a:
            t.add_row("red: above the upper value by", num(a["red_above_upper"], ".6f"))
    return t
