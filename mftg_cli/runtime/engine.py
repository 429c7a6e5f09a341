"""Where a solve's blocks run: in-process on every core, or as tasks on a dask.distributed cluster.

The solve of each ``t`` is split into the same blocks of joint grid points whatever the engine
(:func:`mftg_cli.coordinator.blocks.block_bounds`), each block is computed by the same pure
function (:func:`~mftg_cli.coordinator.blocks.solve_block`), and the solver writes every block's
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
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np

from ..coordinator.blocks import (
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
from ..coordinator.dpkernel import Tables, prepare
from ..errors import UserError
from ..game.compiled import CompiledGame, TeamResolution

if TYPE_CHECKING:
    from distributed import Client

#: times a failed block task is retried before the solve gives up
RETRIES = 2
#: seconds a solve waits with no worker left before it gives up
LOST_TIMEOUT = 60.0
#: default seconds a solve on a cluster waits for the next task to finish (``--task-timeout``)
TASK_TIMEOUT = 600.0


def make_engine(
    address: str | None, threads: int | None = None, option: str = "--scheduler",
    task_timeout: float | None = TASK_TIMEOUT,
) -> Engine:  # fmt: skip
    """A :class:`DaskEngine` connected to ``address`` (UserError naming ``option`` when nobody
    answers, or not a dask scheduler, or a worker of another mftg), or, without an address,
    the in-process :class:`LocalEngine`. ``task_timeout``: seconds without any task finishing
    before a cluster solve gives up (None: no limit)."""
    if address is None:
        return LocalEngine(threads)
    from .cluster import connect

    return DaskEngine(connect(address, option=option), address, option, task_timeout)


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
    build: str | None, text: str, Rb: TeamResolution, Rr: TeamResolution, J_lower: np.ndarray,
    J_upper_T: np.ndarray,
) -> SweepTables:
    from .cluster import check_build
    from .warmup import ensure_compiled

    check_build(build)
    ensure_compiled()
    sides = independent_sides(_game(text), Rb, Rr, 0)
    return SweepTables(None, independent_maxmin(sides, J_lower, J_upper_T))


def _remote_sweep_block(
    build: str | None, text: str, Rb: TeamResolution, Rr: TeamResolution, solve_id: str,
    token: str,
    J_lower: np.ndarray, J_upper_T: np.ndarray, shared: SweepTables | None, k0: int, k1: int,
    init: np.ndarray | None, policies: str | None,
) -> tuple[str, SweepBlock]:  # fmt: skip
    from .cluster import check_build
    from .warmup import ensure_compiled

    check_build(build)
    ensure_compiled()
    game = _game(text)
    if shared is None:
        shared = SweepTables(_tables(token, J_lower, J_upper_T), None)
    # a block's sets are a pure function of the game, the resolutions and the block: a worker
    # that did not compute them (another was lost) computes the same numbers again
    cache = _sweep_cache(solve_id)
    init_map = None if init is None else {k0: init}
    return _here(), sweep_block(game, Rb, Rr, J_lower, J_upper_T, k0, k1, cache, init_map,
                                policies, shared)  # fmt: skip


def _here() -> str:
    """This worker's address (for the engine record: which workers finished tasks)."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except Exception:
        return "?"


def _remote_prep(
    build: str | None, text: str, Rb: TeamResolution, Rr: TeamResolution, t: int,
    J_lower: np.ndarray,
    J_upper_T: np.ndarray,
) -> object:  # fmt: skip
    from .cluster import check_build
    from .warmup import ensure_compiled

    check_build(build)  # before any number is computed by another mftg
    ensure_compiled()
    return independent_step(_game(text), Rb, Rr, t, J_lower, J_upper_T)


def _remote_block(
    build: str | None, text: str, Rb: TeamResolution, Rr: TeamResolution, t: int, token: str,
    J_lower: np.ndarray,
    J_upper_T: np.ndarray, prep: object, k0: int, k1: int, policies: str,
) -> tuple[str, BlockResult]:  # fmt: skip
    from .cluster import check_build
    from .warmup import ensure_compiled

    check_build(build)  # a worker that joined after connect() may run another mftg
    ensure_compiled()  # a worker that joined after connect() loads the kernels under the lock
    game = _game(text)
    step = StepInput(t, J_lower, J_upper_T, prep)  # type: ignore[arg-type]
    tables = None if prep is not None else _tables(token, J_lower, J_upper_T)
    return _here(), solve_block(game, Rb, Rr, step, k0, k1, tables, policies)


