"""Writing output files without ever losing one: refusal checks, atomic replace, exclusive locks.

Every command that writes a file goes through this module:

* `check_output` refuses, before any work starts, an output that exists (unless ``force``), that
  is one of the command's own inputs (even with ``force``), that is a directory or a device, or
  whose folder cannot be written (a path under a regular file, a read-only folder, a name too
  long): the command fails in a second instead of after minutes of learning.
* `atomic_output` hands the writer a temporary file beside the target (same folder, so the
  final `os.replace` is atomic) and renames it into place only when the writer finished without
  an exception; otherwise the temporary file is removed and the old file, if any, is untouched.
  Without ``force`` the final step is a hard link, which cannot replace a file that appeared in
  the meantime.
* `exclusive_lock` takes an ``fcntl.flock`` lock on the target's inode, and `atomic_output`
  also locks its temporary file, whose inode becomes the target's: a second process writing the
  same output fails at once with `OutputInUseError`, before and after the rename.

Temporary files are named ``.NAME.XXXXXXXX.tmp`` + the target's suffix (so that writers which
pick a format from the extension still work). A process killed with SIGKILL can leave one
behind; `remove_stale_temporaries` deletes those of one target while its lock is held.

A set of files replaced as a whole (a report, a reproduction) has a module of its own,
`repro.core.replacing`.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import resource
import signal
import stat
import sys
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

__all__ = [
    "OutputInUseError",
    "atomic_output",
    "check_folder_writable",
    "check_output",
    "commit",
    "create_locked",
    "describe_error",
    "exclusive_lock",
    "failed_write",
    "init_worker",
    "lock_fd",
    "remove_stale_temporaries",
    "same_file",
    "stop_workers",
    "temporary_beside",
    "write_text",
]


class OutputInUseError(ValueError):
    """The output is locked by another process (a ValueError: the CLI prints one line)."""


def _oserror(code: int, path: str | os.PathLike[str], detail: str | None = None) -> OSError:
    return OSError(code, detail or os.strerror(code), str(path))


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """True when both paths name the same existing file (hard links and symlinks included)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _existing_ancestor(folder: Path) -> Path:
    p = folder.absolute()
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def check_folder_writable(folder: str | os.PathLike[str]) -> Path:
    """Checks that files can be created in ``folder`` (created later if missing).

    Raises the OSError that creating a file there would raise: NotADirectoryError when a
    component is a regular file, PermissionError for a read-only folder, ENAMETOOLONG.
    Nothing is left behind.
    """
    p = Path(folder)
    for part in p.absolute().parts:
        if len(os.fsencode(part)) > 255:
            raise _oserror(errno.ENAMETOOLONG, p)
    base = _existing_ancestor(p)
    if not base.is_dir():
        raise _oserror(errno.ENOTDIR, base)
    if base == p.absolute() or base == p:
        # the folder itself exists: try to create (and remove) a file in it
        try:
            fd, probe = tempfile.mkstemp(dir=p, prefix=".repro-write-test.")
        except OSError as err:
            raise _oserror(err.errno or errno.EACCES, p, err.strerror) from None
        os.close(fd)
        os.unlink(probe)
    elif not os.access(base, os.W_OK | os.X_OK):
        raise _oserror(errno.EACCES, base)
    return p


