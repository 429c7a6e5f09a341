"""Where a solve's blocks run: in-process on every core, or as tasks on a dask.distributed cluster.

The solve of each ``t`` is split into the same blocks of joint grid points whatever the engine
(:func:`mftg_cli.coordinator.solver.block_bounds`), each block is computed by the same pure
function (:func:`~mftg_cli.coordinator.solver.solve_block`), and the solver writes every block's
numbers into their own slice of the tables: so a cluster solve gives the in-process numbers bit
for bit.

Per ``t`` a cluster receives ``J_{t+1}`` (both passes' tables, broadcast to every worker once),
the game text once per solve (workers compile it and keep it), and for games whose kernels
ignore the opponent one task computing the whole-grid max-min whose result the block tasks
share. Each block comes back with its values and policies. A worker lost mid-solve: its tasks
are run again on the others (dask reschedules them; a task is retried up to ``RETRIES`` times
when it fails); when the cluster cannot finish, the solve stops with one line naming the
scheduler and no results file is written.
"""

from __future__ import annotations

import hashlib
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..coordinator.dpkernel import Tables, prepare
from ..coordinator.solver import (
    BlockResult,
    BlockSets,
    Engine,
    LocalEngine,
    StepInput,
    SweepBlock,
    SweepTables,
    independent_maxmin,
    independent_sides,
    independent_step,
    solve_block,
    sweep_block,
)
from ..errors import UserError
from ..game.compiled import CompiledGame

if TYPE_CHECKING:
    from distributed import Client

#: times a failed block task is retried before the solve gives up
RETRIES = 2
#: seconds a solve waits with no worker left before it gives up
LOST_TIMEOUT = 60.0


def make_engine(
    address: str | None, threads: int | None = None, option: str = "--scheduler"
) -> Engine:
    """A :class:`DaskEngine` connected to ``address`` (UserError naming it when nobody answers),
    or, without an address, the in-process :class:`LocalEngine`."""
    if address is None:
        return LocalEngine(threads)
    from .cluster import connect

    return DaskEngine(connect(address, option=option), address, option)


# ----------------------------------------------------------------------------- worker side
_GAMES: OrderedDict[str, CompiledGame] = OrderedDict()
_TABLES: OrderedDict[str, tuple[Tables, Tables]] = OrderedDict()
_LOCK = threading.Lock()


def _game(text: str) -> CompiledGame:
    """The compiled game of ``text``, compiled once per worker process."""
    from ..game.compile import compile_game

    key = hashlib.sha256(text.encode("utf-8")).hexdigest()
    with _LOCK:
        if key not in _GAMES:
            _GAMES[key] = compile_game(text, "<cluster>")
            while len(_GAMES) > 4:
                _GAMES.popitem(last=False)
        return _GAMES[key]


def _tables(token: str, J_lower: np.ndarray, J_upper_T: np.ndarray) -> tuple[Tables, Tables]:
    """The range-minimum tables of one ``t``, built once per worker process."""
    with _LOCK:
        if token not in _TABLES:
            _TABLES[token] = (prepare(J_lower), prepare(J_upper_T))
            while len(_TABLES) > 2:
                _TABLES.popitem(last=False)
        return _TABLES[token]


#: a stationary solve's sets, per (solve, block), kept by the worker that computed them
_SETS: OrderedDict[str, dict[int, BlockSets]] = OrderedDict()


def _sweep_cache(solve_id: str) -> dict[int, BlockSets]:
    """The sets this worker keeps for one stationary solve (the latest two solves' only)."""
    with _LOCK:
        if solve_id not in _SETS:
            _SETS[solve_id] = {}
            while len(_SETS) > 2:
                _SETS.popitem(last=False)
        return _SETS[solve_id]


def _remote_sweep_prep(
    text: str, Rb: int, Rr: int, J_lower: np.ndarray, J_upper_T: np.ndarray
) -> SweepTables:
    from .warmup import ensure_compiled

    ensure_compiled()
    sides = independent_sides(_game(text), Rb, Rr, 0)
    return SweepTables(None, independent_maxmin(sides, J_lower, J_upper_T))


