"""``mftg finite GAME.yaml|RESULT.h5``: the finite-population game's own value (issue 12)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from ..coordinator.solution import Solution
    from ..finite.teamspace import Agents
    from ..finite.value import FloatArray, IntArray
    from ..game.compiled import CompiledGame, Team

from ..errors import echo_number
from .app import (
    JsonFlag,
    MaxIterationsOpt,
    MaxMemoryOpt,
    MaxStatesOpt,
    Mu0Opt,
    N1Opt,
    N2Opt,
    NTotalOpt,
    Nu0Opt,
    ToleranceOpt,
    app,
    fail,
    out,
    parse_agents,
    parse_bytes,
    parse_total,
)
from .tables import TextTable, num, print_table

#: the first bytes of every HDF5 file
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


def _is_hdf5(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            return f.read(8) == _HDF5_MAGIC
    except OSError:
        return False  # load_game reports the problem with the file


def _is_stream(path: Path) -> bool:
    """A pipe, FIFO, socket or device (``/dev/stdin`` under ``cat game.yaml |``): it can be read
    once only, so it is not sniffed for HDF5 (which needs a seekable file anyway)."""
    import os
    import stat

    try:
        return not stat.S_ISREG(os.stat(path).st_mode) and not path.is_dir()
    except OSError:
        return False  # load_game reports the problem with the file


def _read_source(source: Path) -> tuple[Solution | None, CompiledGame]:
    """``(solution or None, game)`` from a results file or a game file; ``-``, ``/dev/stdin``
    or another pipe is a game file read once, as every command reads one."""
    if str(source) == "-" or _is_stream(source):
        from ..game.compile import compile_game
        from ..game.yamlload import read_text

        path = Path("/dev/stdin") if str(source) == "-" else source
        name = "<stdin>" if str(source) == "-" else str(source)
        return None, compile_game(read_text(path, "game file"), name)
    if _is_hdf5(source):
        from ..runtime.results_file import read_solution

        return read_solution(source, load_policies=False)  # values suffice
    from ..game.compile import load_game

    return None, load_game(source)


@app.command(short_help="The finite game's own value J^N (pure_lower, value, pure_upper).")
def finite(
    source: Annotated[
        Path, typer.Argument(help="A game file (- or /dev/stdin: read from a pipe), or a "
                             "results file written by `mftg solve`.")
    ],
    n: NTotalOpt = None,
    n1: N1Opt = None,
    n2: N2Opt = None,
    mu0: Mu0Opt = None,
    nu0: Nu0Opt = None,
    max_states: MaxStatesOpt = 20_000,
    max_memory: MaxMemoryOpt = None,
    tolerance: ToleranceOpt = None,
    max_iterations: MaxIterationsOpt = None,
    as_json: JsonFlag = False,
) -> None:
    """The finite game's value with N1 Blue and N2 Red agents, by backward induction over joint
    count states: pure_lower (max-min over deterministic team strategies), value (mixed
    allocations, one LP per state) and pure_upper. A discounted infinite horizon iterates the
    same operators (Shapley's value iteration) to a certified --tolerance. With a results file,
    also the coordinator strategies' worst values (exact best responses) and their
    suboptimality brackets."""
    import json

    from ..finite import rollouts
    from ..finite.teamspace import resolve_population
    from .linear_quadratic import is_lq_source, lq_finite

    if is_lq_source(source):  # closed form: the options of the count-state solver mean nothing
        given = {"--mu0": mu0, "--nu0": nu0, "--max-memory": max_memory,
                 "--max-states": None if max_states == 20_000 else max_states,
                 "--tolerance": tolerance, "--max-iterations": max_iterations}  # fmt: skip
        lq_finite(source, n, n1, n2, as_json, given)
        return
    if n is not None and (n1 is not None or n2 is not None):
        fail("--n: give either --n or both --n1 and --n2, not both")
    if n is None and (n1 is None or n2 is None):
        fail("--n: give the population size: --n N, or --n1 N1 --n2 N2")
    total, a1, a2 = parse_total(n), parse_agents(n1, "--n1"), parse_agents(n2, "--n2")
    if max_states <= 0:
        fail(f"--max-states: must be positive, not {max_states}")
    if tolerance is not None and not tolerance > 0:  # nan too
        fail(f"--tolerance: must be a positive number, not {echo_number(tolerance)}")
    if max_iterations is not None and max_iterations < 1:
        fail(f"--max-iterations: must be at least 1, not {max_iterations}")
    limit = parse_bytes(max_memory, "--max-memory")
    solution, game = _read_source(source)
    agents1, agents2 = resolve_population(game, total, a1, a2)
    from .gap import initial_of

    mu = (rollouts.parse_distribution(mu0, game.blue, "--mu0") if mu0 is not None
          else initial_of(game.blue, "--mu0"))  # fmt: skip
    nu = (rollouts.parse_distribution(nu0, game.red, "--nu0") if nu0 is not None
          else initial_of(game.red, "--nu0"))  # fmt: skip
    if (tolerance is not None or max_iterations is not None) and game.horizon is not None:
        fail(f"--tolerance/--max-iterations: only for an infinite horizon ({game.name} has "
             f"T = {game.horizon})")  # fmt: skip
    report = finite_report(game, solution, agents1, agents2, max_states, limit, mu, nu,
                           1e-9 if tolerance is None else tolerance, max_iterations)  # fmt: skip
    if as_json:
        out.print_json(json.dumps(report))
        return
    print_table(out, _table(report))


def finite_report(
    game: CompiledGame,
    solution: Solution | None,
    n1: Agents,
    n2: Agents,
    max_states: int,
    max_memory: int | None,
    mu0: FloatArray | None = None,
    nu0: FloatArray | None = None,
    tolerance: float = 1e-9,
    max_iterations: int | None = None,
) -> dict[str, object]:
    """The plain dictionary behind the command's output (the README's JSON keys). ``n1``,
    ``n2``: each team's agents (split by the shares) or sizes per sub-population. ``mu0:
    (X,)``, ``nu0: (Y,)``: the initial mean fields (default: the game's), rounded to counts by
    largest remainder (within each sub-population's block)."""
    import time

    from ..finite.teamspace import TeamSpace, populations_json
    from ..finite.value import (
        blue_suboptimality,
        coordinator_worst,
        finite_value,
        red_suboptimality,
    )

    start = time.perf_counter()
    sb, sr = TeamSpace.of(game.blue, n1, "--n1"), TeamSpace.of(game.red, n2, "--n2")
    k0 = None if mu0 is None else sb.round(mu0)
    l0 = None if nu0 is None else sr.round(nu0)
    fv = finite_value(game, sb.sizes, sr.sizes, k0, l0, max_states=max_states,
                      max_memory=max_memory, tolerance=tolerance,
                      max_iterations=max_iterations)  # fmt: skip
    pops = populations_json([(game.blue, sb), (game.red, sr)])
    rep: dict[str, object] = {
        "n1": sb.n,
        "n2": sr.n,
        **({"populations": pops} if pops else {}),
        "blue_counts": fv.blue0.tolist(),
        "red_counts": fv.red0.tolist(),
        "pure_lower": fv.pure_lower,
        "value": fv.value,
        "pure_upper": fv.pure_upper,
        "blue_first": _named(fv.blue_first, game.blue),
        "red_first": _named(fv.red_first, game.red),
        "blue_mixed": [{"p": p, "allocation": _named(a, game.blue)} for p, a in fv.blue_mixed],
        "red_mixed": [{"p": p, "allocation": _named(a, game.red)} for p, a in fv.red_mixed],
        "states": fv.states,
        "reachable": fv.reachable,
        "lps": fv.lps,
        **game.kind.to_json(),
    }
    if fv.stationary:  # the certified stop of the infinite horizon
        rep |= {"iterations": fv.iterations, "residual": fv.residual,
                "error_bound": fv.error_bound, "error_bounds": fv.error_bounds}  # fmt: skip
    if solution is not None:
        blue_worst, red_worst = coordinator_worst(game, solution, fv, max_states, max_memory)
        rep["blue_worst"] = blue_worst
        rep["red_worst"] = red_worst
        rep["blue_suboptimality"] = list(blue_suboptimality(fv, blue_worst))
        rep["red_suboptimality"] = list(red_suboptimality(fv, red_worst))
    rep["seconds"] = time.perf_counter() - start
    return rep


def _named(alloc: IntArray, team: Team) -> dict[str, dict[str, int]]:
    """``(S, A)`` action counts as ``{state: {action: count}}`` (available actions only)."""
    return {
        s: {u: int(alloc[i, j]) for j, u in enumerate(team.actions) if team.available[i, j]}
        for i, s in enumerate(team.states)
    }


def _table(rep: dict[str, object]) -> TextTable:
    def alloc(a: object) -> str:
        assert isinstance(a, dict)
        return "; ".join(
            f"{s}: " + ", ".join(f"{k} {u}" for u, k in acts.items() if k) or f"{s}: -"
            for s, acts in a.items()
            if any(acts.values())
        )

    t = TextTable([("quantity", "left"), ("value", "left")], show_header=False,
                  title=f"finite game: N1={rep['n1']} Blue, N2={rep['n2']} Red agents")  # fmt: skip
    if "populations" in rep:
        from .evaluate import sizes_text

        pops = rep["populations"]
        assert isinstance(pops, dict)
        t.add_row("agents per sub-population", sizes_text(pops))
    infinite = rep.get("horizon") == "infinite"
    if infinite or rep.get("discount", 1.0) != 1.0:
        kind = "infinite" if infinite else f"T = {rep['horizon']}"
        t.add_row("horizon, discount", f"{kind}, gamma = {rep['discount']:g}")
    from .tables import by_population

    def counts(team: str) -> str:  # a team of sub-populations block by block, named
        cs, pops = rep[f"{team}_counts"], rep.get("populations")
        assert isinstance(cs, list)
        of = pops.get(team) if isinstance(pops, dict) else None
        return f"[{by_population([str(c) for c in cs], of)}]"

    t.add_row("initial counts", f"blue {counts('blue')}, red {counts('red')}")
    for key, what in (
        ("pure_lower", "max-min, deterministic teams"),
        ("value", "matrix-game value, mixed allocations"),
        ("pure_upper", "min-max, deterministic teams"),
    ):
        v = rep[key]
        assert isinstance(v, float)
        t.add_row(f"{key}", f"{num(v, '.6f')}  ({what})")
    t.add_row("Blue's first allocation (max-min)", alloc(rep["blue_first"]))
    t.add_row("Red's first allocation (min-max)", alloc(rep["red_first"]))
    for side in ("blue", "red"):
        mixed = rep[f"{side}_mixed"]
        assert isinstance(mixed, list)
        if len(mixed) > 1:
            parts = [f"{m['p']:.4f}: {alloc(m['allocation'])}" for m in mixed]
            t.add_row(f"{side.capitalize()}'s optimal mixture", " | ".join(parts))
    if "blue_worst" in rep:
        bw, rw = rep["blue_worst"], rep["red_worst"]
        bs, rs = rep["blue_suboptimality"], rep["red_suboptimality"]
        assert isinstance(bw, float) and isinstance(rw, float)
        assert isinstance(bs, list) and isinstance(rs, list)
        t.add_row("Blue maxmin, worst (exact best response)", num(bw, ".6f"))
        t.add_row("Blue suboptimality [pure_lower, value] - worst",
                  f"[{num(bs[0], '.6g')}, {num(bs[1], '.6g')}]")  # fmt: skip
        t.add_row("Red minmax, worst (exact best response)", num(rw, ".6f"))
        t.add_row("Red suboptimality worst - [pure_upper, value]",
                  f"[{num(rs[0], '.6g')}, {num(rs[1], '.6g')}]")  # fmt: skip
    if infinite:
        t.add_row("joint count states", f"{rep['states']:,} (the closed set reachable from the "
                  "start)")  # fmt: skip
        eb, res = rep["error_bound"], rep["residual"]
        assert isinstance(eb, float) and isinstance(res, float)
        its = f"{rep['iterations']:,}, {num(eb, '.3g')}"
        t.add_row("iterations, certified error bound", f"{its} (last change {num(res, '.3g')})")
    else:
        t.add_row("joint count states", f"{rep['states']:,} (per t: {rep['reachable']})")
    t.add_row("LPs (stage games without a pure saddle)", f"{rep['lps']:,}")
    secs = rep["seconds"]
    assert isinstance(secs, float)
    t.add_row("time", f"{secs:.2f} s")
    return t