def check_output(
    path: str | os.PathLike[str],
    *,
    force: bool = False,
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Path:
    """The checks every writing command makes before it starts (see the module docstring).

    Raises FileExistsError (exists, no ``force``), ValueError (one of ``inputs``, or not a
    regular file), IsADirectoryError, or an OSError from `check_folder_writable`.
    """
    p = Path(path)
    if len(os.fsencode(p.name)) > 255:
        raise _oserror(errno.ENAMETOOLONG, p)
    for item in inputs:
        if same_file(p, item):
            raise ValueError(f"{p} is also an input of this command; write to another file")
    if p.is_dir():
        raise _oserror(errno.EISDIR, p, "is a directory, expected a file")
    if p.is_symlink() and not p.exists():
        raise ValueError(f"{p} is a dangling symbolic link; remove it or write elsewhere")
    if p.exists():
        if not stat.S_ISREG(p.stat().st_mode):
            raise ValueError(f"{p} exists and is not a regular file; refusing to replace it")
        if not force:
            raise FileExistsError(f"{p} exists; pass --force to overwrite it")
    check_folder_writable(p.parent)
    return p


def lock_fd(fd: int, path: Path) -> None:
    """Locks the open file ``fd`` (``path``, for the message) exclusively, or raises
    `OutputInUseError` at once when another process holds it."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise OutputInUseError(
            f"{path} is in use by another repro process; wait for it to finish"
        ) from None


@contextlib.contextmanager
def exclusive_lock(path: str | os.PathLike[str]) -> Iterator[None]:
    """Holds an exclusive lock on the existing file ``path`` (nothing to lock if it is missing).

    Raises `OutputInUseError` at once when another process holds it.
    """
    p = Path(path)
    fd = -1
    for _ in range(10):
        try:
            fd = os.open(p, os.O_RDONLY | os.O_CLOEXEC)
        except FileNotFoundError:
            fd = -1
            break
        try:
            lock_fd(fd, p)
            # the lock is on the inode we opened: make sure it is still the file at `path`
            if os.fstat(fd).st_ino == os.stat(p).st_ino:
                break
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)
        fd = -1
    try:
        yield
    finally:
        if fd >= 0:
            os.close(fd)


def _temporary_prefix(p: Path) -> str:
    return f".{p.name}."


def remove_stale_temporaries(path: str | os.PathLike[str]) -> list[Path]:
    """Removes temporary files of ``path`` left by killed processes (call with its lock held).

    A temporary file that another process still holds locked is kept.
    """
    p = Path(path)
    removed: list[Path] = []
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        return removed
    prefix = _temporary_prefix(p)
    for item in folder.iterdir():
        name = item.name
        if not (name.startswith(prefix) and ".tmp" in name[len(prefix) :]):
            continue
        try:
            fd = os.open(item, os.O_RDONLY | os.O_CLOEXEC)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        try:
            item.unlink()
            removed.append(item)
        except OSError:
            pass
        finally:
            os.close(fd)
    return removed


def _default_mode(existing: Path) -> int:
    try:
        return stat.S_IMODE(existing.stat().st_mode)
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


@contextlib.contextmanager
def create_locked(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Creates the new, empty file ``path`` and holds its lock for the block.

    For writers whose output is its own crash-safe journal (a new `repro run` recording).
    Raises FileExistsError, or `OutputInUseError` when the existing file is locked.
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
    except FileExistsError:
        with exclusive_lock(p):
            pass
        raise FileExistsError(f"{p} exists; pass --force to overwrite it") from None
    try:
        lock_fd(fd, p)
        yield p
    finally:
        os.close(fd)


@contextlib.contextmanager
def temporary_beside(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A new, locked, empty temporary file in the folder of ``path``, removed when the block
    ends unless `commit` moved it into place (its lock is held until then either way)."""
    p = Path(path)
    mode = _default_mode(p)
    fd, name = tempfile.mkstemp(dir=p.parent, prefix=_temporary_prefix(p), suffix=".tmp" + p.suffix)
    tmp = Path(name)
    try:
        lock_fd(fd, tmp)
        os.fchmod(fd, mode)
        yield tmp
    finally:
        try:
            if os.stat(tmp).st_ino == os.fstat(fd).st_ino:
                tmp.unlink()
        except OSError:
            pass
        os.close(fd)


def commit(tmp: Path, path: str | os.PathLike[str], *, force: bool, fsync: bool = True) -> None:
    """Moves the finished temporary file ``tmp`` to ``path`` (see `atomic_output`)."""
    p = Path(path)
    if fsync:
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
    if force:
        os.replace(tmp, p)
        return
    try:
        os.link(tmp, p)
    except FileExistsError:
        raise FileExistsError(f"{p} exists; pass --force to overwrite it") from None
    except OSError:  # no hard links on this file system
        if p.exists():
            raise FileExistsError(f"{p} exists; pass --force to overwrite it") from None
        os.replace(tmp, p)
    else:
        tmp.unlink()


@contextlib.contextmanager
def atomic_output(
    path: str | os.PathLike[str],
    *,
    force: bool = False,
    inputs: Iterable[str | os.PathLike[str]] = (),
    fsync: bool = True,
) -> Iterator[Path]:
    """Yields a temporary path beside ``path``; moves it into place when the block succeeds.

    The block writes the temporary file (it exists, empty, when the block starts). On success
    it is flushed to disk and renamed to ``path`` (with ``force``: replacing an existing file
    atomically; without: refusing one that appeared meanwhile). On any exception, including
    KeyboardInterrupt, the temporary file is removed and ``path`` is left as it was. The
    target and the temporary file are locked (`exclusive_lock`) for the whole block.
    """
    p = check_output(path, force=force, inputs=inputs)
    p.parent.mkdir(parents=True, exist_ok=True)
    with exclusive_lock(p):
        remove_stale_temporaries(p)
        with temporary_beside(p) as tmp:
            yield tmp
            commit(tmp, p, force=force, fsync=fsync)


def write_text(
    path: str | os.PathLike[str],
    text: str,
    *,
    force: bool = True,
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Path:
    """Writes ``text`` to ``path`` atomically (`atomic_output`)."""
    with atomic_output(path, force=force, inputs=inputs) as tmp:
        tmp.write_text(text)
    return Path(path)


def stop_workers(pool: object) -> None:
    """Terminates the worker processes of a `concurrent.futures.ProcessPoolExecutor` at once
    (Ctrl-C: waiting for their running jobs could take minutes)."""
    processes = getattr(pool, "_processes", None) or {}
    for proc in list(processes.values()):
        with contextlib.suppress(Exception):
            if proc.is_alive():
                proc.terminate()


def init_worker(parent_pid: int) -> None:
    """Initializer of every worker process of repro's local pools (`parent_pid`: the pool's
    process). Ctrl-C is ignored: the parent handles it and stops the workers. SIGTERM, how the
    parent stops them, gets its default action back: a forked worker would otherwise inherit
    the command's own SIGTERM handler (`repro.cli.group`) and go on running. On Linux the worker
    also dies with its parent: a forked worker holds copies of the pool's pipe ends, so it
    would never read an end of file from them and would wait forever after the parent was
    killed (SIGKILL)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform == "linux":
        import ctypes

        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)
    if os.getppid() != parent_pid:  # the parent died before the line above: go now
        os._exit(1)


LOW_SPACE = 16 << 20
"""Free bytes under which a folder's file system counts as full (`failed_write`)."""


def failed_write(path: str | os.PathLike[str], detail: object) -> OSError:
    """The OSError of a write to ``path`` that a library reported only in words (``detail``):
    Rerun's file writer stops with "File-writer thread shut down prematurely" whatever the
    cause. ENOSPC when the file system of ``path`` has under `LOW_SPACE` bytes free, else
    EFBIG when a file size limit (``ulimit -f``) is set, else EIO with the library's words:
    the likely causes, in that order."""
    p = Path(path)
    try:
        fs = os.statvfs(p.parent if str(p.parent) else ".")
        free = fs.f_bavail * fs.f_frsize
    except OSError:
        free = LOW_SPACE
    if free < LOW_SPACE:
        return _oserror(errno.ENOSPC, p)
    if resource.getrlimit(resource.RLIMIT_FSIZE)[0] != resource.RLIM_INFINITY:
        return _oserror(errno.EFBIG, p)
    text = " ".join(str(detail).split()) or "the write failed"
    return _oserror(errno.EIO, p, text)


def describe_error(exc: BaseException) -> str:
    """One line saying what failed and where (an OSError's file name and reason)."""
    if isinstance(exc, MemoryError):
        return "out of memory" + (f" ({exc})" if str(exc) else "")
    if isinstance(exc, OSError) and exc.strerror:
        what = exc.strerror
        if exc.errno == errno.EFBIG:
            what += " (the file size limit, ulimit -f, was reached)"
        elif exc.errno == errno.ENOSPC:
            what += " (the disk is full)"
        where = "" if exc.filename is None else str(exc.filename)
        if exc.filename2 is not None:
            where = f"{where} -> {exc.filename2}"
        return f"{where}: {what}" if where else what
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
