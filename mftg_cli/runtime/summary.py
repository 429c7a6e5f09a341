"""A plain-text summary of a compiled game, printed by ``mftg validate``."""

from __future__ import annotations

import math

from ..arrays import FloatArray
from ..coordinator import product
from ..coordinator.simplex import grid_size
from ..game.compiled import CompiledGame, Team, TeamResolution
from ..game.schema import share_name


def game_summary(game: CompiledGame) -> str:
    """Name, description, horizon, rho, both teams and the grid sizes at the default resolution.

    The resolution is the file's ``solver.resolution`` when set, else
    :func:`mftg_cli.coordinator.product.default_team_resolution` (for a team of one population,
    :func:`mftg_cli.coordinator.simplex.default_resolution` of its number of states). A team of
    several sub-populations lists each (share, states, actions, grid), the names under which
    expressions read the shares (``share_blue_fast``) and its product grid.
    """
    res: tuple[TeamResolution, TeamResolution]
    if game.default_resolution is not None:
        res, origin = game.default_resolution, "from the file's solver.resolution"
    else:
        res = (
            product.default_team_resolution(game.blue),
            product.default_team_resolution(game.red),
        )
        origin = "the default for these numbers of states"
    lines = [f"{game.name}  ({game.source_path})"]
    if game.description:
        lines.append(f"  {game.description.splitlines()[0].strip()}")
    lines.append(f"{_horizon_line(game)}, rho = {game.rho:g}")
    sizes = []
    for team, symbol, r in ((game.blue, "mu", res[0]), (game.red, "nu", res[1])):
        lines += _team_lines(team, symbol, r)
        sizes.append(product.team_grid_size(team, r))
    described = f"{product.describe(game.blue, res[0])}/{product.describe(game.red, res[1])}"
    lines.append(
        f"joint grid: {sizes[0]} x {sizes[1]} = {sizes[0] * sizes[1]} mean-field pairs "
        f"(resolution {described}, {origin})"
    )
    return "\n".join(lines)


def _horizon_line(game: CompiledGame) -> str:
    """``horizon T = 2 (decisions at t = 0..1)``, with the discount when there is one, or the
    infinite horizon's stationary objective."""
    kind = game.kind
    if kind.horizon is None:
        return f"horizon: infinite, discount gamma = {kind.discount:g} (stationary policies)"
    T = kind.horizon
    steps = "t = 0" if T == 1 else f"t = 0..{T - 1}"
    disc = f", discount gamma = {kind.discount:g}" if kind.discounted else ""
    return f"horizon T = {T} (decisions at {steps}){disc}"


def _team_lines(team: Team, symbol: str, resolution: TeamResolution) -> list[str]:
    if team.written_populations:
        return _population_lines(team, symbol, resolution)
    assert isinstance(resolution, int)
    # counted, not enumerated: 30 states with 3 actions each are 2e14 policies
    n_pure = math.prod(int(c) for c in team.available.sum(axis=1))
    out = [
        f"{team.name}: {team.n_states} state{_s(team.n_states)} ({', '.join(team.states)}), "
        f"{team.n_actions} action{_s(team.n_actions)} ({', '.join(team.actions)}), "
        f"{n_pure:,} pure local polic{'y' if n_pure == 1 else 'ies'}"
    ]
    if not team.available.all():
        avail = "; ".join(
            f"{s}: {', '.join(a for a, ok in zip(team.actions, row, strict=True) if ok)}"
            for s, row in zip(team.states, team.available, strict=True)
        )
        out.append(f"  available actions: {avail}")
    init = "not given" if team.initial is None else _vec(team.initial)
    out.append(f"  initial {symbol}0 = {init}")
    flags = (("mu", team.uses_mu), ("nu", team.uses_nu), ("t", team.uses_t))
    deps = [n for n, used in flags if used]
    out.append(f"  kernel depends on: {', '.join(deps) if deps else 'nothing (constant)'}")
    g = grid_size(team.n_states, resolution)
    out.append(f"  grid: resolution {resolution}, {g} point{_s(g)}")
    return out


def _population_lines(team: Team, symbol: str, resolution: TeamResolution) -> list[str]:
    """A team of sub-populations: each with its share, states, actions, pure local policies,
    initial distribution and grid; then the team's kernel dependence and product grid."""
    pops = team.populations
    Rs = product.resolutions(team, resolution)
    shares = ", ".join(f"{p.name} {p.share:g}" for p in pops)
    out = [f"{team.name}: {len(pops)} sub-population{_s(len(pops))} (shares {shares}), "
           f"{team.n_states} states in all"]  # fmt: skip
    named = ", ".join(f"{share_name(team.name, p.name)} = {p.share:g}" for p in pops)
    out.append(f"  shares in expressions: {named}")
    sizes = []
    for k, (p, r) in enumerate(zip(pops, Rs, strict=True)):
        avail = team.population_available(k)
        n_pure = math.prod(int(c) for c in avail.sum(axis=1))
        states, actions = team.states[p.states], team.actions[p.actions]
        out.append(
            f"  {p.name} (share {p.share:g}): {p.n_states} state{_s(p.n_states)} "
            f"({', '.join(states)}), {p.n_actions} action{_s(p.n_actions)} "
            f"({', '.join(actions)}), {n_pure:,} pure local polic{'y' if n_pure == 1 else 'ies'}"
        )
        if not avail.all():
            rows = "; ".join(
                f"{s}: {', '.join(a for a, ok in zip(actions, row, strict=True) if ok)}"
                for s, row in zip(states, avail, strict=True)
            )
            out.append(f"    available actions: {rows}")
        init = "not given" if p.initial is None else _vec(p.initial)
        g = grid_size(p.n_states, r)
        sizes.append(g)
        out.append(f"    initial {symbol}0[{p.name}] = {init}; grid: resolution {r}, {g} "
                   f"point{_s(g)}")  # fmt: skip
    flags = (("mu", team.uses_mu), ("nu", team.uses_nu), ("t", team.uses_t))
    deps = [n for n, used in flags if used]
    out.append(f"  kernel depends on: {', '.join(deps) if deps else 'nothing (constant)'}")
    total = math.prod(sizes)
    out.append(f"  grid: {' x '.join(map(str, sizes))} = {total} point{_s(total)} (the product "
               "of the sub-populations' grids)")  # fmt: skip
    return out


def _vec(v: FloatArray) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"


def _s(n: int) -> str:
    return "" if n == 1 else "s"