# ----------------------------------------------------------------------------- client side
class DaskEngine:
    """Blocks as tasks on an existing dask.distributed cluster (see the module docstring).

    Every piece of data sent to the cluster has a key of its own (the solve, ``t`` and its
    role): dask's default key for scattered data is a hash of its content, so two steps with
    identical tables (a constant terminal reward broadcasts the same ``J`` twice) shared one
    key, and the release of the first step's data raced the second step's scatter of it: the
    scheduler forgot data that the second step's tasks needed ("lost dependencies", or a hang).
    """

    def __init__(
        self, client: Client, address: str, option: str = "--scheduler",
        task_timeout: float | None = TASK_TIMEOUT,
    ) -> None:  # fmt: skip
        from .cluster import package_build, worker_addresses

        self.client = client
        self.address = address
        self.option = option
        self.task_timeout = task_timeout
        self.tasks = 0
        self.solve_id = uuid.uuid4().hex[:12]
        self.build = package_build()
        self._text: tuple[str, object] | None = None
        #: a stationary solve's block -> worker assignment, and its sweeps so far
        self._pins: dict[int, str] | None = None
        self._sweeps = 0
        self.workers_at_start = worker_addresses(client)
        self.workers_finished: set[str] = set()

    def describe(self) -> dict[str, object]:
        """``workers``: the workers present when the solve started together with every worker
        that finished one of its tasks (one that joined later counts; one lost counts if it
        was there at the start)."""
        workers = self.workers_at_start | self.workers_finished
        return {"kind": "dask", "address": self.address, "workers": len(workers),
                "tasks": self.tasks}  # fmt: skip

    def close(self) -> None:
        from .cluster import close_quietly

        close_quietly(self.client)

    def _fail(self, e: BaseException) -> UserError:
        why = " ".join(str(e).split()) or type(e).__name__
        return UserError(
            f"{self.option}: the solve on the dask cluster at {self.address!r} failed "
            f"({type(e).__name__}: {why[:300]}); no results file was written"
        )

    def _gather(
        self, pending: Sequence[object], again: Callable[[object], object] | None = None
    ) -> Iterator[BlockResult]:
        """Results as they complete; a cluster without workers for :data:`LOST_TIMEOUT`
        seconds, a client that lost its scheduler, or no task finishing for
        ``task_timeout`` seconds is a failure (dask would wait for ever). A task whose result
        the scheduler forgot (its worker lost between the task finishing and the gather) is
        submitted again by ``again`` (the same pure function of the same data, under a new
        key: the same bits), at most :data:`RETRIES` times in a row."""
        from .cluster import n_workers

        left = list(pending)
        resubmitted = 0
        alone_since: float | None = None
        checked = last_done = time.monotonic()
        while left:
            done = [f for f in left if f.done()]  # type: ignore[attr-defined]
            if done:
                # one round trip for every finished block, not one per block (a block's
                # result() alone costs a round trip to the scheduler)
                for fut in done:
                    left.remove(fut)
                results, forgotten = self._results(done)
                for where, result in results:
                    self.workers_finished.add(where)
                    yield result
                if forgotten:
                    if again is None or resubmitted >= RETRIES * len(pending):
                        raise forgotten[0][1]
                    resubmitted += len(forgotten)
                    left += [again(fut) for fut, _ in forgotten]
                alone_since = None
                last_done = time.monotonic()
                continue
            self._wait_one(left, 0.5)
            now = time.monotonic()
            if self.task_timeout is not None and now - last_done > self.task_timeout:
                raise UserError(
                    f"{self.option}: no task of the solve finished within "
                    f"{self.task_timeout:g} s on the dask cluster at {self.address!r} "
                    "(--task-timeout); no results file was written"
                )
            if now - checked < 1.0:
                continue
            checked = now
            if self.client.status not in ("running", "connecting"):
                raise UserError(
                    f"{self.option}: lost the dask scheduler at {self.address!r} (client "
                    f"{self.client.status}); no results file was written"
                )
            if self.client.status == "running" and n_workers(self.client) == 0:
                alone_since = alone_since or checked
                if checked - alone_since > LOST_TIMEOUT:
                    raise UserError(
                        f"{self.option}: the dask cluster at {self.address!r} has had no "
                        f"worker for {LOST_TIMEOUT:g} s; no results file was written"
                    )
            else:
                alone_since = None

    def _game_text(self, game: CompiledGame, t: int) -> object:
        """The future of the game's text on the workers, scattered once per text (at ``t``)."""
        if self._text is None or self._text[0] != game.source_text:
            digest = hashlib.sha256(game.source_text.encode("utf-8")).hexdigest()[:16]
            key = f"mftg-text-{self.solve_id}-{digest}"
            text_futures = self._scatter({key: game.source_text}, t)
            self._text = (game.source_text, text_futures[key])
        return self._text[1]

    @contextmanager
    def _cancelling(self, futures: list[object]) -> Iterator[None]:
        """Cancel ``futures`` on every way out but the normal one: a closed generator or a user
        error goes on as it is, a wrong build on a worker is a user error, any other failure
        (KilledWorker, lost scattered data, a closed scheduler) an internal one."""
        try:
            yield
        except (GeneratorExit, UserError):
            self._cancel(futures)
            raise
        except Exception as e:
            self._cancel(futures)
            from .cluster import WrongBuild

            if isinstance(e, WrongBuild):
                raise UserError(f"{self.option}: {e}; no results file was written") from None
            raise self._fail(e) from None

    def run_sweep(
        self, game: CompiledGame, Rb: TeamResolution, Rr: TeamResolution, J_lower: np.ndarray,
        J_upper_T: np.ndarray,
        blocks: list[tuple[int, int]], init: dict[int, np.ndarray] | None,
        policies: str | None,
    ) -> Iterator[SweepBlock]:  # fmt: skip
        """One sweep of a stationary solve: a task per block, each block pinned to one worker
        (round robin over the workers at the first sweep) so that the sets it computed on the
        first sweep are there on the next ones; another worker takes it over when that one is
        lost (and computes the same sets again)."""
        c = self.client
        futures: list[object] = []
        self._sweeps += 1
        tag = f"{self.solve_id}-s{self._sweeps}"
        with self._cancelling(futures):
            text_f = self._game_text(game, 0)
            if self._pins is None:
                workers = sorted(c.scheduler_info()["workers"])
                self._pins = {k0: workers[i % len(workers)] for i, (k0, _) in enumerate(blocks)}
            # every sweep's tables under keys of their own (identical tables of two sweeps must
            # never share a key: see the module docstring)
            data = self._scatter({f"mftg-J-lower-{tag}": J_lower,
                                  f"mftg-J-upper-{tag}": J_upper_T}, self._sweeps)  # fmt: skip
            Jl, Ju = data[f"mftg-J-lower-{tag}"], data[f"mftg-J-upper-{tag}"]
            shared: object = None
            if not (game.blue.uses_nu or game.red.uses_mu):
                shared = c.submit(
                    _remote_sweep_prep, self.build, text_f, Rb, Rr, Jl, Ju,
                    key=f"mftg-sweep-prep-{tag}", retries=RETRIES, pure=False,
                )  # fmt: skip
                futures.append(shared)
            pins = self._pins
            self.tasks += len(futures)

            def sweep_task(k0: int, k1: int, key: str) -> object:
                return c.submit(
                    _remote_sweep_block, self.build, text_f, Rb, Rr, self.solve_id, tag, Jl,
                    Ju, shared, k0, k1, None if init is None else init.get(k0), policies,
                    key=key, retries=RETRIES, pure=False,
                    workers=[pins[k0]], allow_other_workers=True,
                )  # fmt: skip

            yield from self._run_blocks(f"mftg-sweep-{tag}", blocks, futures, sweep_task)

    def run_step(
        self, game: CompiledGame, Rb: TeamResolution, Rr: TeamResolution, t: int,
        J_lower: np.ndarray,
        J_upper_T: np.ndarray, blocks: list[tuple[int, int]], policies: str,
    ) -> Iterator[BlockResult]:  # fmt: skip
        c = self.client
        futures: list[object] = []
        tag = f"{self.solve_id}-t{t}"
        with self._cancelling(futures):
            text_f = self._game_text(game, t)
            data = self._scatter({f"mftg-J-lower-{tag}": J_lower,
                                  f"mftg-J-upper-{tag}": J_upper_T}, t)  # fmt: skip
            Jl, Ju = data[f"mftg-J-lower-{tag}"], data[f"mftg-J-upper-{tag}"]
            prep: object = None
            if not (game.blue.uses_nu or game.red.uses_mu):
                prep = c.submit(_remote_prep, self.build, text_f, Rb, Rr, t, Jl, Ju,
                                key=f"mftg-prep-{tag}", retries=RETRIES, pure=False)  # fmt: skip
                futures.append(prep)

            self.tasks += len(futures)

            def block_task(k0: int, k1: int, key: str) -> object:
                return c.submit(_remote_block, self.build, text_f, Rb, Rr, t, tag, Jl, Ju, prep,
                                k0, k1, policies, key=key, retries=RETRIES, pure=False)  # fmt: skip

            yield from self._run_blocks(f"mftg-block-{tag}", blocks, futures, block_task)

    def _run_blocks(
        self, prefix: str, blocks: list[tuple[int, int]], futures: list[object],
        submit: Callable[[int, int, str], object],
    ) -> Iterator[Any]:  # fmt: skip
        """Submit ``submit(k0, k1, key)`` for every block (key ``PREFIX-k0``, appended to
        ``futures`` for cancelling) and yield the results as they complete; a block whose
        result the scheduler forgot is submitted again under ``PREFIX-k0-againN``."""
        where: dict[str, tuple[int, int, int]] = {}

        def start(k0: int, k1: int, attempt: int) -> object:
            key = f"{prefix}-{k0}" + (f"-again{attempt}" if attempt else "")
            where[key] = (k0, k1, attempt)
            fut = submit(k0, k1, key)
            futures.append(fut)
            self.tasks += 1
            return fut

        def again(fut: object) -> object:
            k0, k1, attempt = where[fut.key]  # type: ignore[attr-defined]
            return start(k0, k1, attempt + 1)

        yield from self._gather([start(k0, k1, 0) for k0, k1 in blocks], again)

    def _results(
        self, done: list[object]
    ) -> tuple[list[tuple[str, Any]], list[tuple[object, BaseException]]]:
        """The results of finished tasks in one round trip, and the tasks whose result is
        lost. When a worker holding one is lost between the task finishing and the gather
        (the key is then "forgotten", or computed again by the scheduler), each is asked for
        on its own, which waits for a recomputation; one the scheduler cancelled as "already
        forgotten" is returned with its error, for the caller to submit again."""
        from concurrent.futures import CancelledError

        try:
            return list(self.client.gather(done)), []
        except CancelledError:
            pass
        results: list[tuple[str, Any]] = []
        lost: list[tuple[object, BaseException]] = []
        for fut in done:
            try:
                results.append(fut.result())  # type: ignore[attr-defined]
            except CancelledError as e:
                lost.append((fut, e))
        return results, lost

    def _wait_one(self, futures: list[object], seconds: float) -> None:
        """Return when one of ``futures`` finishes, or after ``seconds``. distributed.wait()
        needs a default client (ours is not one), so its coroutine is run on our client;
        where that private name is missing, a short sleep does."""
        try:
            from distributed.client import _wait

            self.client.sync(_wait, futures, timeout=seconds, return_when="FIRST_COMPLETED")
        except TimeoutError:
            pass
        except ImportError:
            time.sleep(0.02)

    def _scatter(self, data: dict[str, object], t: int) -> dict[str, object]:
        """``data`` broadcast to every worker under its own keys, within the task timeout or
        :data:`LOST_TIMEOUT`, whichever is longer: dask's own ``timeout`` does not bound a
        broadcast that waits on the scheduler, which is how the hashed keys hung."""
        from .cluster import bounded

        limit = max(self.task_timeout or 0.0, LOST_TIMEOUT)
        where = (f"{self.option}: the dask cluster at {self.address!r} did not take the tables "
                 f"of t = {t}")  # fmt: skip
        try:
            out = bounded(lambda: self.client.scatter(data, broadcast=True), limit, where)
        except UserError as e:
            raise UserError(f"{e.problems[0]}; no results file was written") from None
        return dict(out)

    def _cancel(self, futures: list[object]) -> None:
        try:
            self.client.cancel(futures)
        except Exception:
            pass  # the scheduler is gone: nothing to cancel
