"""``mftg learn GAME``: train both teams' coordination strategies, certify them, write them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from .app import JsonFlag, QuietFlag, app, err, fail, out
from .tables import TextTable, num, print_table


@app.command(short_help="Learn coordination strategies for games past the grid, certified.")
def learn(
    game_file: Annotated[Path, typer.Argument(help="Game file (YAML).", metavar="GAME")],
    seed: Annotated[
        int,
        typer.Option("--seed", help="Seed of the weights' initialization and of the training "
                     "starts (same seed and iterations, same machine: same weights)."),
    ] = 0,
    budget: Annotated[
        float | None,
        typer.Option("--budget", help="Wall-clock cap in seconds (default sized to the game: "
                     "600, or 1200 for more than 8 states in all; printed). Training stops "
                     "early when reached, and the file says so."),
    ] = None,
    iterations: Annotated[
        int | None,
        typer.Option("--iterations", help="Training iterations (default sized to the game)."),
    ] = None,
    certify: Annotated[
        bool,
        typer.Option("--certify/--no-certify", help="Certify both learned strategies when "
                     "training ends (default: on; gap needs the certificates)."),
    ] = True,
    output: Annotated[
        Path | None,
        typer.Option("--output", "-o", help="Results file (default: results/<name>-learned.h5)."),
    ] = None,
    as_json: JsonFlag = False,
    quiet: QuietFlag = False,
) -> None:
    """Train Blue's and Red's coordination strategies (networks (t, mu, nu) -> local policy)
    by robust policy optimization through the mean-field dynamics, each against best
    responses found in an inner loop; then certify each (its value against the opponent's best
    response: exact on a grid where one fits, a search bound elsewhere) and write a results
    file of kind "learned"."""
    from ..game.compile import load_game
    from ..runtime.learning import default_output, learn_options, run_learn
    from ..runtime.outputs import check_writable
    from .linear_quadratic import is_lq_source

    if as_json and quiet:
        fail("--json and --quiet: choose one")
    if is_lq_source(game_file):
        fail(f"{game_file}: a linear-quadratic game is solved in closed form: mftg solve "
             f"{game_file} (learning is for finite-state games past the grid)")  # fmt: skip
    game = load_game(game_file)
    opts = learn_options(game, iterations=iterations, seed=seed, budget=budget)
    path = default_output(game) if output is None else output
    check_writable(path)
    if not (as_json or quiet):
        err.print(f"learn: {game.name}, {opts.iterations} iterations, seed {seed}, budget "
                  f"{opts.budget:g} s (first, JAX compiles the training step: seconds to a "
                  "minute, by the game's size)",
                  highlight=False)  # fmt: skip
    if as_json or quiet:
        sol = run_learn(game, opts, path, certify=certify)
    else:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(),
                      console=err, transient=True) as bar:  # fmt: skip
            task = bar.add_task("learn: compiling", total=opts.iterations)

            def progress(done: int, total: int, blue: float, red: float) -> None:
                bar.update(task, completed=done, total=total,
                           description=f"learn {done}/{total}: blue secures <= {blue:.6f}, red "
                           f"concedes >= {red:.6f} (search bounds from the initial pair)")

            def certifying(stage: str, done: int, total: int) -> None:
                bar.update(task, description=f"certify: {stage}", completed=done, total=total)

            sol = run_learn(game, opts, path, certify=certify, progress=progress,
                            certify_progress=certifying)  # fmt: skip
    summary = _summary(sol, path)
    if quiet:
        out.print(str(path), highlight=False, soft_wrap=True)
    elif as_json:
        out.print_json(json.dumps(summary))
    else:
        print_table(out, _table(summary))


def _summary(sol: Any, path: Path) -> dict[str, Any]:
    last = sol.curve[-1].tolist() if sol.curve.size else None
    return {
        "output": str(path), "game": sol.game_name, "seed": sol.seed,
        "iterations": int(sol.curve.shape[0]), "seconds": sol.seconds,
        "stopped": sol.options.get("stopped"),
        "search_bounds": None if last is None else {"blue": last[2], "red": last[3]},
        "certificates": sol.certificates or None,
    }  # fmt: skip


def _table(s: dict[str, Any]) -> TextTable:
    t = TextTable([("quantity", "left"), ("value", "left")], show_header=False,
                  title=f"learn: {s['game']}")  # fmt: skip
    t.add_row("iterations, seed", f"{s['iterations']}, {s['seed']}")
    t.add_row("training time", f"{s['seconds']:.1f} s")
    if s["stopped"]:
        t.add_row("stopped early", str(s["stopped"]))
    c = s["certificates"]
    if c:
        from ..certificates.core import exploitability_words, guarantee_words

        for side in ("blue", "red"):
            x = c[side]
            kind = "exact" if x["exact"] else "not exact"
            t.add_row(f"{side}: guaranteed ({guarantee_words(side, bool(x['exact']))})",
                      f"{num(x['guaranteed'], '.6f')} ({kind}, {x['method']})")
        t.add_row(exploitability_words(bool(c["blue"]["exact"]), bool(c["red"]["exact"])),
                  num(c["exploitability"], ".6f"))  # fmt: skip
    else:
        t.add_row("certificates", "none (--no-certify): mftg certify " + s["output"])
    t.add_row("written", s["output"])
    return t
