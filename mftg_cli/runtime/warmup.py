"""Compile (and cache) numba's kernels ahead of use: ``python -m mftg_cli.runtime.warmup``.

``python -m mftg_cli.runtime.warmup --quick`` (what ``make install`` runs) compiles the kernels
of the quick start's solve (a team of 2 states against a team of 2 states, Example 1's shapes:
about 1.5 min on 2 cores), so that the first ``mftg solve games/example1.yaml`` loads them; every
other kernel is compiled the first time a game needs it (the console script says so on stderr,
:mod:`mftg_cli.cli.compiling`), once per machine. Without ``--quick`` (``make warmup``, which the
test targets run first) every kernel is compiled: about 7 min the first time, seconds after, and
several test processes started together then never compile into an empty numba cache at the
same time (numba's cache is not safe against concurrent first compiles).

Code that starts several processes on one node (``mftg sweep``'s local processes, dask workers)
calls :func:`ensure_compiled` in each: it holds an exclusive file lock while it loads or
compiles every kernel, so at most one process compiles into the cache at a time and the others
then load what it wrote.
"""

from __future__ import annotations

import fcntl
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from ..coordinator.solver import one_step, solve, trajectory
from ..game.compile import compile_game


def _team(prefix: str, action: str, n: int, coupled: str | None) -> str:
    states = [f"{prefix}{i}" for i in range(1, n + 1)]
    rows = []
    for i, s in enumerate(states):
        nxt = states[(i + 1) % n]
        move = f'"0.5 + 0.2*{coupled}"' if coupled else "0.6"
        stay = f'"0.5 - 0.2*{coupled}"' if coupled else "0.4"
        rows.append(
            f"    {s}: {{{action}1: {{{s}: 1}}, {action}2: {{{nxt}: {move}, {s}: {stay}}}}}"
        )
    init = ", ".join(f"{s}: {1 / n if i else 1 - (n - 1) / n}" for i, s in enumerate(states))
    return (f"  states: [{', '.join(states)}]\n  actions: [{action}1, {action}2]\n"
            f"  initial: {{{init}}}\n  kernel:\n" + "\n".join(rows))  # fmt: skip


def _game(n: int, coupled: bool, horizon: str = "1") -> str:
    blue = _team("x", "u", n, "nu[y1]" if coupled else None)
    red = _team("y", "v", n, "mu[x1]" if coupled else None)
    disc = "discount: 0.5\n" if horizon == "infinite" else ""
    head = f"name: warmup\nhorizon: {horizon}\n{disc}rho: 0.5\n"
    return f'{head}blue:\n{blue}\nred:\n{red}\nreward: "mu[x1] - nu[y1]"\n'


def compile_quick() -> None:
    """The kernels of ``mftg solve`` on a 2-state x 2-state game with full policies and both
    trajectories, on a grid large enough for the parallel table kernels (Example 1's)."""
    game = compile_game(_game(2, True, "2"), "<warmup>")
    assert game.blue.initial is not None and game.red.initial is not None
    for r in (2, 200):  # R = 200: 201 x 201 pairs, above the serial tables' size
        sol = solve(game, r, r)
        for kind in ("lower", "upper"):
            trajectory(game, sol, game.blue.initial, game.red.initial, kind)


def compile_all() -> None:
    """Run every numba kernel once on tiny games (compiling it the first time, else loading)."""
    compile_quick()  # (its grid of 201 x 201 pairs takes the parallel table kernels too)
    for n, coupled in ((2, True), (3, True), (3, False), (4, False)):
        game = compile_game(_game(n, coupled), "<warmup>")
        sol = solve(game, 2, 2)
        assert game.blue.initial is not None and game.red.initial is not None
        one_step(game, sol, 0, game.blue.initial, game.red.initial, "lower")
    # the stationary solve's own kernel (evaluation sweeps)
    solve(compile_game(_game(2, True, "infinite"), "<warmup>"), 2, 2, tolerance=1e-6)
    # a team of two sub-populations: the product sets' kernel
    game = compile_game(_two_kinds(), "<warmup>")
    sol = solve(game, 2, 2)
    assert game.blue.initial is not None and game.red.initial is not None
    one_step(game, sol, 0, game.blue.initial, game.red.initial, "lower")


def _two_kinds() -> str:
    """:func:`_game` with Blue made of two 2-state sub-populations."""
    text = _game(2, True)
    red = text[text.index("red:") :]
    pops = []
    for name, share in (("A", 0.5), ("B", 0.5)):
        team = _team(name.lower(), "u", 2, "nu[y1]").replace("\n  ", "\n      ")
        pops.append(f"    {name}:\n      share: {share}\n    {team}")
    head = text[: text.index("blue:")]
    return head + "blue:\n  populations:\n" + "\n".join(pops) + "\n" + red.replace("x1", "a1")


_WARM = {"done": False}


def lock_path() -> Path:
    """The lock file shared by every process of this user on this node."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"mftg-numba-{uid}.lock"


def ensure_compiled() -> None:
    """:func:`compile_all` under an exclusive lock, once per process (safe under concurrency)."""
    if _WARM["done"]:
        return
    _locked(compile_all)
    _WARM["done"] = True


def _locked(work: Callable[[], None]) -> None:
    """``work()`` under the node-wide lock of :func:`lock_path`."""
    with open(lock_path(), "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            work()
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def main(argv: list[str] | None = None) -> None:
    args = sys.argv[1:] if argv is None else argv
    if args not in ([], ["--quick"]):
        raise SystemExit("usage: python -m mftg_cli.runtime.warmup [--quick]")
    t0 = time.perf_counter()
    if args:
        _locked(compile_quick)
        what = "the quick start's numba kernels"
    else:
        ensure_compiled()
        what = "every numba kernel"
    print(f"mftg: {what} compiled or loaded, cached ({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
