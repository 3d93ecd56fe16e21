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

A set of files replaced as a whole
----------------------------------
`replacing_files` replaces a `FileSet` (a report: REPORT.md, metrics.json, the figures; a
reproduction's recordings and evaluation.json) so that after a kill at any point (SIGKILL, the
OOM killer, a power cut) the folder holds the complete old set or the complete new one:

1. The command writes the new set into a hidden staging folder inside the output folder
   (``.repro-replacing.XXXXXXXX``: same file system, so every move is a rename). The old set
   stays in place and readable all along; a failure or Ctrl-C removes the staging folder.
   Each staging folder holds a journal (``.replace.json``, written atomically, folder synced);
   with two folders (recordings and report) the first one's journal decides for both and the
   other's points to it.
2. The commit, once the new sets are complete: every staged file is synced, then that one
   journal is rewritten with every folder's files to move in and old files to delete. Before
   this write nothing was renamed; after it the new sets are what the folders will hold.
3. The swap, folder by folder (the journal's own folder last): one ``os.replace`` per new file
   (over its old version; `FileSet.last`, e.g. metrics.json and REPORT.md, last), the old files
   without a new counterpart deleted, the folder synced, the staging folder removed (journal
   first).

Each folder is locked (`folder_lock`, an ``flock`` on the folder) for the whole command, so a
staging folder found while holding the lock was left by a dead process. The next command on
the folder (`recover_replacements`, run first by `repro report` and `repro reproduce`, and by
`replacing_files`) repairs what a kill left, one ``note:`` line on stderr each: a replacement
killed before its commit has its staging folders removed (the old sets are whole), one killed
after it has its swap finished in every folder (each step can be done again), and an old set
that earlier versions moved aside (``.repro-replaced.*``) is put back unless the folder holds a
complete set (`FileSet.last`). Renaming the folder itself would be atomic even for readers, but
the folder is the user's (it can hold other files, the recordings folder, or be the current
directory): the only window in which a reader sees a mixture is the few renames of step 3
(milliseconds), and a kill there is finished by the next command.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import fcntl
import json
import os
import resource
import shutil
import signal
import stat
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path