def _remote_sweep_block(
    text: str, Rb: int, Rr: int, solve_id: str, token: str, J_lower: np.ndarray,
    J_upper_T: np.ndarray, shared: SweepTables | None, k0: int, k1: int,
    init: np.ndarray | None, policies: str | None,
) -> SweepBlock:  # fmt: skip
    from .warmup import ensure_compiled

    ensure_compiled()
    game = _game(text)
    if shared is None:
        shared = SweepTables(_tables(token, J_lower, J_upper_T), None)
    # a block's sets are a pure function of the game, the resolutions and the block: a worker
    # that did not compute them (another was lost) computes the same numbers again
    cache = _sweep_cache(solve_id)
    init_map = None if init is None else {k0: init}
    return sweep_block(game, Rb, Rr, J_lower, J_upper_T, k0, k1, cache, init_map, policies,
                       shared)  # fmt: skip


def _remote_prep(
    text: str, Rb: int, Rr: int, t: int, J_lower: np.ndarray, J_upper_T: np.ndarray
) -> object:
    from .warmup import ensure_compiled

    ensure_compiled()
    return independent_step(_game(text), Rb, Rr, t, J_lower, J_upper_T)


def _remote_block(
    text: str, Rb: int, Rr: int, t: int, token: str, J_lower: np.ndarray, J_upper_T: np.ndarray,
    prep: object, k0: int, k1: int, policies: str,
) -> BlockResult:  # fmt: skip
    from .warmup import ensure_compiled

    ensure_compiled()  # a worker that joined after connect() loads the kernels under the lock
    game = _game(text)
    step = StepInput(t, J_lower, J_upper_T, prep)  # type: ignore[arg-type]
    tables = None if prep is not None else _tables(token, J_lower, J_upper_T)
    return solve_block(game, Rb, Rr, step, k0, k1, tables, policies)


