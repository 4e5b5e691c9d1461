"""Atomic file output: write beside the target, then rename into place.

A failed or killed run therefore leaves the previous output exactly as it
was, and a reader never sees a half-written file.

Temporary files are named ``.plpipe-<target name>.<random>.tmp``: a prefix and
suffix of plpipe's own (``TEMP_PATTERN``), so that the clean-up after a
killed run can never take a user's file for one of them.

Replacing a large file frees its blocks inside the rename (about 0.4 ms per
MB on ext4: 40 ms for a 100 MB table), so the old file is given a second
name of the same pattern first and let go in a background thread after the
rename.

:func:`discard` renames a large file to a temporary's name and sets it
aside: when the run writes that output again (a later stage after an
earlier one replaced its outputs), :func:`atomic_path` with ``overwrite``
writes the new content over the old file's blocks instead of allocating new
ones, which halves what a durable write costs the filesystem (96 MB
written and fdatasync'ed: 95 ms instead of 140 ms, and 40 ms more to free
the old blocks). Only a file nobody else holds is overwritten: a single
name, and no descriptor or mapping open in any process (Linux grants a
write lease only then). Any other is let go in a thread, as is what is set
aside and not written again; :func:`discards_done` waits for those threads.

Whatever the operating system refuses on the way (a full disk, a file-size
limit, a read-only filesystem, a path that is not a folder) is raised as
:class:`~plpipe.errors.OutputError` naming the target and the refusal.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import secrets
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from plpipe.errors import OutputError
from plpipe.io.overlap import Background

FILE_MODE = 0o666  # before the umask, as open() would create it
TEMP_PREFIX = ".plpipe-"
TEMP_SUFFIX = ".tmp"
TEMP_PATTERN = f"{TEMP_PREFIX}*{TEMP_SUFFIX}"  # glob of plpipe's own temporaries
DISCARD_BEHIND_BYTES = 4 << 20  # [B] an old file at least this large is removed after the rename, in a thread
_discards: list[Background] = []  # removals of replaced files under way, awaited by discards_done()
_set_aside: dict[Path, Path] = {}  # discarded output -> its temporary name, until written over or let go by discards_done()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def refusal(error: OSError) -> str:
    """What the operating system refused, in its own words ("No space left on device")."""
    return error.strerror or str(error)


def output_error(error: OSError, target: str | Path) -> OutputError:
    """An OutputError naming ``target`` for an OSError raised while writing it."""
    return OutputError(f"cannot write: {refusal(error)}", target)


def make_folder(folder: str | Path) -> Path:
    """Create ``folder`` and its parents if missing (an OS refusal raised as OutputError)."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"cannot create folder: {refusal(error)}", folder) from None
    return folder


@contextlib.contextmanager
def atomic_path(target: str | Path, overwrite: bool = False, durable: bool = True) -> Iterator[Path]:
    """Yield a temporary path next to ``target``; rename it onto ``target`` on success.

    The temporary file is fsync'ed before the rename and removed if the body
    raises, so ``target`` is either the old file or the complete new one.
    With ``overwrite``, the temporary may be an earlier version of
    ``target`` that :func:`discard` set aside: the body writes it from its
    start without truncating it first and truncates it where it stopped.
    ``durable=False`` leaves out the fsync, for files whose loss in a crash
    costs only work (a stage record: a missing or unreadable one reruns its
    stage); the rename still never shows a partly written file to a reader.

    Raises
    ------
    OutputError
        The folder cannot be created, or writing, flushing or renaming the
        file is refused (an OSError of the body included).
    """
    target = Path(target)
    make_folder(target.parent)
    tmp = _written_over(target) if overwrite else None
    if tmp is None:
        try:
            fd, tmp_name = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{target.name}.", suffix=TEMP_SUFFIX, dir=target.parent)
        except OSError as error:
            raise output_error(error, target) from None
        os.close(fd)
        tmp = Path(tmp_name)
    try:
        os.chmod(tmp, FILE_MODE & ~_umask())  # mkstemp makes 0600; outputs are as readable as any new file
        yield tmp
        if durable:
            with open(tmp, "rb+") as handle:
                os.fsync(handle.fileno())
        old = _second_name(target)
        os.replace(tmp, target)
        if old is not None:
            _discard_behind(old)
    except OSError as error:
        raise output_error(error, target) from None
    finally:
        with contextlib.suppress(OSError):  # a filesystem that refused the write may refuse this too
            tmp.unlink(missing_ok=True)


