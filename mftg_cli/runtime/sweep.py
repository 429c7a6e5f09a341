"""Parameter studies (``mftg sweep``): the variants of one game file solved and tabulated.

A *variant* (:mod:`mftg_cli.runtime.variants`) is the game file's text with some numbers
replaced, solved at some resolution exactly as ``mftg solve`` would solve the edited file: its
text is written beside its results file (``DIR/<stem>.yaml``) and solved by
:func:`mftg_cli.runtime.jobs.plan_solve` / :func:`~mftg_cli.runtime.jobs.run_solve` from the
text in memory (never from what the file holds when the solve starts), so ``mftg solve
DIR/<stem>.yaml -o X.h5`` reproduces ``DIR/<stem>.h5`` bit for bit (only the creation time and
the timings differ).

One sweep at a time per output folder: the folder is locked (``DIR/.sweep.lock``, an
advisory ``flock`` that the system releases when the process ends, however it ends) from
before the variant files are written until ``sweep.csv`` is; a second sweep on the folder
exits 2 naming the holder. No output of a sweep may be a file the user passed in (the game
file). ``sweep.csv`` and ``sweep.json`` list this run's variants, then those of earlier runs
that are still in the folder (``run``: ``current`` or ``earlier``).

Where work runs: in-process (``jobs = 1``), in a pool of local processes, or as tasks on a
dask cluster. The pool's processes (``forkserver``) fork from one server that has imported
numpy, numba and the solver once, wait while the sweep's own process loads (or, the first time,
compiles) every numba kernel under the node-wide lock of :mod:`mftg_cli.runtime.warmup`, then
load the kernels they need from numba's cache at the same time, and exit when the sweep's
process does, even after ``kill -9``. (They used to import everything and load every kernel
one after another under the lock: eight processes took over a minute before the last one
started.) On a cluster each
task writes its results file itself, so the output folder must be on a file system the workers
share with the client (the client checks that every file it was told about is there).
Variants whose results file is current are read back in this process before any pool starts
(resume).

No printing here: :func:`run_sweep` reports each finished variant through a callback.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import multiprocessing
import os
import select
import signal
import socket
import threading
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

__all__ = [
    "SweepReport", "plan_jobs", "plan_sweep", "prepare_output", "run_sweep", "run_task",
]  # fmt: skip

#: The folder's lock file (``flock``; it stays, empty of meaning, once the sweep ends).
LOCK_NAME = ".sweep.lock"
#: Resident memory of one pool process before it solves anything (interpreter, numpy, numba
#: and the loaded kernels: about 250 MB measured), counted against the memory limit.
PROCESS_BYTES = 300 * 1024**2
#: Default seconds a sweep on a cluster waits for the next variant to finish (each is a solve).
SWEEP_TASK_TIMEOUT = 3600.0
#: Seconds a pool process whose sweep died gets to stop its solve (and remove its temporary
#: file) before it exits anyway.
ORPHAN_GRACE = 5.0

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
    build: str | None = None  # the client's package build, checked on a dask worker
    #: an infinite horizon's certified stop, as ``mftg solve --tolerance/--max-iterations``
    #: (None: solve's defaults)
    tolerance: float | None = None
    max_iterations: int | None = None
    #: the policy tables each results file keeps (``mftg solve --policies``)
    policies: str = "full"
    #: ``mftg sweep --learn``: (iterations or None for the default, seed, budget or None) of
    #: ``mftg learn``; each variant is learned and certified instead of solved
    learn: tuple[int | None, int, float | None] | None = None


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
    #: a learned variant's certificates (``mftg learn``'s JSON: blue, red, exploitability)
    certificates: dict[str, Any] | None = None


def _up_to_date(task: Task) -> tuple[int, int] | None:
    """The resolutions of an existing, complete results file of this very variant, else None.

    Reads attributes and table shapes only (:func:`~mftg_cli.runtime.results_file.describe`).
    The text must equal the variant's; each resolution given on the command line must match
    (one not given follows from the text, which is the same).
    """
    from ..game.kind import DEFAULT_TOLERANCE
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
    if _KEPT.index(str(info["policies"])) < _KEPT.index(task.policies):
        return None  # the file keeps fewer policy tables than asked
    conv: Any = info.get("convergence")
    if conv is not None:  # an infinite horizon: current if it certifies the tolerance asked
        want = DEFAULT_TOLERANCE if task.tolerance is None else task.tolerance
        bound = conv.get("error_bound")
        if not isinstance(bound, int | float) or not bound <= want:
            return None
    return rb, rr


#: ``--policies`` from the fewest tables kept to the most
_KEPT = ("none", "targets", "full")


def run_task(task: Task) -> Outcome:
    """Solve one variant like ``mftg solve`` (or read it back when it is up to date).

    A problem with the variant (its game, its memory need, its output) is a failed outcome
    with the message; a bug propagates.
    """
    from . import interrupts
    from .cluster import check_build
    from .jobs import initial_values, plan_solve, run_solve

    check_build(task.build)  # on a dask worker: never numbers from another mftg
    t0 = time.perf_counter()
    if task.learn is not None:
        return _run_learn_task(task, t0)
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
            policies=task.policies,
            tolerance=task.tolerance,
            max_iterations=task.max_iterations,
            text=task.text,  # what was planned, whatever DIR/<stem>.yaml holds by now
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


def _learned_up_to_date(task: Task, iterations: int) -> dict[str, Any] | None:
    """The certificates of an existing learned results file of this very variant, learned
    with the same seed, iterations and budget and certified, else None."""
    from .results_file import describe_learned, is_learned_results

    out = Path(task.output)
    assert task.learn is not None
    if not out.is_file() or not is_learned_results(out):
        return None
    try:
        info = describe_learned(out)
    except UserError:
        return None
    opts: Any = info["options"]
    certs: Any = info["certificates"]
    _, seed, budget = task.learn
    same = (info["game_yaml"] == task.text and info["seed"] == seed
            and opts.get("iterations") == iterations
            and (budget is None or opts.get("budget") == budget))  # fmt: skip
    return dict(certs) if same and isinstance(certs, dict) and certs else None


def _run_learn_task(task: Task, t0: float) -> Outcome:
    """``mftg learn`` on one variant's text (or its certificates read back when current)."""
    from ..game.compile import compile_game
    from . import interrupts
    from .learning import learn_options, run_learn

    assert task.learn is not None
    iterations, seed, budget = task.learn
    try:
        game = compile_game(task.text, task.game_file)
        opts = learn_options(game, iterations=iterations, seed=seed, budget=budget)
        if not task.force:
            done = _learned_up_to_date(task, opts.iterations)
            if done is not None:
                return Outcome(task.index, "skipped", seconds=time.perf_counter() - t0,
                               certificates=done)  # fmt: skip
        sol = run_learn(game, opts, Path(task.output),
                        progress=lambda *_: interrupts.check())  # fmt: skip
    except UserError as e:
        return Outcome(
            task.index, "failed", message="\n".join(e.problems), seconds=time.perf_counter() - t0
        )
    return Outcome(task.index, "ok", seconds=time.perf_counter() - t0,
                   certificates=dict(sol.certificates))  # fmt: skip


