"""Connecting to a dask.distributed cluster (``--scheduler ADDRESS`` or ``MFTG_SCHEDULER``).

Only the commands that can run on a cluster import this module (and with it ``distributed``);
without an address everything stays in-process. Every failure to connect is one line naming
the address and where it came from (``--scheduler`` or ``MFTG_SCHEDULER``), within a bounded
time: a TCP address is probed first (a dask scheduler sends its handshake as soon as it accepts
a connection, so a server that sends nothing, or something else, such as an HTTP server, is
refused within :data:`CONNECT_TIMEOUT`), then the client itself is given a deadline.

Before the first task every worker reports its mftg version and the hash of the package's own
files (:func:`package_build`); a worker whose differ from the client's is refused with exit 2
naming it, so blocks are never computed by other code. Tasks carry the client's build and check
it again on whatever worker runs them (a worker that joined later). Workers then load the numba
kernels under the node-wide lock of :func:`mftg_cli.runtime.warmup.ensure_compiled`, so several
workers on one node never compile into the same cache at once.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import socket
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from ..errors import UserError

if TYPE_CHECKING:
    from distributed import Client

#: environment variable naming the scheduler when ``--scheduler`` is not given
ENV = "MFTG_SCHEDULER"
#: seconds to wait for a scheduler (the TCP connection, its handshake, the client) before
#: refusing the address
CONNECT_TIMEOUT = 5.0
#: seconds the workers get to report their version and build (they may be busy importing)
IDENTIFY_TIMEOUT = 30.0
#: seconds the workers get to load the numba kernels (a node whose cache is cold compiles
#: them first: a few minutes; warm caches load in seconds)
WARM_TIMEOUT = 900.0
#: Largest first frame header a dask scheduler sends (its handshake is a few dozen bytes).
_MAX_HANDSHAKE = 1 << 20

T = TypeVar("T")


def scheduler_address(option: str | None) -> str | None:
    """``--scheduler`` when given, else ``$MFTG_SCHEDULER``, else None (in-process)."""
    return scheduler_source(option)[0]


def scheduler_source(option: str | None, flag: str = "--scheduler") -> tuple[str | None, str]:
    """The address and what to call it in messages: ``flag`` when the option was given, else
    ``MFTG_SCHEDULER`` (from the environment), so an error names what the user set."""
    if option is not None:
        return option.strip() or None, flag
    env = os.environ.get(ENV, "").strip()
    return env or None, ENV


# --------------------------------------------------------------------------- identity
@functools.lru_cache(maxsize=1)
def package_build() -> str:
    """sha256 of the package's own source files (names and contents, in name order): two
    installs compute the same numbers only when this is equal, whatever their version says."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def identity() -> tuple[str, str]:
    """``(mftg version, package build)`` of this process."""
    from .._version import __version__

    return __version__, package_build()


class WrongBuild(RuntimeError):
    """A task ran on a worker whose mftg is not the client's (raised on the worker)."""


def check_build(expected: str | None) -> None:
    """On a worker: refuse to run a task for a client of another build (None: unchecked)."""
    if expected is None or expected == package_build():
        return
    try:
        from distributed import get_worker

        where = get_worker().address
    except Exception:  # not on a dask worker (tests call the task functions directly)
        where = "this process"
    version, build = identity()
    raise WrongBuild(
        f"worker {where} runs mftg {version} (build {build[:12]}), not the client's build "
        f"{expected[:12]}; install the same mftg on every worker"
    )


# --------------------------------------------------------------------------- connecting
def connect(address: str, timeout: float | None = None, option: str = "--scheduler") -> Client:
    """A client of the scheduler at ``address`` (``tcp://host:8786`` or ``host:8786``) whose
    workers all run this mftg.

    Nobody listening, an unroutable or malformed address, a server that is not a dask
    scheduler, a worker of another mftg version or build, or a worker that cannot load mftg:
    :class:`UserError` (exit 2) naming ``option`` and the address, within about
    ``timeout`` seconds (default :data:`CONNECT_TIMEOUT`; :data:`IDENTIFY_TIMEOUT` for the
    workers' reports).
    """
    timeout = CONNECT_TIMEOUT if timeout is None else timeout
    where = f"{option}: cannot reach a dask scheduler at {address!r}"
    _probe(address, timeout, where, f"{option}: {address!r} is not a dask scheduler")
    client = bounded(lambda: _new_client(address, timeout), 2 * timeout + 5, where)
    try:
        _check_workers(client, address, option)
        bounded(lambda: client.run(_warm_worker), WARM_TIMEOUT,
                f"{option}: the workers at {address!r} could not load the kernels")  # fmt: skip
    except BaseException as e:
        close_quietly(client)
        if isinstance(e, UserError | KeyboardInterrupt):
            raise
        raise UserError(
            f"{option}: the workers at {address!r} cannot load mftg ({_why(e)}); install the "
            "same mftg on every worker"
        ) from None
    return client


def _why(e: BaseException) -> str:
    return " ".join(str(e).split())[:300] or type(e).__name__


