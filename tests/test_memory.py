"""mftg_cli.memory.release_freed_memory: the solver calls it after each block so that freed
temporaries do not stay resident (issue 13's 5-state peak). The check, in a fresh process (a
heap of known state): memory freed to the C heap below glibc's raised mmap threshold stays
resident after ``del``, and leaves with the call."""

from __future__ import annotations

import ctypes.util
import json
import os
import platform
import subprocess
import sys

import pytest

from mftg_cli import memory

SCENARIO = """
import json, sys
import numpy as np
from mftg_cli import memory

def resident():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096

trim = sys.argv[1] == "trim"
big = np.ones(16 << 17)  # 16 MiB, mmapped; freeing it raises the mmap threshold (max 32 MiB)
del big
parts = [np.ones(1 << 17) for _ in range(300)]  # 300 x 1 MiB, now from the heap, touched
pin = np.ones(1 << 17)  # allocated after them: the heap's top stays in use
before = resident()
del parts
kept = resident()
if trim:
    memory.release_freed_memory()
print(json.dumps({"before": before, "kept": kept, "after": resident(), "pin": float(pin[0])}))
"""


def _run(mode: str) -> dict[str, int]:
    # glibc's defaults: a dask nanny started earlier in the same pytest worker (the cluster
    # tests) puts MALLOC_TRIM_THRESHOLD_=65536 into os.environ, which would make glibc trim
    # without the call and the "keep" case return its memory on its own
    env = {k: v for k, v in os.environ.items()
           if not (k.startswith("MALLOC_") or k == "GLIBC_TUNABLES")}  # fmt: skip
    out = subprocess.run([sys.executable, "-c", SCENARIO, mode], check=True,
                         capture_output=True, text=True, env=env)  # fmt: skip
    return dict(json.loads(out.stdout))


@pytest.mark.slow
@pytest.mark.skipif(
    platform.system() != "Linux" or not ctypes.util.find_library("c"), reason="glibc only"
)
def test_freed_heap_memory_is_given_back() -> None:
    MiB = 1 << 20
    without = _run("keep")
    # glibc keeps the 300 MiB of freed chunks (they are not at the top of the heap) ...
    assert without["before"] - without["after"] < 100 * MiB, without
    # ... until trimmed
    got = _run("trim")
    assert got["before"] - got["kept"] < 100 * MiB, got
    assert got["kept"] - got["after"] > 200 * MiB, got


def test_release_freed_memory_is_callable_anywhere() -> None:
    """Where there is no malloc_trim the call does nothing; twice is as good as once."""
    memory.release_freed_memory()
    memory.release_freed_memory()
    trim = memory._malloc_trim()
    assert trim is None or callable(trim)
    assert memory._malloc_trim() is trim  # looked up once
