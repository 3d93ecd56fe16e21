"""Replacing a set of output files as a whole, so that a kill at any point loses neither set.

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
directory): the only window in which a reader sees a mixture is the renames of step 3, and a
kill there is finished by the next command.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
import os
import shutil
import stat
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from repro.core.safeio import OutputInUseError, atomic_output, lock_fd, same_file

__all__ = ["FileSet", "folder_lock", "recover_replacements", "replacing_files"]


STAGING_PREFIX = ".repro-replacing."
"""Prefix of the hidden folder, inside the output folder, that receives a replacement's new set."""
LEGACY_PREFIX = ".repro-replaced."
"""Prefix of the hidden folder where earlier versions moved the old set aside while replacing."""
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
            lock_fd(fd, p)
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
                raise OSError(errno.EISDIR, "is a folder, expected a file", str(folder / name))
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
