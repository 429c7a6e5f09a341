"""Memory: what the machine has, the default limit of a command, and sizes for messages.

Every command that may allocate a lot estimates the bytes first and refuses (exit 2) above
:func:`memory_limit`: ``--max-memory`` when given, else 80% of the available memory.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import cast

#: Share of the available memory a command may plan to use without ``--max-memory``.
DEFAULT_SHARE = 0.8


def available_memory() -> int:
    """MemAvailable from /proc/meminfo (bytes; a large default where it cannot be read), and
    no more than the address space this process may still map under ``ulimit -v``
    (RLIMIT_AS minus what is mapped already), so a capped run is refused, not killed."""
    avail = _proc_bytes("/proc/meminfo", "MemAvailable:")
    return min(16 * 1024**3 if avail is None else avail, _address_space_left())


def _proc_bytes(path: str, key: str) -> int | None:
    """The first ``key`` line of a /proc file (a number of kB) in bytes; None where there is
    no such line or the file cannot be read."""
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(key):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _address_space_left() -> int:
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, ValueError):
        return 1 << 62
    if soft == resource.RLIM_INFINITY or soft < 0:
        return 1 << 62
    mapped = _proc_bytes("/proc/self/status", "VmSize:")
    return max(0, soft - (mapped or 0))


def memory_limit(max_memory: int | None) -> int:
    """``max_memory`` (bytes) when given, else :data:`DEFAULT_SHARE` of :func:`available_memory`."""
    return int(DEFAULT_SHARE * available_memory()) if max_memory is None else max_memory


def format_bytes(n: float) -> str:
    """``12.3 MiB``, ``1.50 GiB``: a size for messages."""
    if n >= 1024**4:
        return f"{n / 1024**4:.3g} TiB"
    if n >= 1024**3:
        return f"{n / 1024**3:.2f} GiB"
    if n >= 1024**2:
        return f"{n / 1024**2:.1f} MiB"
    return f"{n / 1024:.1f} KiB" if n >= 1024 else f"{int(n)} bytes"


def release_freed_memory() -> None:
    """Give the C heap's free pages back to the system (glibc ``malloc_trim(0)``; a no-op
    elsewhere). numpy frees large arrays to the heap, and glibc keeps freed chunks below its
    (self-raising) mmap threshold: called by the solver after each block, this returns what the
    block's temporaries left (about 0.2 GB of the 5-state benchmark's peak). Numbers unchanged."""
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


@lru_cache(maxsize=1)
def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, looked up once; None where the C library has none."""
    try:
        import ctypes
        import ctypes.util

        name = ctypes.util.find_library("c")
        fn = getattr(ctypes.CDLL(name), "malloc_trim", None) if name else None
    except OSError:
        return None
    if fn is None:
        return None
    fn.argtypes, fn.restype = [ctypes.c_size_t], ctypes.c_int
    return cast(Callable[[int], int], fn)