_BUSY = threading.Event()  # a pool process is running a task


def _init_worker(threads: int, parent: int) -> None:
    """Pool process start: numba threads shared out, Ctrl-C/SIGTERM turned into exceptions
    during a task (so a stopped solve removes its temporary file) and into a quiet exit between
    tasks, a watch on the sweep's process, so that this one exits when it does (``kill -9``
    included), and a wait until no process compiles into numba's cache (the sweep's process
    holds the lock while it loads every kernel: :func:`_run_pool`)."""
    import numba

    from . import interrupts

    interrupts.install()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _worker_signal)
    threading.Thread(target=_watch_parent, args=(parent,), name="mftg-parent", daemon=True).start()
    numba.set_num_threads(max(1, min(threads, int(numba.config.NUMBA_NUM_THREADS))))  # type: ignore[attr-defined]
    _wait_for_compilers()


def _wait_for_compilers() -> None:
    """Return once no process of this user on this node compiles into numba's cache (a shared
    hold of the lock an exclusive compile takes: several processes may load at once)."""
    from .warmup import lock_path

    with open(lock_path(), "a") as f:
        fcntl.flock(f, fcntl.LOCK_SH)
        fcntl.flock(f, fcntl.LOCK_UN)


#: what the pool's server imports once, before it forks the processes (each would otherwise
#: import numpy, numba and the solver itself; a missing one is skipped by multiprocessing)
_POOL_PRELOAD = ["__main__", "mftg_cli.runtime.jobs", "mftg_cli.runtime.results_file"]


