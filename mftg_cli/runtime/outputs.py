"""Writing outputs so that nothing is lost: a temporary file beside the target, flushed, then
renamed onto it. Every output of the tool (results HDF5, CSV, figures) goes through
:func:`atomic_path`; :func:`check_writable` refuses an output path before any work is done.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import UserError


def _tmp_prefix(path: Path) -> str:
    return f".{path.name}.tmp-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def _remove_stale_temporaries(path: Path) -> None:
    """Delete temporary files of ``path`` left by writers that were killed (SIGKILL, power off).

    Only ``.NAME.tmp-PID`` files whose process no longer exists are removed.
    """
    prefix = _tmp_prefix(path)
    try:
        entries = list(os.scandir(path.parent if str(path.parent) else "."))
    except OSError:
        return
    for entry in entries:
        pid = entry.name[len(prefix) :]
        if entry.name.startswith(prefix) and pid.isdigit() and int(pid) != os.getpid():
            if not _pid_alive(int(pid)):
                Path(entry.path).unlink(missing_ok=True)


def _fsync(path: Path, directory: bool = False) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    except OSError:
        if directory:
            return  # best effort: some systems cannot open a folder
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not directory:
            raise
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    The temporary file (``.NAME.tmp-PID`` in the target folder) is flushed to disk before the
    rename, so ``path`` is always either its previous content or the complete new file. On any
    exception (including Ctrl-C) the temporary file is removed and ``path`` is untouched; an
    interrupt swallowed by compiled code (:mod:`mftg_cli.runtime.interrupts`) still prevents the
    rename. An operating-system error while writing (disk full, permissions) is a
    :class:`UserError`.
    """
    from . import interrupts

    path = Path(path)
    _remove_stale_temporaries(path)
    tmp = path.with_name(f"{_tmp_prefix(path)}{os.getpid()}")
    try:
        yield tmp
        _fsync(tmp)
        interrupts.check()
        os.replace(tmp, path)
    except BaseException as e:
        tmp.unlink(missing_ok=True)
        if isinstance(e, OSError):
            why = " ".join(str(e).split())
            raise UserError(f"{path}: cannot write: {why}") from e
        raise
    _fsync(path.parent if str(path.parent) else Path("."), directory=True)


def check_writable(path: Path, option: str = "--output") -> None:
    """Refuse (exit 2) an output path whose folder does not exist or cannot be written, or
    that the file system cannot hold (a name too long: ENAMETOOLONG)."""
    path = Path(path)
    try:
        _check_writable(path, option)
    except OSError as e:
        raise UserError(f"{option}: {path}: {e.strerror or _one_line(e)}") from None


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


def _check_writable(path: Path, option: str) -> None:
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise UserError(f"{option}: {path} is a directory")
    if parent.exists() and not parent.is_dir():
        raise UserError(f"{option}: {parent} is not a folder, so {path} cannot be written")
    if not parent.is_dir():
        raise UserError(f"{option}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"{option}: folder {parent} is not writable")


def write_atomic(path: Path, write: Callable[[Path], None]) -> Path:
    """Run ``write(tmp)`` on a temporary file beside ``path``, then rename it onto ``path``
    (:func:`atomic_path`: flushed first, never after an interrupt).

    The temporary file is created like any other (the umask applies), so the result has the
    permissions a plain write would give it.
    """
    with atomic_path(Path(path)) as tmp:
        write(tmp)
    return Path(path)


def write_csv(rows: list[dict[str, object]], path: Path) -> Path:
    """Write ``rows`` as CSV (columns in order of first appearance, missing cells empty),
    atomically."""
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=fields, restval="")
            w.writeheader()
            w.writerows(rows)

    return write_atomic(path, write)