__all__ = [
    "FileSet",
    "OutputInUseError",
    "atomic_output",
    "check_folder_writable",
    "check_output",
    "commit",
    "create_locked",
    "describe_error",
    "exclusive_lock",
    "failed_write",
    "folder_lock",
    "init_worker",
    "recover_replacements",
    "remove_stale_temporaries",
    "replacing_files",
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


def _lock_fd(fd: int, path: Path) -> None:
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
            _lock_fd(fd, p)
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
        _lock_fd(fd, p)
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
        _lock_fd(fd, tmp)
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


# ----------------------------------------------------------------------------------------------
# Replacing a set of files of a folder (a report, a reproduction's recordings)

STAGING_PREFIX = ".repro-replacing."
"""Prefix of the hidden folder, inside the output folder, that receives a replacement's new set."""
LEGACY_PREFIX = ".repro-replaced."
"""Prefix of the hidden folder where repro 0.x moved the old set aside during a replacement."""
_JOURNAL = ".replace.json"
_FORMAT = "repro-replace"


@dataclasses.dataclass(frozen=True)
class FileSet:
    """The files of one folder that a command replaces as a whole (see `replacing_files`)."""

    folder: Path
    belongs: Callable[[str], bool]
    """Whether a file name of `folder` is one of the set's (the old set the new one replaces)."""
    what: str = "files"
    """How messages name the set: "report", "recordings"."""
    last: tuple[str, ...] = ()
    """The names the command writes last: a set holding them is complete. The swap moves them
    last."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "folder", Path(self.folder))


def _note(message: str) -> None:
    print(f"note: {message}", file=sys.stderr, flush=True)


def _fsync(path: Path, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | (os.O_DIRECTORY if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


_held_locks: dict[tuple[int, int], int] = {}
"""The folders this process holds a `folder_lock` on, and how many blocks hold each."""


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike[str]) -> Iterator[None]:
    """Holds an exclusive lock on the existing folder ``folder`` for the block (an
    ``fcntl.flock`` on the folder itself: nothing is created). Raises `OutputInUseError` at once
    when another process holds it; a folder this process holds already is not locked again."""
    p = Path(folder)
    fd = os.open(p, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        st = os.fstat(fd)
        key = (st.st_dev, st.st_ino)
        if key not in _held_locks:
            _lock_fd(fd, p)
        _held_locks[key] = _held_locks.get(key, 0) + 1
        try:
            yield
        finally:
            _held_locks[key] -= 1
            if not _held_locks[key]:
                del _held_locks[key]
    finally:
        os.close(fd)  # releases the lock when this descriptor took it


def _write_journal(staging: Path, doc: dict) -> None:
    """Writes a replacement's journal into its staging folder, durably (file, then folder)."""
    with atomic_output(staging / _JOURNAL, force=True) as tmp:
        tmp.write_text(json.dumps(doc))
    _fsync(staging, directory=True)


def _read_journal(staging: Path) -> dict:
    try:
        doc = json.loads((staging / _JOURNAL).read_text())
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _remove_staging(staging: Path) -> None:
    """Deletes a staging folder, its journal first: a journal left beside some of the staged
    files would tell the next run to swap an incomplete set in."""
    with contextlib.suppress(FileNotFoundError):
        (staging / _JOURNAL).unlink()
        _fsync(staging, directory=True)
    shutil.rmtree(staging, ignore_errors=True)


def _is_staging(path: Path) -> bool:
    return path.name.startswith(STAGING_PREFIX) and path.is_dir() and not path.is_symlink()


def _plain_names(names: object) -> bool:
    return isinstance(names, list) and all(
        isinstance(n, str) and n and n[0] != "." and Path(n).name == n for n in names
    )


def _parts(doc: dict, holder: Path) -> list[dict] | None:
    """The parts of a holder's journal ``doc`` (found in ``holder``), each a staging folder
    directly inside its output folder with plain file names to move and remove; None when the
    journal is not one (a damaged or foreign file is never obeyed)."""
    parts = doc.get("parts")
    if not isinstance(parts, list) or not parts:
        return None
    for part in parts:
        if not isinstance(part, dict):
            return None
        folder, staging = part.get("folder"), part.get("staging")
        if not (isinstance(folder, str) and isinstance(staging, str)):
            return None
        s = Path(staging)
        if s.parent != Path(folder) or not s.name.startswith(STAGING_PREFIX):
            return None
        if not (_plain_names(part.get("move", [])) and _plain_names(part.get("remove", []))):
            return None
    return parts if same_file(parts[0]["staging"], holder) else None


def _swap_part(part: dict) -> None:
    """One folder's swap, as the committed journal says: each staged file renamed into the
    folder (replacing its old version), the old files the new set has no counterpart of
    deleted, the folder synced, the staging folder removed. Safe to run again after a kill at
    any point of it: a file already moved is no longer staged, one already deleted is skipped,
    a staging folder already removed was swapped in whole."""
    folder, staging = Path(part["folder"]), Path(part["staging"])
    if not staging.is_dir():
        return
    for name in part.get("move", []):
        if os.path.lexists(staging / name):
            os.replace(staging / name, folder / name)
    for name in part.get("remove", []):
        with contextlib.suppress(FileNotFoundError):
            (folder / name).unlink()
    _fsync(folder, directory=True)
    _remove_staging(staging)


def _finish(parts: list[dict]) -> None:
    """Swaps every part of a committed replacement in, under every folder's lock: the holder's
    (the first, whose staging folder holds the journal) last, so that the journal outlives
    every other part's swap."""
    with contextlib.ExitStack() as stack:
        for part in parts:
            if os.path.isdir(part["folder"]):
                stack.enter_context(folder_lock(part["folder"]))
        for part in [*parts[1:], parts[0]]:
            _swap_part(part)


def _abandon(parts: list[dict]) -> None:
    """Removes every staging folder of a replacement that was never committed (the holder's
    last); a folder that another live command holds is left to that command's recovery."""
    for part in [*parts[1:], parts[0]]:
        staging = Path(part["staging"])
        with contextlib.suppress(OutputInUseError, FileNotFoundError, NotADirectoryError):
            with folder_lock(part["folder"]):
                if _is_staging(staging):
                    _remove_staging(staging)


class _Staging:
    """One folder's replacement under way: the hidden folder the command writes the new set
    into, and its journal. The first staging folder of a replacement (the holder) holds the
    journal that decides for all of them; the others' journals point to it."""

    def __init__(self, fs: FileSet, holder: _Staging | None) -> None:
        self.set = fs
        self.path = Path(os.path.abspath(tempfile.mkdtemp(dir=fs.folder, prefix=STAGING_PREFIX)))
        self.part = {"folder": str(self.path.parent), "staging": str(self.path), "what": fs.what}
        doc: dict = {"format": _FORMAT, "what": fs.what}
        if holder is None:
            doc.update(state="staging", parts=[self.part])
        else:
            doc["holder"] = str(holder.path)
        _write_journal(self.path, doc)

    def plan(self) -> dict:
        """Syncs every staged file to disk and returns this folder's part of the journal: the
        staged files to move (`FileSet.last` last), the old files to delete."""
        folder, last = self.set.folder, self.set.last
        staged = [n for n in os.listdir(self.path) if n[0] != "." and (self.path / n).is_file()]
        for name in staged:
            _fsync(self.path / name)
            if (folder / name).is_dir():
                raise _oserror(errno.EISDIR, folder / name, "is a folder, expected a file")
        move = sorted(staged, key=lambda n: (last.index(n) if n in last else -1, n))
        remove = sorted(
            n
            for n in os.listdir(folder)
            if n not in move and n[0] != "." and self.set.belongs(n) and (folder / n).is_file()
        )
        return {**self.part, "move": move, "remove": remove}

    def undo(self) -> None:
        _remove_staging(self.path)


def _start(sets: Sequence[FileSet]) -> list[_Staging]:
    """A staging folder for each set, the holder's journal listing them all (so that a
    recovery removes them all)."""
    stagings: list[_Staging] = []
    try:
        for fs in sets:
            stagings.append(_Staging(fs, stagings[0] if stagings else None))
        if len(stagings) > 1:
            doc = {"format": _FORMAT, "state": "staging", "parts": [s.part for s in stagings]}
            _write_journal(stagings[0].path, doc)
    except BaseException:
        for s in reversed(stagings):
            s.undo()
        raise
    return stagings


def _commit(stagings: Sequence[_Staging]) -> None:
    """Swaps every staged set in. The one commit point is the holder's journal, rewritten with
    every folder's files to move and delete (a failure before it removes every staging folder:
    nothing was renamed); then each folder's swap (a failure there tries once more and leaves
    the journal for the next command)."""
    try:
        parts = [s.plan() for s in stagings]
        _write_journal(stagings[0].path, {"format": _FORMAT, "state": "swap", "parts": parts})
    except BaseException:
        for s in reversed(stagings):
            s.undo()
        raise
    try:
        _finish(parts)
    except BaseException:
        with contextlib.suppress(Exception):
            _finish(parts)
        raise


def _merged(sets: Sequence[FileSet]) -> list[FileSet]:
    """The sets of existing folders, merged by folder (two sets of one folder are one
    replacement, one lock). A path that is not a folder is left to the command's checks."""
    merged: dict[tuple[int, int], FileSet] = {}
    for fs in sets:
        try:
            st = os.stat(fs.folder)
        except (FileNotFoundError, NotADirectoryError):
            continue
        if not stat.S_ISDIR(st.st_mode):
            continue
        key = (st.st_dev, st.st_ino)
        if key in merged:
            first = merged[key]
            fs = FileSet(
                first.folder,
                _either(first.belongs, fs.belongs),
                f"{first.what} and {fs.what}",
                first.last + fs.last,
            )
        merged[key] = fs
    return list(merged.values())


def _either(a: Callable[[str], bool], b: Callable[[str], bool]) -> Callable[[str], bool]:
    return lambda name: a(name) or b(name)


def _recover(fs: FileSet, note: Callable[[str], None]) -> None:
    """Finishes or undoes what killed replacements left in ``fs.folder`` (call with its lock
    held), one line to ``note`` each: a staging folder whose replacement was committed (its
    holder's journal says so) has every folder of that replacement swapped in; any other is
    removed, with the other staging folders of its replacement. Then an old set that an older
    version moved aside is put back unless the folder holds a complete set."""
    folder = fs.folder
    for entry in sorted(folder.iterdir()):
        if not _is_staging(entry):  # not one, or removed meanwhile with its replacement
            continue
        doc = _read_journal(entry)
        holder = Path(str(doc["holder"])) if isinstance(doc.get("holder"), str) else entry
        hdoc = doc if holder == entry else (_read_journal(holder) if _is_staging(holder) else {})
        parts = _parts(hdoc, holder)
        if parts is not None:
            whats = " and ".join(str(p.get("what")) for p in parts)
            where = " and ".join(p["folder"] for p in parts)
        else:
            whats, where = str(doc.get("what") or fs.what), str(folder)
        if parts is not None and hdoc.get("state") == "swap":
            _finish(parts)
            note(f"finished replacing the {whats} in {where}, left half done by an interrupted run")
            continue
        if parts is not None:
            _abandon(parts)
        _remove_staging(entry)
        note(
            f"removed an unfinished replacement of the {whats} in {where}, left by an "
            "interrupted run (nothing else was changed)"
        )
    stashes = [e for e in folder.iterdir() if e.name.startswith(LEGACY_PREFIX) and e.is_dir()]
    if stashes:
        _recover_stashes(fs, stashes, note)


def _recover_stashes(fs: FileSet, stashes: list[Path], note: Callable[[str], None]) -> None:
    """The old sets (``LEGACY_PREFIX`` folders) that replacements of older versions, killed,
    left moved aside. A folder holding a complete set (`FileSet.last`) keeps it; otherwise its
    files of the set (a killed run's) make way for the newest complete stash, or the oldest
    (what the folder held before the first killed run)."""

    def complete(d: Path) -> bool:
        return bool(fs.last) and all((d / n).is_file() for n in fs.last)

    stashes.sort(key=lambda d: d.stat().st_mtime_ns)
    if complete(fs.folder):
        note(f"removed the previous {fs.what} that an interrupted --force run left in {stashes[0]}")
    else:
        keep = ([d for d in stashes if complete(d)] or stashes[:1])[-1]
        for f in fs.folder.iterdir():
            if f.is_file() and fs.belongs(f.name):
                f.unlink()
        for f in keep.iterdir():
            os.replace(f, fs.folder / f.name)
        _fsync(fs.folder, directory=True)
        note(f"restored the previous {fs.what} in {fs.folder} from an interrupted --force run")
    for d in stashes:
        shutil.rmtree(d)


def recover_replacements(*sets: FileSet, note: Callable[[str], None] | None = None) -> None:
    """Finishes or undoes, each under its folder's lock, what a killed replacement of one of
    ``sets`` left (`replacing_files` does it too); one line to ``note`` (default: stderr) for
    each. Folders that do not exist are skipped. Raises `OutputInUseError` when a live command
    holds a folder."""
    for fs in _merged(sets):
        with folder_lock(fs.folder):
            _recover(fs, note or _note)


@contextlib.contextmanager
def replacing_files(
    *sets: FileSet, stage: bool = True, note: Callable[[str], None] | None = None
) -> Iterator[list[Path]]:
    """For a command that replaces whole sets of files (see the module docstring).

    Locks each folder (created if missing) for the block, after `recover_replacements`, and
    yields, for each set, the folder the block writes the new set into: a new hidden staging
    folder inside it. When the block succeeds the new sets are swapped in (one commit for
    all of them); when it fails or is interrupted the staging folders are removed and every folder
    is as it was. ``stage=False`` (a command without --force, which found nothing to replace):
    the block writes into the folders themselves, locked.
    """
    note = note or _note
    with contextlib.ExitStack() as stack:
        for fs in sets:
            if not fs.folder.exists():
                fs.folder.mkdir(parents=True)
                stack.callback(_rmdir_if_empty, fs.folder)
        merged = _merged(sets)
        for fs in merged:
            stack.enter_context(folder_lock(fs.folder))
            _recover(fs, note)
        folders = [fs.folder for fs in sets]
        if not stage:
            yield folders
            return
        stagings = _start(merged)
        try:
            yield [next(s.path for s in stagings if same_file(s.set.folder, f)) for f in folders]
        except BaseException:
            for s in reversed(stagings):
                s.undo()
            raise
        _commit(stagings)


def _rmdir_if_empty(folder: Path) -> None:
    with contextlib.suppress(OSError):
        folder.rmdir()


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
