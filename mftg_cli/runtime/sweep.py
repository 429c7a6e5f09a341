"""Parameter studies (``mftg sweep``): the variants of one game file solved and tabulated.

A *variant* (:mod:`mftg_cli.runtime.variants`) is the game file's text with some numbers
replaced, solved at some resolution exactly as ``mftg solve`` would solve the edited file: its
text is written beside its results file (``DIR/<stem>.yaml``) and solved by
:func:`mftg_cli.runtime.jobs.plan_solve` / :func:`~mftg_cli.runtime.jobs.run_solve` on that file,
so ``mftg solve DIR/<stem>.yaml -o X.h5`` reproduces ``DIR/<stem>.h5`` bit for bit (only the
creation time and the timings differ).

Where work runs: in-process (``jobs = 1``), in a pool of local processes (``forkserver``; each
loads the numba kernels under the node-wide lock of
:func:`~mftg_cli.runtime.warmup.ensure_compiled` before its first task), or as tasks on a dask
cluster. On a cluster each task reads its variant file and writes its results file itself, so
the output folder must be on a file system the workers share with the client (the client checks
that every file it was told about is there). Variants whose results file is current are read
back in this process before any pool starts (resume).

No printing here: :func:`run_sweep` reports each finished variant through a callback.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import UserError
from .outputs import write_atomic, write_csv
from .variants import SweepPlan, Variant, plan_sweep

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["SweepReport", "plan_sweep", "prepare_output", "run_sweep", "run_task"]

# ---------------------------------------------------------------------------------------------
# running one variant (in-process, in a pool process or on a dask worker)


@dataclass(frozen=True)
class Task:
    """What a worker needs to solve one variant (picklable)."""

    index: int
    text: str
    game_file: str
    output: str
    resolution: int | None
    blue_resolution: int | None
    red_resolution: int | None
    max_memory: int | None
    force: bool


@dataclass
class Outcome:
    index: int
    status: str  # "ok" | "failed" | "skipped"
    lower_value: float | None = None
    upper_value: float | None = None
    resolution_blue: int | None = None
    resolution_red: int | None = None
    message: str = ""
    seconds: float = 0.0
    internal: bool = False  # failed by a bug, not by the variant's input


def _up_to_date(task: Task) -> tuple[int, int] | None:
    """The resolutions of an existing, complete results file of this very variant, else None.

    Reads attributes and table shapes only (:func:`~mftg_cli.runtime.results_file.describe`).
    The text must equal the variant's; each resolution given on the command line must match
    (one not given follows from the text, which is the same).
    """
    from .results_file import describe

    out = Path(task.output)
    if not out.is_file():
        return None
    try:
        info = describe(out)
    except UserError:
        return None  # damaged or not ours: solve again
    res: Any = info["resolution"]
    rb, rr = int(res["blue"]), int(res["red"])
    want_b = task.resolution if task.resolution is not None else task.blue_resolution
    want_r = task.resolution if task.resolution is not None else task.red_resolution
    if info["game_yaml"] != task.text or want_b not in (None, rb) or want_r not in (None, rr):
        return None
    return rb, rr


def run_task(task: Task) -> Outcome:
    """Solve one variant like ``mftg solve`` (or read it back when it is up to date).

    A problem with the variant (its game, its memory need, its output) is a failed outcome
    with the message; a bug propagates.
    """
    from . import interrupts
    from .jobs import initial_values, plan_solve, run_solve

    t0 = time.perf_counter()
    if not task.force:
        done = _up_to_date(task)
        if done is not None:
            from .results_file import read_solution

            try:
                sol, game = read_solution(Path(task.output), load_policies=False)
            except UserError:
                pass  # unreadable after all: solve again
            else:
                lo = up = None
                if game.blue.initial is not None and game.red.initial is not None:
                    lo, up = initial_values(game, sol, game.blue.initial, game.red.initial)
                secs = time.perf_counter() - t0
                return Outcome(task.index, "skipped", lo, up, done[0], done[1], "", secs)
    try:
        plan = plan_solve(
            Path(task.game_file),
            task.resolution,
            task.blue_resolution,
            task.red_resolution,
            Path(task.output),
            task.max_memory,
        )
        report = run_solve(plan, lambda stage, done, total: interrupts.check())
    except UserError as e:
        return Outcome(
            task.index, "failed", message="\n".join(e.problems), seconds=time.perf_counter() - t0
        )
    return Outcome(
        task.index,
        "ok",
        report.lower_value,
        report.upper_value,
        plan.resolution_blue,
        plan.resolution_red,
        "",
        report.seconds,
    )


def _init_worker(threads: int) -> None:
    """Pool process start: numba threads shared out, kernels loaded under the node lock, and
    Ctrl-C/SIGTERM turned into exceptions, so a stopped solve removes its temporary file."""
    import numba

    from . import interrupts
    from .warmup import ensure_compiled

    interrupts.install()

    numba.set_num_threads(max(1, min(threads, int(numba.config.NUMBA_NUM_THREADS))))  # type: ignore[attr-defined]
    ensure_compiled()


def _pool_task(task: Task) -> Outcome:
    """:func:`run_task` in a pool process, which exits when interrupted (a pool process that
    went on would take the next variant)."""
    from . import interrupts

    try:
        return run_task(task)
    except KeyboardInterrupt as e:
        os._exit(143 if isinstance(e, interrupts.Terminated) else 130)


# ---------------------------------------------------------------------------------------------
# running the sweep


@dataclass
class SweepReport:
    plan: SweepPlan
    rows: list[dict[str, object]] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def failed(self) -> int:
        return sum(r["status"] == "failed" for r in self.rows)

    @property
    def internal_errors(self) -> int:
        return sum(bool(r.get("internal")) for r in self.rows)

    def to_json(self) -> dict[str, object]:
        return {"rows": [{k: v for k, v in r.items() if k != "internal"} for r in self.rows]}


def _row(v: Variant, o: Outcome) -> dict[str, object]:
    """A variant's row; a failed one shows the resolutions asked for (None: the file's)."""
    rb, rr = o.resolution_blue, o.resolution_red
    if rb is None and rr is None:
        rb = v.resolution if v.resolution is not None else v.blue_resolution
        rr = v.resolution if v.resolution is not None else v.red_resolution
    return {
        "values": dict(v.values),
        "resolution": {"blue": rb, "red": rr},
        "lower_value": o.lower_value,
        "upper_value": o.upper_value,
        "status": o.status,
        "message": o.message,
        "output": str(v.output),
        "game": str(v.game_file),
        "seconds": round(o.seconds, 4),
        "internal": o.internal,
    }


def csv_rows(rows: Sequence[dict[str, object]], keys: Sequence[str]) -> list[dict[str, object]]:
    """The table of ``sweep.csv``: one column per key, then resolutions, values, their
    difference ``upper_minus_lower`` (not a "gap": that is the finite-population suboptimality
    of ``mftg gap``), status."""
    out = []
    for r in rows:
        values: Any = r["values"]
        res: Any = r["resolution"]
        lo, up = r["lower_value"], r["upper_value"]
        diff = up - lo if isinstance(lo, float) and isinstance(up, float) else None
        out.append(
            {
                **{k: values[k] for k in keys},
                "resolution_blue": res["blue"],
                "resolution_red": res["red"],
                "lower_value": "" if lo is None else repr(lo),
                "upper_value": "" if up is None else repr(up),
                "upper_minus_lower": "" if diff is None else repr(diff),
                "status": r["status"],
                "message": " | ".join(str(r["message"]).splitlines()),
                "output": r["output"],
                "seconds": r["seconds"],
            }
        )
    return out


def _prepare_dir(plan: SweepPlan) -> None:
    d = plan.output_dir
    if d.exists() and not d.is_dir():
        raise UserError(f"--output: {d} is a file, not a folder")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        why = "a file is in the way" if isinstance(e, FileExistsError) else e.strerror
        raise UserError(f"--output: cannot create the folder {d} ({why})") from None
    if not os.access(d, os.W_OK | os.X_OK):
        raise UserError(f"--output: folder {d} is not writable")


def _write_text(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8")


def _write_variant_files(plan: SweepPlan) -> None:
    """Each variant's game text as ``<stem>.yaml`` (left alone when already identical)."""
    for v in plan.variants:
        if v.game_file.exists() and v.game_file.samefile(plan.game_path):
            raise UserError(
                f"--output: {v.game_file} is the game file itself (it would be overwritten)"
            )
        try:
            if v.game_file.read_text(encoding="utf-8") == v.text:
                continue
        except (OSError, UnicodeDecodeError):
            pass
        write_atomic(v.game_file, lambda tmp, v=v: _write_text(tmp, v.text))  # type: ignore[misc]


