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
    Engine,
    LocalEngine,
    StepInput,
    independent_step,
    solve_block,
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
