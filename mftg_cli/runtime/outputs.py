"""Writing outputs so that nothing is lost: a temporary file beside the target, flushed, then
renamed onto it. Every output of the tool (results HDF5, CSV, figures) goes through
:func:`atomic_path`; :func:`check_writable` refuses an output path before any work is done.

A write the file system refuses (a full disk: ENOSPC, a file-size limit: EFBIG, a quota:
EDQUOT, EIO) is one :class:`UserError` line naming the path and the errno, and the temporary
file is removed. Libraries that crash on a failed write (HDF5: h5py segfaults in its cleanup
after one) write through a :class:`SafeFile`, which never reports a failed write to them.
"""

from __future__ import annotations

import csv
import errno as _errno
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import UserError

#: Digits a process id may take in a temporary name (Linux allows pids up to 2**22).
_PID_DIGITS = 7


def _tmp_prefix(path: Path) -> str:
    return f".{path.name}.tmp-"


def tmp_name_length(path: Path) -> int:
    """Bytes of the longest temporary name :func:`atomic_path` may use for ``path``."""
    return len(os.fsencode(_tmp_prefix(Path(path)))) + _PID_DIGITS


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
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass  # the folder went away or became read-only: nothing left to clean
        cause = write_error(e)
        if cause is not None:
            raise UserError(f"{path}: cannot write: {describe_os_error(cause)}") from e
        raise
    _fsync(path.parent if str(path.parent) else Path("."), directory=True)


def write_error(e: BaseException) -> OSError | None:
    """The operating-system error behind ``e``: ``e`` itself, or one in its chain of causes.

    Writers wrap a failed write in their own errors (matplotlib's PDF backend raises
    ``zlib.error: inconsistent stream state`` after a write failed under it), so the chain is
    searched; an interrupt is never one."""
    seen: set[int] = set()
    cur: BaseException | None = e
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return None
        if isinstance(cur, OSError) and not isinstance(cur, UserError):
            return cur
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return None


def describe_os_error(e: OSError) -> str:
    """``No space left on device (ENOSPC)``: the message and the errno's name, one line."""
    name = _errno.errorcode.get(e.errno or 0)
    why = e.strerror or " ".join(str(e).split()) or type(e).__name__
    return f"{why} ({name})" if name else why


class SafeFile:
    """A file as the HDF5 library sees it (h5py's file-object driver) that never tells it a
    write failed.

    HDF5 cannot recover from a failed write: h5py reports it from object destructors and then
    crashes (a segmentation fault under a full disk or a file-size limit, issue 20). So the
    first :class:`OSError` of a write is recorded in :attr:`error` and the write, and every
    write after it, lands in memory instead (pages of :data:`PAGE` bytes, so reads of what was
    written stay consistent and the library can finish and close its file cleanly). The writer
    checks :attr:`error` as it goes, stops adding data, and :meth:`close` raises the error once
    the library has let go of the file; the temporary file is then removed by
    :func:`atomic_path`. Memory is only used after a failure, for what is written after it.
    """

    PAGE = 1 << 16

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o666)
        self._pos = 0
        self._size = 0
        self._disk_size = 0  # bytes of the file on disk (what was written before a failure)
        self._pages: dict[int, bytearray] = {}
        self.error: OSError | None = None

    # -- the file-object protocol h5py uses: seek, tell, read, write, truncate, flush
    def seek(self, pos: int, whence: int = 0) -> int:
        base = {0: 0, 1: self._pos, 2: self._size}[whence]
        self._pos = base + pos
        return self._pos

    def tell(self) -> int:
        return self._pos

    def write(self, data: object) -> int:
        mv = memoryview(data).cast("B")  # type: ignore[arg-type]
        n = len(mv)
        done = 0
        if self.error is None:
            try:
                while done < n:  # a write may be partial (a size limit reached part way)
                    done += os.pwrite(self._fd, mv[done:], self._pos + done)
            except OSError as e:
                self.error = e
            self._disk_size = max(self._disk_size, self._pos + done)
        if done < n:
            self._keep(self._pos + done, mv[done:])
        self._pos += n
        self._size = max(self._size, self._pos)
        return n

    def read(self, n: int = -1) -> bytes:
        if n < 0:
            n = max(0, self._size - self._pos)
        n = max(0, min(n, self._size - self._pos))
        out = bytearray(os.pread(self._fd, n, self._pos)) if n else bytearray()
        out.extend(bytes(n - len(out)))  # beyond what reached the disk
        if self._pages:
            first, last = self._pos // self.PAGE, (self._pos + n - 1) // self.PAGE
            for k in range(first, last + 1):
                page = self._pages.get(k)
                if page is None:
                    continue
                lo, hi = max(self._pos, k * self.PAGE), min(self._pos + n, (k + 1) * self.PAGE)
                out[lo - self._pos : hi - self._pos] = page[lo - k * self.PAGE : hi - k * self.PAGE]
        self._pos += n
        return bytes(out)

    def truncate(self, size: int | None = None) -> int:
        size = self._pos if size is None else size
        if self.error is None:
            try:
                os.ftruncate(self._fd, size)
                self._disk_size = size
            except OSError as e:
                self.error = e
        self._size = size
        return size

    def flush(self) -> None:
        pass

    def _keep(self, pos: int, mv: memoryview) -> None:
        """Bytes from ``pos`` kept in memory pages (after a failed write)."""
        # What is on disk below a page's start must be read into it first, so that a page
        # holds the file's current bytes wherever it was not written since the failure.
        i = 0
        while i < len(mv):
            k, off = divmod(pos + i, self.PAGE)
            page = self._pages.get(k)
            if page is None:
                start = k * self.PAGE
                base = os.pread(self._fd, self.PAGE, start) if start < self._disk_size else b""
                page = bytearray(base) + bytearray(self.PAGE - len(base))
                self._pages[k] = page
            m = min(len(mv) - i, self.PAGE - off)
            page[off : off + m] = mv[i : i + m]
            i += m

    def close(self) -> None:
        """Close the file; raise the recorded write error, if any."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        self._pages.clear()
        if self.error is not None:
            raise self.error


def check_writable(path: Path, option: str = "--output") -> None:
    """Refuse (exit 2) an output path whose folder does not exist or cannot be written, or
    that the file system cannot hold (a name too long: ENAMETOOLONG, the temporary name that
    the atomic write uses included), before any work is done."""
    path = Path(path)
    try:
        _check_writable(path, option)
    except OSError as e:
        raise UserError(f"{option}: {path}: {e.strerror or _one_line(e)}") from None
    check_name_length(path, option)


def check_name_length(path: Path, option: str = "--output") -> None:
    """Refuse a name whose temporary name (``.NAME.tmp-PID``) the folder's file system cannot
    hold: a legal name of 249 bytes would otherwise fail only after the work, at the write."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    try:
        limit = os.pathconf(parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    need = tmp_name_length(path)
    if limit > 0 and need > limit:
        raise UserError(
            f"{option}: {path}: the name is too long: its temporary file "
            f"{_tmp_prefix(path)}PID would need {need} bytes, over the {limit} this file system "
            f"allows (shorten the name to at most {limit - need + len(os.fsencode(path.name))} "
            "bytes)"
        )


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