def _temporary_name(target: Path) -> Path:
    """A fresh name of the temporaries' pattern beside ``target``."""
    return target.with_name(f"{TEMP_PREFIX}{target.name}.{secrets.token_hex(6)}{TEMP_SUFFIX}")


def _freed_behind(info: os.stat_result) -> bool:
    """Whether a file with this ``lstat`` is worth freeing in a thread: a regular file of DISCARD_BEHIND_BYTES or more."""
    return stat.S_ISREG(info.st_mode) and info.st_size >= DISCARD_BEHIND_BYTES


def _second_name(target: Path) -> Path | None:
    """A temporary-pattern hard link to ``target`` when it is a large regular file (None otherwise or if refused)."""
    try:
        info = os.lstat(target)
    except OSError:
        return None
    if not _freed_behind(info):
        return None
    old = _temporary_name(target)
    try:
        os.link(target, old, follow_symlinks=False)
    except OSError:  # no hard links on this filesystem, or the name taken: the rename frees the file itself
        return None
    return old


def _unlink_quietly(path: Path) -> None:
    with contextlib.suppress(OSError):  # left over, it is a temporary the next clean-up removes
        path.unlink()


def _discard_behind(old: Path) -> None:
    """Remove ``old`` (a replaced or discarded file's temporary name) in a thread; :func:`discards_done` waits for it."""
    _discards.append(Background(_unlink_quietly, old, finish_at_exit=True))


def discard(paths: Iterable[str | Path]) -> None:
    """Remove every one of ``paths`` that is present now; a large regular file is renamed to a temporary's name and set aside.

    A file set aside is written over by the next :func:`atomic_path` of it
    with ``overwrite``, or let go in a thread by :func:`discards_done`.
    """
    for path in map(Path, paths):
        try:
            info = os.lstat(path)
        except FileNotFoundError:
            continue
        if not _freed_behind(info):
            path.unlink(missing_ok=True)
            continue
        old = _temporary_name(path)
        os.rename(path, old)  # gone under its own name at once
        _set_aside[path.absolute()] = old


def _written_over(target: Path) -> Path | None:
    """The set-aside earlier version of ``target`` if nobody else holds it (then it becomes the temporary), else None."""
    old = _set_aside.pop(target.absolute(), None)
    if old is None or _unshared(old):
        return old
    _discard_behind(old)
    return None


def _unshared(path: Path) -> bool:
    """Whether ``path`` has a single name and no descriptor or mapping open anywhere (a write lease is granted only then)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return False
    try:
        if os.fstat(fd).st_nlink != 1:  # another name sees the same blocks
            return False
        fcntl.fcntl(fd, fcntl.F_SETLEASE, fcntl.F_WRLCK)  # refused while any other process (or this one) has it open
        fcntl.fcntl(fd, fcntl.F_SETLEASE, fcntl.F_UNLCK)
        return True
    except (OSError, AttributeError):  # held elsewhere, not ours, no leases on this filesystem, or no F_SETLEASE here
        return False
    finally:
        os.close(fd)


def discards_done() -> None:
    """Let go of what was set aside and not written over, then wait until every file handed to a thread is removed."""
    while _set_aside:
        _discard_behind(_set_aside.popitem()[1])
    while _discards:
        _discards.pop().result()


def atomic_write_bytes(target: str | Path, data: bytes, durable: bool = True) -> None:
    """Write ``data`` to ``target`` atomically (``durable``: see :func:`atomic_path`)."""
    with atomic_path(target, durable=durable) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(target: str | Path, text: str, durable: bool = True) -> None:
    """Write UTF-8 ``text`` to ``target`` atomically (``durable``: see :func:`atomic_path`)."""
    atomic_write_bytes(target, text.encode("utf-8"), durable)
