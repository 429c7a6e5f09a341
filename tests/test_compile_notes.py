"""Issue 28, item 4: kernels compile on first use with a one-line note (mftg_cli/cli/compiling.py),
and ``make install`` compiles only the quick start's (mftg_cli/runtime/warmup.py --quick)."""

from __future__ import annotations

import pytest
from numba import njit
from numba.core import event

from mftg_cli.cli import compiling
from mftg_cli.runtime import warmup


def _kernel_named(name: str):  # type: ignore[no-untyped-def]
    def f(x):  # type: ignore[no-untyped-def]
        return x + 1

    f.__name__ = f.__qualname__ = name
    f.__module__ = "mftg_cli.coordinator.fake"
    return njit(f)


def test_a_long_kernel_compiling_is_announced_and_timed(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(compiling.LONG, "fake_kernel", ("the fake kernel", "about 1 s"))
    listener = compiling.CompileNotes()
    event.register("numba:compile", listener)
    try:
        k = _kernel_named("fake_kernel")
        assert k(1) == 2  # compiles (no cache): one note before, one after
        assert k(2) == 3  # already compiled: nothing more
        quiet = _kernel_named("short_kernel")
        assert quiet(1) == 2  # not a long kernel: no note
    finally:
        event.unregister("numba:compile", listener)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2, err
    assert err[0].startswith("mftg: compiling the fake kernel for these array shapes, once per "
                             "machine (about 1 s; ")  # fmt: skip
    assert err[1].startswith("mftg: compiled in ") and err[1].endswith(" s")
    assert listener.depth == 0


def test_every_long_kernel_named_exists() -> None:
    """The table names real kernels (a renamed kernel would silently lose its note)."""
    import importlib

    names = set()
    for mod in ("dpkernel", "reachable", "policies", "stationary", "product", "blocks"):
        m = importlib.import_module(f"mftg_cli.coordinator.{mod}")
        names |= {n for n in vars(m) if hasattr(getattr(m, n), "py_func")}
    assert set(compiling.LONG) <= names, set(compiling.LONG) - names


def test_the_warmup_takes_one_optional_flag() -> None:
    with pytest.raises(SystemExit, match="usage"):
        warmup.main(["--fast"])