# ----------------------------------------------------------------------------- client side
class DaskEngine:
    """Blocks as tasks on an existing dask.distributed cluster (see the module docstring)."""

    def __init__(self, client: Client, address: str, option: str = "--scheduler") -> None:
        self.client = client
        self.address = address
        self.option = option
        self.tasks = 0
        self.solve_id = uuid.uuid4().hex[:12]
        self._text: tuple[str, object] | None = None
        #: a stationary solve's block -> worker assignment, and its sweeps so far
        self._pins: dict[int, str] | None = None
        self._sweeps = 0

    def describe(self) -> dict[str, object]:
        from .cluster import n_workers

        return {"kind": "dask", "address": self.address, "workers": n_workers(self.client),
                "tasks": self.tasks}  # fmt: skip

    def close(self) -> None:
        self.client.close()

    def _fail(self, e: BaseException) -> UserError:
        why = " ".join(str(e).split()) or type(e).__name__
        return UserError(
            f"{self.option}: the solve on the dask cluster at {self.address!r} failed "
            f"({type(e).__name__}: {why[:300]}); no results file was written"
        )

    def _gather(self, pending: Sequence[object]) -> Iterator[BlockResult]:
        """Results as they complete; a cluster without workers for :data:`LOST_TIMEOUT`
        seconds is a failure (dask would wait for new workers forever)."""
        from .cluster import n_workers

        left = list(pending)
        alone_since: float | None = None
        checked = time.monotonic()
        while left:
            done = [f for f in left if f.done()]  # type: ignore[attr-defined]
            for fut in done:
                left.remove(fut)
                yield fut.result()  # type: ignore[attr-defined]
            if done:
                alone_since = None
                continue
            time.sleep(0.02)
            if time.monotonic() - checked < 1.0:
                continue
            checked = time.monotonic()
            if n_workers(self.client) == 0:
                alone_since = alone_since or checked
                if checked - alone_since > LOST_TIMEOUT:
                    raise UserError(
                        f"{self.option}: the dask cluster at {self.address!r} has had no "
                        f"worker for {LOST_TIMEOUT:g} s; no results file was written"
                    )
            else:
                alone_since = None

    def run_sweep(
        self, game: CompiledGame, Rb: int, Rr: int, J_lower: np.ndarray, J_upper_T: np.ndarray,
        blocks: list[tuple[int, int]], init: dict[int, np.ndarray] | None,
        policies: str | None,
    ) -> Iterator[SweepBlock]:  # fmt: skip
        """One sweep of a stationary solve: a task per block, each block pinned to one worker
        (round robin over the workers at the first sweep) so that the sets it computed on the
        first sweep are there on the next ones; another worker takes it over when that one is
        lost (and computes the same sets again)."""
        c = self.client
        futures: list[object] = []
        try:
            if self._text is None or self._text[0] != game.source_text:
                self._text = (game.source_text, c.scatter(game.source_text, broadcast=True))
            text_f = self._text[1]
            if self._pins is None:
                workers = sorted(c.scheduler_info()["workers"])
                self._pins = {k0: workers[i % len(workers)] for i, (k0, _) in enumerate(blocks)}
            Jl, Ju = c.scatter([J_lower, J_upper_T], broadcast=True)
            self._sweeps += 1
            tag = f"{self.solve_id}-s{self._sweeps}"
            shared: object = None
            if not (game.blue.uses_nu or game.red.uses_mu):
                shared = c.submit(
                    _remote_sweep_prep, text_f, Rb, Rr, Jl, Ju, key=f"mftg-sweep-prep-{tag}",
                    retries=RETRIES, pure=False,
                )  # fmt: skip
                futures.append(shared)
            tasks = [
                c.submit(
                    _remote_sweep_block, text_f, Rb, Rr, self.solve_id, tag, Jl, Ju, shared,
                    k0, k1, None if init is None else init.get(k0), policies,
                    key=f"mftg-sweep-{tag}-{k0}", retries=RETRIES, pure=False,
                    workers=[self._pins[k0]], allow_other_workers=True,
                )
                for k0, k1 in blocks
            ]
            futures += tasks
            self.tasks += len(futures)
            yield from self._gather(tasks)  # type: ignore[misc]
        except GeneratorExit:
            c.cancel(futures)
            raise
        except UserError:
            c.cancel(futures)
            raise
        except Exception as e:
            c.cancel(futures)
            raise self._fail(e) from None

    def run_step(
        self, game: CompiledGame, Rb: int, Rr: int, t: int, J_lower: np.ndarray,
        J_upper_T: np.ndarray, blocks: list[tuple[int, int]], policies: str,
    ) -> Iterator[BlockResult]:  # fmt: skip
        c = self.client
        futures: list[object] = []
        try:
            if self._text is None or self._text[0] != game.source_text:
                self._text = (game.source_text, c.scatter(game.source_text, broadcast=True))
            text_f = self._text[1]
            Jl, Ju = c.scatter([J_lower, J_upper_T], broadcast=True)
            prep: object = None
            tag = f"{self.solve_id}-t{t}"
            if not (game.blue.uses_nu or game.red.uses_mu):
                prep = c.submit(_remote_prep, text_f, Rb, Rr, t, Jl, Ju, key=f"mftg-prep-{tag}",
                                retries=RETRIES, pure=False)  # fmt: skip
                futures.append(prep)
            blocks_f = [
                c.submit(
                    _remote_block,
                    text_f,
                    Rb,
                    Rr,
                    t,
                    tag,
                    Jl,
                    Ju,
                    prep,
                    k0,
                    k1,
                    policies,
                    key=f"mftg-block-{tag}-{k0}",
                    retries=RETRIES,
                    pure=False,
                )
                for k0, k1 in blocks
            ]
            futures += blocks_f
            self.tasks += len(futures)
            yield from self._gather(blocks_f)
        except GeneratorExit:
            c.cancel(futures)
            raise
        except UserError:
            c.cancel(futures)
            raise
        except Exception as e:  # KilledWorker, lost scattered data, a closed scheduler
            c.cancel(futures)
            raise self._fail(e) from None