def _host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a plain TCP address, None for other protocols (tls://, ucx://, ...)."""
    rest = address
    if "://" in address:
        proto, rest = address.split("://", 1)
        if proto != "tcp":
            return None
    host, sep, port = rest.rstrip("/").rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise ValueError("expected tcp://HOST:PORT or HOST:PORT")
    return host.strip("[]"), int(port)


def _probe(address: str, timeout: float, where: str, not_dask: str) -> None:
    """Refuse a TCP address that does not answer like a dask scheduler, within ``timeout``.

    A dask scheduler writes its handshake as soon as it accepts a connection: a message whose
    first 8 bytes are a small little-endian length. An HTTP server (or any server waiting for a
    request) sends nothing; a server of another protocol sends something else.
    """
    try:
        hp = _host_port(address)
    except ValueError as e:
        raise UserError(f"{where} ({e})") from None
    if hp is None:
        return
    try:
        sock = socket.create_connection(hp, timeout=timeout)
    except TimeoutError:
        raise UserError(f"{where} (no answer within {timeout:g} s)") from None
    except OSError as e:
        raise UserError(f"{where} ({e.strerror or _why(e)})") from None
    head = b""
    closed = False
    try:
        sock.settimeout(timeout)
        try:
            while len(head) < 8:
                chunk = sock.recv(8 - len(head))
                if not chunk:
                    closed = True
                    break
                head += chunk
        except TimeoutError:
            pass
        except OSError as e:
            raise UserError(f"{where} ({e.strerror or _why(e)})") from None
    finally:
        sock.close()
    if len(head) < 8:
        what = "closed the connection" if closed else f"sent nothing within {timeout:g} s"
        raise UserError(f"{not_dask} (the server there {what})")
    size = int.from_bytes(head, "little")
    if not 0 < size <= _MAX_HANDSHAKE:
        raise UserError(f"{not_dask} (the server there answered {head!r})")


def _new_client(address: str, timeout: float) -> Client:
    from distributed import Client

    class _Client(Client):
        def start(self, **kwargs: object) -> None:
            try:
                super().start(**kwargs)
            except BaseException:
                # A client that failed to start is closed here, at once: left to its __del__
                # it waits 10 s for a scheduler that is not there and prints "Exception
                # ignored in Client.__del__".
                self.status = "closed"
                try:
                    self._loop_runner.stop()
                except Exception:
                    pass
                raise

    return _Client(address, timeout=timeout, set_as_default=False)


def bounded(fn: Callable[[], T], seconds: float | None, where: str) -> T:
    """``fn()`` with a deadline: run in a thread, so a peer that stops answering part way
    cannot hang the command; every exception is one line naming ``where``."""
    box: dict[str, object] = {}

    def run() -> None:
        try:
            box["value"] = fn()
        except BaseException as e:
            box["error"] = e

    th = threading.Thread(target=run, name="mftg-connect", daemon=True)
    th.start()
    th.join(IDENTIFY_TIMEOUT if seconds is None else seconds)
    if th.is_alive():
        limit = IDENTIFY_TIMEOUT if seconds is None else seconds
        raise UserError(f"{where}: no complete answer within {limit:g} s")
    if "error" in box:
        e = box["error"]
        assert isinstance(e, BaseException)
        if isinstance(e, UserError | KeyboardInterrupt):
            raise e
        raise UserError(f"{where} ({type(e).__name__}: {_why(e)})") from None
    return box["value"]  # type: ignore[return-value]


def _check_workers(client: Client, address: str, option: str) -> None:
    """Every worker's mftg version and build equal this process's, else exit 2 naming each
    worker that differs (before any task runs)."""
    mine = identity()
    got = bounded(lambda: client.run(identity, on_error="return"), None,
                  f"{option}: the workers at {address!r} did not report their mftg")  # fmt: skip
    problems = []
    for worker, ident in sorted(got.items()):
        if isinstance(ident, BaseException):
            problems.append(
                f"{option}: worker {worker} of {address!r} cannot load mftg ({_why(ident)}); "
                "install the same mftg on every worker"
            )
        elif tuple(ident) != mine:
            version, build = ident
            problems.append(
                f"{option}: worker {worker} of {address!r} runs mftg {version} (build "
                f"{build[:12]}), not this mftg {mine[0]} (build {mine[1][:12]}); install the "
                "same mftg on every worker"
            )
    if problems:
        raise UserError(problems)


def _warm_worker() -> None:
    from .warmup import ensure_compiled

    ensure_compiled()


def close_quietly(client: Client, timeout: float = 5.0) -> None:
    """Close a client within ``timeout`` seconds whatever the state of its scheduler (a
    scheduler that is gone would make ``close`` wait and raise from a destructor)."""
    try:
        client.close(timeout=timeout)
    except BaseException:
        try:
            client.status = "closed"
            client._loop_runner.stop()
        except Exception:
            pass


def quiet_logs() -> None:
    """distributed's client-side log lines (ERROR tracebacks when a scheduler goes away) are
    not for the user: mftg reports each cluster failure as one line of its own."""
    import distributed  # noqa: F401  (its import configures its loggers: set them after)

    for name in ("distributed", "distributed.client", "distributed.core", "distributed.comm",
                 "distributed.batched", "distributed.utils"):  # fmt: skip
        logging.getLogger(name).setLevel(logging.CRITICAL)


def n_workers(client: Client) -> int:
    """How many workers the scheduler knows now."""
    return len(worker_addresses(client))


def worker_addresses(client: Client) -> set[str]:
    """The addresses of the workers the scheduler knows now."""
    try:
        info = client.scheduler_info()
    except Exception:
        return set()
    return set(info.get("workers", {}))