def prepare_output(plan: SweepPlan) -> None:
    """Create the output folder and write the variant files (once; a UserError names
    ``--output`` when the folder cannot be used)."""
    if plan.prepared:
        return
    _prepare_dir(plan)
    _write_variant_files(plan)
    plan.prepared = True


def run_sweep(
    plan: SweepPlan,
    jobs: int = 1,
    client: Client | None = None,
    force: bool = False,
    max_memory: int | None = None,
    on_done: Callable[[dict[str, object]], None] | None = None,
) -> SweepReport:
    """Solve every variant (``jobs`` local processes, or tasks on ``client``), then write
    ``sweep.csv`` and ``sweep.json`` into the output folder. Rows are in variant order
    whatever order they finish in; ``on_done(row)`` is called as each finishes."""
    t0 = time.perf_counter()
    prepare_output(plan)
    absolute = client is not None  # workers may run in another folder
    tasks = [
        Task(
            v.index,
            v.text,
            str(v.game_file.resolve() if absolute else v.game_file),
            str(v.output.resolve() if absolute else v.output),
            v.resolution,
            v.blue_resolution,
            v.red_resolution,
            max_memory,
            force,
        )
        for v in plan.variants
    ]
    outcomes: dict[int, Outcome] = {}

    def done(o: Outcome) -> None:
        if client is not None and o.status == "ok" and not plan.variants[o.index].output.exists():
            o = Outcome(
                o.index,
                "failed",
                message=f"--output: the worker wrote {tasks[o.index].output}, which this machine "
                "cannot see; give an --output folder shared with the workers",
            )
        outcomes[o.index] = o
        if on_done is not None:
            on_done(_row(plan.variants[o.index], o))

    def crashed(index: int, e: BaseException) -> Outcome:
        why = " ".join(str(e).split())
        return Outcome(index, "failed", message=f"internal error: {type(e).__name__}: {why}",
                       internal=True)  # fmt: skip

    from . import interrupts

    # Up-to-date variants are read back here, before any pool starts: cheap, and never
    # concurrent with a worker loading the numba cache.
    todo = []
    for t in tasks:
        local = replace(t, game_file=str(plan.variants[t.index].game_file),
                        output=str(plan.variants[t.index].output))  # fmt: skip
        if not force and _up_to_date(local) is not None:
            interrupts.check()
            try:
                done(run_task(local))
            except Exception as e:
                done(crashed(t.index, e))
        else:
            todo.append(t)
    if client is not None and todo:
        _run_dask(client, todo, done, crashed)
    elif jobs <= 1 or len(todo) <= 1:
        for t in todo:
            interrupts.check()
            try:
                o = run_task(t)
            except Exception as e:
                o = crashed(t.index, e)
            done(o)
    else:
        _run_pool(min(jobs, len(todo)), todo, done, crashed)
    report = SweepReport(plan, [_row(v, outcomes[v.index]) for v in plan.variants])
    report.seconds = time.perf_counter() - t0
    write_csv(csv_rows(report.rows, plan.keys), plan.output_dir / "sweep.csv")
    body = json.dumps(report.to_json(), indent=2) + "\n"
    write_atomic(plan.output_dir / "sweep.json", lambda tmp: _write_text(tmp, body))
    return report