def _worker_signal(signum: int, frame: object) -> None:
    from . import interrupts

    if not _BUSY.is_set():  # waiting for a task: nothing to clean up, no traceback to print
        _exit_now(143 if signum == signal.SIGTERM else 130)
    interrupts.handle(signum)


def _exit_now(code: int) -> None:
    """Leave the pool process at once, after multiprocessing's own exit steps: they unlink the
    named semaphores this process created (numba's thread-pool lock), which the resource
    tracker would otherwise report as "leaked semaphore objects" (issue 20)."""
    try:
        from multiprocessing import util

        util._exit_function()  # type: ignore[attr-defined]
    except Exception:
        pass
    os._exit(code)


def _wait_exit(pid: int) -> None:
    """Return when process ``pid`` has exited (a pidfd where the system has them)."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return
    except (AttributeError, OSError):  # no pidfd (old kernel, not Linux): poll
        while True:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                return
            except PermissionError:
                pass
            time.sleep(0.5)
    try:
        select.select([fd], [], [])
    finally:
        os.close(fd)


def _watch_parent(parent: int) -> None:
    """Exit when the sweep's process is gone. The pool's forkserver stays alive while its
    children live, and the children hold the resource tracker's pipe open, so without this a
    ``kill -9`` of the sweep left all of them running (about 250 MB each)."""
    _wait_exit(parent)
    if _BUSY.is_set():
        os.kill(os.getpid(), signal.SIGTERM)  # the running solve stops and removes its file
        time.sleep(ORPHAN_GRACE)  # compiled code may hold the signal back a while
    _exit_now(143)


def _pool_task(task: Task) -> Outcome:
    """:func:`run_task` in a pool process, which exits when interrupted (a pool process that
    went on would take the next variant)."""
    from . import interrupts

    _BUSY.set()
    try:
        return run_task(task)
    except KeyboardInterrupt as e:
        _exit_now(143 if isinstance(e, interrupts.Terminated) else 130)
        raise  # unreachable: _exit_now does not return
    finally:
        _BUSY.clear()


def usable_cores() -> int:
    """The cores this process may run on (its affinity), not all the machine's."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


@dataclass(frozen=True)
class JobsPlan:
    """How many local processes a sweep runs and the memory each variant may plan to use."""

    jobs: int
    max_memory: int
    note: str | None = None  # said on stderr: --jobs was capped


