"""Connecting to a dask.distributed cluster (``--scheduler ADDRESS`` or ``MFTG_SCHEDULER``).

Only the commands that can run on a cluster import this module (and with it ``distributed``);
without an address everything stays in-process. Workers load the numba kernels under the
node-wide lock of :func:`mftg_cli.runtime.warmup.ensure_compiled`, so several workers on one
node never compile into the same cache at once.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from ..errors import UserError

if TYPE_CHECKING:
    from distributed import Client

#: environment variable naming the scheduler when ``--scheduler`` is not given
ENV = "MFTG_SCHEDULER"
#: seconds to wait for a scheduler before refusing the address
CONNECT_TIMEOUT = 5.0


def scheduler_address(option: str | None) -> str | None:
    """``--scheduler`` when given, else ``$MFTG_SCHEDULER``, else None (in-process)."""
    if option is not None:
        return option.strip() or None
    env = os.environ.get(ENV, "").strip()
    return env or None


def connect(address: str, timeout: float = CONNECT_TIMEOUT, option: str = "--scheduler") -> Client:
    """A client of the scheduler at ``address`` (``tcp://host:8786`` or ``host:8786``).

    Nobody listening, a malformed address or a timeout: :class:`UserError` (exit 2) naming the
    address, within about ``timeout`` seconds. Each worker then warms its numba kernels once
    (under the node lock) before it runs a task.
    """
    from distributed import Client

    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        why = " ".join(str(e).split()) or type(e).__name__
        raise UserError(f"{option}: cannot reach a dask scheduler at {address!r} ({why})") from None
    try:
        client.run(_warm_worker)
    except Exception as e:  # a worker that cannot import mftg_cli cannot run any task
        client.close()
        why = " ".join(str(e).split()) or type(e).__name__
        raise UserError(
            f"{option}: the workers at {address!r} cannot load mftg ({why}); install the same "
            "mftg on every worker"
        ) from None
    return client


def _warm_worker() -> None:
    from .warmup import ensure_compiled

    ensure_compiled()


def n_workers(client: Client) -> int:
    """How many workers the scheduler knows now."""
    info = client.scheduler_info()
    return len(info.get("workers", {}))