def _run_pool(
    workers: int,
    tasks: list[Task],
    done: Callable[[Outcome], None],
    crashed: Callable[[int, BaseException], Outcome],
) -> None:
    from . import interrupts

    threads = max(1, (os.cpu_count() or 1) // workers)
    ctx = multiprocessing.get_context("forkserver")
    ex = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(threads,))
    try:
        futures: dict[Future[Outcome], int] = {ex.submit(_pool_task, t): t.index for t in tasks}
        for f in as_completed(futures):
            interrupts.check()
            try:
                o = f.result()
            except Exception as e:  # a bug in the task, or a worker that died
                o = crashed(futures[f], e)
            done(o)
    except BaseException:
        # Our own pool's processes: SIGTERM makes a running solve raise (its temporary file is
        # removed, nothing is renamed) and the process exit (_pool_task).
        procs = list((getattr(ex, "_processes", None) or {}).values())
        for p in procs:
            p.terminate()
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(timeout=10)
        raise
    ex.shutdown(wait=True)


def _run_dask(
    client: Client,
    tasks: list[Task],
    done: Callable[[Outcome], None],
    crashed: Callable[[int, BaseException], Outcome],
) -> None:
    """Each variant one task (``pure=False``: a rerun solves again); solved on its worker."""
    from distributed import as_completed as dask_completed

    from . import interrupts

    futures = [client.submit(run_task, t, pure=False, key=f"mftg-sweep-{t.index}-{os.getpid()}-"
                             f"{time.time_ns()}") for t in tasks]  # fmt: skip
    index = {f.key: t.index for f, t in zip(futures, tasks, strict=True)}
    try:
        for f in dask_completed(futures, loop=client.loop):
            interrupts.check()
            try:
                o = f.result()
            except Exception as e:
                o = crashed(index[f.key], e)
            done(o)
    except BaseException:
        client.cancel(futures)
        raise