def plan_jobs(
    requested: int | None, variants: int, oversubscribe: bool = False,
    max_memory: int | None = None,
) -> JobsPlan:  # fmt: skip
    """Local processes for ``variants`` variants: ``requested`` (``--jobs``) or the usable
    cores, capped at the cores unless ``oversubscribe``, at the variants, and at what the
    memory limit holds (:data:`PROCESS_BYTES` a process before any solve): a default is
    lowered silently, an explicit ``--jobs`` that does not fit is refused (exit 2).
    ``max_memory`` per variant defaults to the limit left after the processes, shared out."""
    from ..memory import format_bytes, memory_limit

    if requested is not None and (isinstance(requested, bool) or requested < 1):
        raise UserError(f"--jobs: must be at least 1, not {requested!r}")
    cores = usable_cores()
    limit = memory_limit(None)
    n = cores if requested is None else int(requested)
    note = None
    if requested is not None and n > cores and not oversubscribe:
        note = (f"--jobs: {n} is more than the {cores} cores; running {cores} processes "
                f"(--oversubscribe runs {n})")  # fmt: skip
        n = cores
    n = max(1, min(n, variants))
    if n > 1:
        fit = max(1, limit // PROCESS_BYTES)
        if n > fit and requested is not None:
            raise UserError(
                f"--jobs: {n} processes need about {format_bytes(n * PROCESS_BYTES)} before "
                f"any solve ({format_bytes(PROCESS_BYTES)} each), over the memory limit of "
                f"{format_bytes(limit)}; give --jobs {fit} or fewer"
            )
        n = min(n, fit)
    if max_memory is None:
        spare = limit - (n * PROCESS_BYTES if n > 1 else 0)
        max_memory = max(1, spare // n)
    return JobsPlan(n, max_memory, note)


# ---------------------------------------------------------------------------------------------
# running the sweep


@dataclass
class SweepReport:
    """This run's rows (``rows``, in variant order) and the rows of earlier runs whose
    variants are still in the output folder (``earlier``); ``sweep.csv``/``sweep.json`` and
    ``--json`` hold both, this run's first."""

    plan: SweepPlan
    rows: list[dict[str, object]] = field(default_factory=list)
    seconds: float = 0.0
    earlier: list[dict[str, object]] = field(default_factory=list)

    @property
    def failed(self) -> int:
        return sum(r["status"] == "failed" for r in self.rows)

    @property
    def internal_errors(self) -> int:
        return sum(bool(r.get("internal")) for r in self.rows)

    def to_json(self) -> dict[str, object]:
        rows = [*self.rows, *self.earlier]
        return {"rows": [{k: v for k, v in r.items() if k != "internal"} for r in rows]}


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
        "run": "current",
        "internal": o.internal,
        **(_learned_columns(o.certificates) if o.certificates is not None else {}),
    }


#: the columns of a learned variant (``mftg sweep --learn``), after the value columns
LEARNED_COLUMNS = ("blue_guaranteed", "blue_exact", "red_guaranteed", "red_exact",
                   "exploitability")  # fmt: skip


def _learned_columns(certs: dict[str, Any]) -> dict[str, object]:
    """A learned variant's certified guarantees (Blue's learned strategy secures at least
    ``blue_guaranteed``, Red's concedes at most ``red_guaranteed``; ``*_exact`` false: a search
    bound, see ``mftg certify``)."""
    b, r = certs.get("blue") or {}, certs.get("red") or {}
    return {"blue_guaranteed": b.get("guaranteed"), "blue_exact": b.get("exact"),
            "red_guaranteed": r.get("guaranteed"), "red_exact": r.get("exact"),
            "exploitability": certs.get("exploitability")}  # fmt: skip


def csv_rows(rows: Sequence[dict[str, object]], keys: Sequence[str],
             learned: bool = False) -> list[dict[str, object]]:  # fmt: skip
    """The table of ``sweep.csv``: one column per key (empty where a row's run did not set
    it), then resolutions, values, their difference ``upper_minus_lower`` (not a "gap": that is
    the finite-population suboptimality of ``mftg gap``), status, and which run solved it."""
    out = []
    for r in rows:
        values: Any = r["values"]
        res: Any = r["resolution"]
        lo, up = r["lower_value"], r["upper_value"]
        diff = up - lo if isinstance(lo, float) and isinstance(up, float) else None
        out.append(
            {
                **{k: values.get(k, "") for k in keys},
                "resolution_blue": res["blue"],
                "resolution_red": res["red"],
                "lower_value": "" if lo is None else repr(lo),
                "upper_value": "" if up is None else repr(up),
                "upper_minus_lower": "" if diff is None else repr(diff),
                "status": r["status"],
                "message": " | ".join(str(r["message"]).splitlines()),
                "output": r["output"],
                "seconds": r["seconds"],
                "run": r.get("run", "current"),
                **({k: "" if r.get(k) is None else repr(r[k]) for k in LEARNED_COLUMNS}
                   if learned else {}),
            }
        )
    return out


def check_solve_options(
    plan: SweepPlan, tolerance: float | None, max_iterations: int | None, policies: str = "full"
) -> None:
    """Refuse, before any work, ``--policies`` that is not a mode, and ``--tolerance`` or
    ``--max-iterations`` out of range or given for a game with a finite horizon (the checks of
    ``mftg solve``, on the first variant: a sweep changes numbers, never whether the horizon
    is infinite). A first variant that does not compile is left to fail as a variant does,
    with its own message."""
    from ..coordinator.solver import POLICY_MODES

    if policies not in POLICY_MODES:
        raise UserError(f"--policies: must be one of {', '.join(POLICY_MODES)}, not {policies!r}")
    if tolerance is None and max_iterations is None:
        return
    from ..game.compile import compile_game
    from .jobs import stationary_options

    first = plan.variants[0]
    try:
        game = compile_game(first.text, str(plan.game_path))
    except UserError:
        return
    stationary_options(game, tolerance, max_iterations, None)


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


# --------------------------------------------------------------------------- the folder lock
class FolderLock:
    """An exclusive ``flock`` on ``DIR/.sweep.lock``, released by :meth:`release` or when the
    process ends (the system drops it, so a killed sweep never leaves the folder locked)."""

    def __init__(self, fd: int, path: Path) -> None:
        self.fd = fd
        self.path = path

    def release(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def lock_folder(d: Path) -> FolderLock:
    """Lock the output folder for this sweep, or exit 2 naming the sweep that holds it."""
    path = d / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as e:
        raise UserError(f"--output: cannot lock the folder {d} ({e.strerror or e})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = _holder(fd)
        os.close(fd)
        raise UserError(
            f"--output: {d} is in use by another sweep ({holder}); wait for it to finish or "
            "give another --output"
        ) from None
    except OSError as e:  # a file system without locks: refuse rather than risk a mix-up
        os.close(fd)
        raise UserError(f"--output: cannot lock the folder {d} ({e.strerror or e})") from None
    info = {"pid": os.getpid(), "host": socket.gethostname(),
            "started": _dt.datetime.now().isoformat(timespec="seconds")}  # fmt: skip
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
    except OSError:
        pass  # who holds it is only for the message of a second sweep
    return FolderLock(fd, path)


def _holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0) or b"{}")
        return f"pid {int(info['pid'])} on {info['host']}, started {info['started']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "a process that is starting"


def release(plan: SweepPlan) -> None:
    """Release the folder's lock (a no-op when this plan does not hold it)."""
    lock = plan.lock
    if isinstance(lock, FolderLock):
        lock.release()
    plan.lock = None


# --------------------------------------------------------------------------- output files
def _write_text(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8")


def output_paths(plan: SweepPlan) -> list[Path]:
    """Every file a sweep writes into its folder."""
    d = plan.output_dir
    return [
        *(p for v in plan.variants for p in (v.game_file, v.output)),
        d / "sweep.csv", d / "sweep.json", d / LOCK_NAME,
    ]  # fmt: skip


def check_inputs_kept(plan: SweepPlan, more: Sequence[tuple[str, Path]] = ()) -> None:
    """Refuse (exit 2) a sweep that would write over a file the user passed in: the game file
    as a variant file, a results file, ``sweep.csv``, ``sweep.json`` or the lock; ``more``:
    other outputs, ``(option, path)``, such as ``--plot``."""
    game = plan.game_path
    try:
        if not game.exists() or not game.is_file():
            return  # /dev/stdin and the like: nothing the sweep writes can be them
    except OSError:
        return
    for option, out in [*(("--output", p) for p in output_paths(plan)), *more]:
        try:
            same = out.exists() and out.samefile(game)
        except OSError:
            same = False
        if same:
            raise UserError(f"{option}: {out} is the game file itself (it would be overwritten)")


def _write_variant_files(plan: SweepPlan) -> None:
    """Each variant's game text as ``<stem>.yaml`` (left alone when already identical)."""
    for v in plan.variants:
        try:
            if v.game_file.read_text(encoding="utf-8") == v.text:
                continue
        except (OSError, UnicodeDecodeError):
            pass
        write_atomic(v.game_file, lambda tmp, v=v: _write_text(tmp, v.text))  # type: ignore[misc]


def prepare_output(plan: SweepPlan) -> None:
    """Create the output folder, lock it for this sweep and write the variant files (once; a
    UserError names ``--output`` when the folder cannot be used, is in use by another sweep, or
    a file the sweep would write is the game file)."""
    if plan.prepared:
        return
    check_inputs_kept(plan)
    _prepare_dir(plan)
    if plan.lock is None:
        plan.lock = lock_folder(plan.output_dir)
    try:
        _write_variant_files(plan)
    except BaseException:
        release(plan)
        raise
    plan.prepared = True


#: Largest sweep.json of an earlier run read back (a real one is kilobytes a variant).
_MAX_EARLIER_BYTES = 64 * 1024**2


def earlier_rows(plan: SweepPlan) -> list[dict[str, object]]:
    """The rows of the folder's previous ``sweep.json`` whose variants are not part of this
    run and are still in the folder: the variant file is there and, for a solved one, its
    results file too, embedding that very text (a row is never carried with numbers its files
    no longer back). Paths are re-rooted in the folder; ``run`` becomes ``earlier``."""
    d = plan.output_dir
    path = d / "sweep.json"
    try:
        if path.stat().st_size > _MAX_EARLIER_BYTES:
            return []
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    rows = old.get("rows") if isinstance(old, dict) else None
    if not isinstance(rows, list):
        return []
    mine = {v.output.name for v in plan.variants}
    out: list[dict[str, object]] = []
    seen: set[str] = set()
    for r in rows:
        try:
            out_name, game_name = Path(str(r["output"])).name, Path(str(r["game"])).name
            status = r["status"]
            if not isinstance(r["values"], dict) or not isinstance(r["resolution"], dict):
                continue
        except (KeyError, TypeError):
            continue
        if out_name in mine or out_name in seen or status not in ("ok", "skipped", "failed"):
            continue
        game_file, result = d / game_name, d / out_name
        try:
            text = game_file.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            continue
        if status != "failed" and _embedded_text(result) != text:
            continue
        seen.add(out_name)
        out.append({**r, "output": str(result), "game": str(game_file), "run": "earlier"})
    return out


def _embedded_text(path: Path) -> str | None:
    """The game text a results file embeds (one attribute read), None when unreadable."""
    try:
        import h5py

        with h5py.File(path, "r") as f:
            v = f.attrs.get("game_yaml")
    except Exception:
        return None
    if isinstance(v, bytes):
        v = v.decode("utf-8", "replace")
    return v if isinstance(v, str) else None


def run_sweep(
    plan: SweepPlan,
    jobs: int = 1,
    client: Client | None = None,
    force: bool = False,
    max_memory: int | None = None,
    on_done: Callable[[dict[str, object]], None] | None = None,
    *,
    task_timeout: float | None = SWEEP_TASK_TIMEOUT,
    option: str = "--scheduler",
    tolerance: float | None = None,
    max_iterations: int | None = None,
    policies: str = "full",
    learn: tuple[int | None, int, float | None] | None = None,
) -> SweepReport:
    """Solve every variant (``jobs`` local processes, or tasks on ``client``), then write
    ``sweep.csv`` and ``sweep.json`` into the output folder. Rows are in variant order
    whatever order they finish in; ``on_done(row)`` is called as each finishes. The folder is
    locked for the whole run (:func:`prepare_output`). On a cluster, ``task_timeout``: seconds
    without a variant finishing before the rest are failed (None: no limit); ``option`` names
    where the address came from in messages. ``policies``, ``tolerance``, ``max_iterations``:
    as ``mftg solve``'s options, for every variant (check them first with
    :func:`check_solve_options`); a results file is current only if it keeps the policy
    tables asked for and its bound meets the tolerance. ``learn``: ``(iterations, seed,
    budget)`` of ``mftg learn``: each variant is learned and certified instead (its row gains
    :data:`LEARNED_COLUMNS`, its value columns stay empty); current if its file was learned
    from the same text with the same seed, iterations and budget, and certified."""
    t0 = time.perf_counter()
    prepare_output(plan)
    stop = (tolerance, max_iterations, policies)
    try:
        report = _run_locked(plan, jobs, client, force, max_memory, on_done, task_timeout, option,
                             stop, learn)  # fmt: skip
    finally:
        release(plan)
    report.seconds = time.perf_counter() - t0
    return report


def _run_locked(
    plan: SweepPlan, jobs: int, client: Client | None, force: bool, max_memory: int | None,
    on_done: Callable[[dict[str, object]], None] | None, task_timeout: float | None, option: str,
    stop: tuple[float | None, int | None, str] = (None, None, "full"),
    learn: tuple[int | None, int, float | None] | None = None,
) -> SweepReport:  # fmt: skip
    build = None
    if client is not None:
        from .cluster import package_build

        build = package_build()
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
            build,
            *stop,
            learn=learn,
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
                        output=str(plan.variants[t.index].output), build=None)  # fmt: skip
        if not force and learn is None and _up_to_date(local) is not None:
            interrupts.check()
            try:
                done(run_task(local))
            except Exception as e:
                done(crashed(t.index, e))
        else:
            todo.append(t)
    if client is not None and todo:
        _run_dask(client, todo, done, crashed, task_timeout, option)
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
    report.earlier = earlier_rows(plan)
    keys = list(plan.keys)
    for r in report.earlier:
        values: Any = r["values"]
        keys += [k for k in values if k not in keys]
    rows = [*report.rows, *report.earlier]
    learned = any("blue_guaranteed" in r for r in rows)
    write_csv(csv_rows(rows, keys, learned), plan.output_dir / "sweep.csv")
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
    from .warmup import compile_all, lock_path

    threads = max(1, usable_cores() // workers)
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(_POOL_PRELOAD)  # (only before this process's server starts)
    ex = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(threads, os.getpid()))  # fmt: skip
    try:
        # This process loads (or compiles once) every kernel under the exclusive lock while the
        # pool starts: the processes wait for it (_wait_for_compilers), then load what they
        # need from the cache together, never into a cache being written.
        with open(lock_path(), "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                futures: dict[Future[Outcome], int] = {
                    ex.submit(_pool_task, t): t.index for t in tasks
                }
                compile_all()
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
        for f in as_completed(futures):
            interrupts.check()
            try:
                o = f.result()
            except Exception as e:  # a bug in the task, or a worker that died
                o = crashed(futures[f], e)
            done(o)
    except BaseException:
        # Our own pool's processes: SIGTERM makes a running solve raise (its temporary file is
        # removed, nothing is renamed) and the process exit (_pool_task); an idle one exits.
        procs = list((getattr(ex, "_processes", None) or {}).values())
        for p in procs:
            p.terminate()
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(timeout=10)
        raise
    ex.shutdown(wait=True)


def _cluster_failure(e: BaseException) -> bool:
    """A failure of the cluster (a worker lost, data gone, the scheduler closed), not a bug."""
    names = {c.__name__ for c in type(e).__mro__}
    return bool(names & {"KilledWorker", "CancelledError", "FutureCancelledError",
                         "CommClosedError", "TimeoutError", "OSError"})  # fmt: skip


def _run_dask(
    client: Client,
    tasks: list[Task],
    done: Callable[[Outcome], None],
    crashed: Callable[[int, BaseException], Outcome],
    task_timeout: float | None = SWEEP_TASK_TIMEOUT,
    option: str = "--scheduler",
) -> None:
    """Each variant one task (``pure=False``: a rerun solves again); solved on its worker.

    A task that fails by the cluster (its worker lost for good, a worker of another mftg) is
    a failed variant with one line; when no variant finishes for ``task_timeout`` seconds, or
    the client loses its scheduler, every variant still running is failed with that reason,
    and the sweep goes on to write its tables."""
    from . import interrupts
    from .cluster import WrongBuild

    address = getattr(getattr(client, "scheduler", None), "address", "?")
    futures = [client.submit(run_task, t, pure=False, key=f"mftg-sweep-{t.index}-{os.getpid()}-"
                             f"{time.time_ns()}") for t in tasks]  # fmt: skip
    index = {f.key: t.index for f, t in zip(futures, tasks, strict=True)}
    left = list(futures)
    last = checked = time.monotonic()
    try:
        while left:
            ready = [f for f in left if f.done()]
            for f in ready:
                left.remove(f)
                try:
                    o = f.result()
                except WrongBuild as e:
                    o = Outcome(index[f.key], "failed", message=f"{option}: {e}")
                except Exception as e:
                    if not _cluster_failure(e):
                        o = crashed(index[f.key], e)
                    else:
                        why = " ".join(str(e).split())[:300] or type(e).__name__
                        msg = (f"{option}: the dask cluster at {address} could not run it "
                               f"({type(e).__name__}: {why})")  # fmt: skip
                        o = Outcome(index[f.key], "failed", message=msg)
                done(o)
            now = time.monotonic()
            if ready:
                last = now
                continue
            interrupts.check()
            time.sleep(0.05)
            reason = None
            if task_timeout is not None and now - last > task_timeout:
                reason = (f"no variant finished within {task_timeout:g} s on the dask cluster "
                          f"at {address} (--task-timeout)")  # fmt: skip
            elif now - checked >= 1.0:
                checked = now
                if client.status not in ("running", "connecting"):
                    reason = f"lost the dask scheduler at {address} (client {client.status})"
            if reason is not None:
                _cancel(client, left)
                for f in left:
                    done(Outcome(index[f.key], "failed", message=f"{option}: {reason}"))
                return
    except BaseException:
        _cancel(client, futures)
        raise


def _cancel(client: Client, futures: Sequence[object]) -> None:
    try:
        client.cancel(list(futures))
    except Exception:
        pass  # the scheduler is gone: nothing to cancel
