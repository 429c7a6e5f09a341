"""One entry point for every figure kind: what ``mftg plot`` and ``mftg.plot`` both call.

:func:`figure_for` checks the request (which options the figure uses, ``t`` in range, the pair),
computes the figure's data (:class:`~mftg_cli.plots.common.Figure`: the arrays drawn) and returns
it with a function that draws it as a ``matplotlib.figure.Figure``. The CLI saves that figure
atomically; the API returns it to the caller.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..arrays import FloatArray
from ..coordinator.solution import Solution
from ..coordinator.solver import MAX_STEPS
from ..errors import UserError
from ..game.compiled import CompiledGame
from ..learned.solution import LearnedSolution
from .common import Figure

WHATS = ("values", "reachable", "trajectory", "gap", "convergence")
#: the figures each option is used by (any other figure refuses it)
USED_BY = {
    "slice": ("values",),
    "surface": ("values",),
    "t": ("values", "reachable"),
    "mu": ("values", "reachable", "trajectory"),
    "nu": ("values", "reachable", "trajectory"),
    "n": ("gap",),
    "steps": ("trajectory",),
    "over": ("values",),
}


def figure_for(
    game: CompiledGame,
    sol: Solution,
    what: str,
    *,
    t: Sequence[int] | None = None,
    mu: FloatArray | None = None,
    nu: FloatArray | None = None,
    slice_: str | None = None,
    surface: bool = False,
    ns: Sequence[int] | None = None,
    steps: int | None = None,
    cli: bool = True,
    over: str | None = None,
) -> tuple[Figure, Callable[[], Any]]:
    """``(data, render)`` of figure ``what`` (module docstring). ``t`` a list of times
    (``reachable``: one), ``mu: (X,)``/``nu: (Y,)`` probability vectors, ``slice_`` as
    ``"x1=0.7071"``, ``ns`` total populations (default: the gap study's choice), ``steps`` the
    trajectory's steps of a stationary solution (default 10), ``over`` the coordinates of a
    values slice (``"f1,y1"``: :mod:`mftg_cli.plots.slices`, what a game with a team of
    sub-populations draws by default). Messages name the options as the CLI does (``--t``), or
    as the API's arguments with ``cli=False``."""

    def name(option: str) -> str:
        return f"--{option}" if cli else option

    if what not in WHATS:
        raise UserError(f"{'WHAT' if cli else 'what'}: {what!r} is not a figure; choose one of "
                        f"{', '.join(WHATS)}")  # fmt: skip
    given = {"slice": slice_, "surface": surface or None, "t": t, "mu": mu, "nu": nu, "n": ns,
             "steps": steps, "over": over}  # fmt: skip
    for opt, val in given.items():
        if val is not None and what not in USED_BY[opt]:
            fail_opt = name(opt)
            raise UserError(f"{fail_opt}: not used by {what} (only by {', '.join(USED_BY[opt])})")
    _check_steps(game, steps, name)
    if t is not None and game.horizon is None:
        raise UserError(f"{name('t')}: a stationary solution (horizon: infinite) is the same at "
                        "every t; leave it out")  # fmt: skip
    if t is not None:
        assert game.horizon is not None
        last = game.horizon if what == "values" else game.horizon - 1
        for v in t:
            if not 0 <= v <= last:
                why = "the horizon T" if what == "values" else "T-1 (no decision at T)"
                raise UserError(f"{name('t')}: {v} is out of range: {what} is drawn at t in "
                                f"0..{last} ({why} = {last})")  # fmt: skip

    def pair() -> tuple[FloatArray, FloatArray]:
        return _pair_or_initial(game, mu, nu, name)

    product = game.blue.written_populations or game.red.written_populations
    if what == "values" and (product or over is not None):
        from . import slices as ps

        for opt, val in (("slice", slice_), ("surface", surface or None)):
            if val is not None:
                raise UserError(f"{name(opt)}: not for a slice of the values (a game of "
                                f"sub-populations, or {name('over')}): {name('over')} chooses "
                                f"the coordinates drawn, {name('mu')}/{name('nu')} fix the "
                                "others")  # fmt: skip
        data = ps.slice_data(game, sol, None if t is None else list(t), over, mu, nu)
        return data, lambda: ps.render_slice(data, game)
    if what == "values":
        from . import values as pv

        if mu is not None and nu is not None:
            raise UserError(f"{name('mu')}, {name('nu')}: give one: values are drawn over one "
                            "team's simplex at a fixed point of the other")  # fmt: skip
        sl = None if slice_ is None else pv.parse_slice(slice_, game)
        fix = ("blue", mu) if mu is not None else ("red", nu) if nu is not None else None
        data = pv.values_data(game, sol, None if t is None else list(t), sl, fix)
        if surface:  # refused before anything is drawn, as every bad request
            pv.check_surface(data)
        return data, lambda: pv.render_values(data, game, surface=surface)
    if what == "reachable":
        from . import reachable as pr

        if t is not None and len(t) != 1:
            raise UserError(f"{name('t')}: reachable sets are drawn at one t, not "
                            f"{','.join(map(str, t))}")  # fmt: skip
        data = pr.reachable_data(game, sol, 0 if t is None else t[0], *pair())
        return data, lambda: pr.render_reachable(data, game)
    if what == "trajectory":
        from . import trajectory as ptr

        data = ptr.trajectory_data(game, sol, *pair(), steps)
        return data, lambda: ptr.render_trajectory(data, game)
    if what == "convergence":
        from . import convergence as pc

        data = pc.convergence_data(game, sol)
        return data, lambda: pc.render_convergence(data, game)
    from ..finite import gap as gapmod
    from . import gap as pg

    report = gapmod.gap_study(game, sol, None if ns is None else list(ns))
    data = pg.gap_data(report)
    chosen = report.options.get("n_chosen")
    if chosen:
        data.notes.append(f"populations chosen: {chosen}")
    return data, lambda: pg.render_gap(data, report)


#: the figures of a learned results file (issue 29): it has networks, not value tables
LEARNED_WHATS = ("trajectory", "training", "gap")
#: the figures of a grid results file that need its value tables (refused for a learned one)
TABLE_WHATS = tuple(w for w in WHATS if w not in LEARNED_WHATS)


def _check_steps(game: CompiledGame, steps: int | None, name: Callable[[str], str]) -> None:
    """``steps`` (a stationary trajectory's length): 1..MAX_STEPS, and only for a stationary
    solution (a finite horizon's trajectories take its T)."""
    if steps is not None and not 1 <= steps <= MAX_STEPS:
        raise UserError(f"{name('steps')}: must be a whole number from 1 to {MAX_STEPS:,}, not "
                        f"{steps:,}")  # fmt: skip
    if steps is not None and game.horizon is not None:
        raise UserError(f"{name('steps')}: only for a stationary solution (horizon: infinite); "
                        f"{game.name}'s trajectories take its T = {game.horizon}")  # fmt: skip


def _pair_or_initial(
    game: CompiledGame, mu: FloatArray | None, nu: FloatArray | None, name: Callable[[str], str]
) -> tuple[FloatArray, FloatArray]:
    """The pair a figure starts from: ``mu``/``nu`` where given, else the game's initial mean
    fields (a UserError naming the option, by ``name``, when the game has none)."""
    got = []
    for p, team, opt in ((mu, game.blue, "mu"), (nu, game.red, "nu")):
        if p is None:
            if team.initial is None:
                raise UserError(f"{name(opt)}: the game has no {team.name}.initial; give "
                                f"{name(opt)}")  # fmt: skip
            p = np.asarray(team.initial, dtype=np.float64)
        got.append(np.asarray(p, dtype=np.float64))
    return got[0], got[1]


def learned_figure_for(
    game: CompiledGame,
    sol: LearnedSolution,
    what: str,
    *,
    mu: FloatArray | None = None,
    nu: FloatArray | None = None,
    ns: Sequence[int] | None = None,
    steps: int | None = None,
    cli: bool = True,
) -> tuple[Figure, Callable[[], Any]]:
    """``(data, render)`` of figure ``what`` of a learned solution: ``trajectory`` (both teams
    playing their networks from ``(mu, nu)``, default the initial pair;
    :func:`~mftg_cli.plots.trajectory.learned_trajectory_data`), ``training``
    (:mod:`mftg_cli.plots.training`) or ``gap`` (the networks in finite populations). Other
    figures need value tables and are refused, one line naming those that work."""

    def name(option: str) -> str:
        return f"--{option}" if cli else option

    if what in TABLE_WHATS:
        raise UserError(f"{'WHAT' if cli else 'what'}: {what} needs value tables, which a "
                        f"learned results file does not hold; it draws "
                        f"{', '.join(LEARNED_WHATS)}")  # fmt: skip
    if what not in LEARNED_WHATS:
        raise UserError(f"{'WHAT' if cli else 'what'}: {what!r} is not a figure of a learned "
                        f"results file; choose one of {', '.join(LEARNED_WHATS)}")  # fmt: skip
    used = {"mu": ("trajectory",), "nu": ("trajectory",), "steps": ("trajectory",),
            "n": ("gap",)}  # fmt: skip
    for opt, val in {"mu": mu, "nu": nu, "steps": steps, "n": ns}.items():
        if val is not None and what not in used[opt]:
            raise UserError(f"{name(opt)}: not used by {what} (only by {', '.join(used[opt])})")
    _check_steps(game, steps, name)
    if what == "training":
        from . import training as ptn

        data = ptn.training_data(sol, game)
        return data, lambda: ptn.render_training(data, sol)
    if what == "trajectory":
        from . import trajectory as ptr

        tdata = ptr.learned_trajectory_data(game, sol, *_pair_or_initial(game, mu, nu, name),
                                            steps)  # fmt: skip
        return tdata, lambda: ptr.render_trajectory(tdata, game)
    from ..finite import gap as gapmod
    from . import gap as pg

    report = gapmod.gap_study(game, sol, None if ns is None else list(ns))
    gdata = pg.gap_data(report)
    gdata.title = ("Suboptimality gap of the learned strategies (reference: their certified "
                   "guarantees)")  # fmt: skip
    chosen = report.options.get("n_chosen")
    if chosen:
        gdata.notes.append(f"populations chosen: {chosen}")
    return gdata, lambda: pg.render_gap(gdata, report)
