"""Memory: what the machine has, the default limit of a command, and sizes for messages.

Every command that may allocate a lot estimates the bytes first and refuses (exit 2) above
:func:`memory_limit`: ``--max-memory`` when given, else 80% of the available memory.
"""

from __future__ import annotations

#: Share of the available memory a command may plan to use without ``--max-memory``.
DEFAULT_SHARE = 0.8


def available_memory() -> int:
    """MemAvailable from /proc/meminfo (bytes); a large default where it cannot be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 16 * 1024**3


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
