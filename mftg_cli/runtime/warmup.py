"""Compile (and cache) every numba kernel once: ``python -m mftg_cli.runtime.warmup``.

``make install`` runs this so that the first real commands load compiled kernels instead of
compiling them, and so that several processes started together never compile into an empty
numba cache at the same time (numba's cache is not safe against concurrent first compiles).

Code that starts several processes on one node (``mftg sweep``'s local processes, dask workers)
calls :func:`ensure_compiled` in each: it holds an exclusive file lock while it loads or
compiles every kernel, so at most one process compiles into the cache at a time and the others
then load what it wrote.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
import time
from pathlib import Path

from ..coordinator.solver import one_step, solve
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


def compile_all() -> None:
    """Run every numba kernel once on tiny games (compiling it the first time, else loading)."""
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
    with open(lock_path(), "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            compile_all()
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
    _WARM["done"] = True


def main() -> None:
    t0 = time.perf_counter()
    ensure_compiled()
    print(f"mftg: numba kernels compiled and cached ({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
