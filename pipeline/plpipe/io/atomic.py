"""Atomic file output: write beside the target, then rename into place.

A failed or killed run therefore leaves the previous output exactly as it
was, and a reader never sees a half-written file.

Temporary files are named ``.plpipe-<target name>.<random>.tmp``: a prefix and
suffix of plpipe's own (``TEMP_PATTERN``), so that the clean-up after a
killed run can never take a user's file for one of them.

Replacing a large file frees its blocks inside the rename (about 0.4 ms per
MB on ext4: 40 ms for a 100 MB table), so the old file is given a second
name of the same pattern first and let go in a background thread after the
rename; :func:`discard` removes a large file the same way (renamed, then
let go in a thread). :func:`discards_done` waits for those threads.

Whatever the operating system refuses on the way (a full disk, a file-size
limit, a read-only filesystem, a path that is not a folder) is raised as
:class:`~plpipe.errors.OutputError` naming the target and the refusal.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from plpipe.errors import OutputError
from plpipe.io.overlap import Background

FILE_MODE = 0o666  # before the umask, as open() would create it
TEMP_PREFIX = ".plpipe-"
TEMP_SUFFIX = ".tmp"
TEMP_PATTERN = f"{TEMP_PREFIX}*{TEMP_SUFFIX}"  # glob of plpipe's own temporaries
DISCARD_BEHIND_BYTES = 4 << 20  # [B] an old file at least this large is removed after the rename, in a thread
_discards: list[Background] = []  # removals of replaced files under way, awaited by discards_done()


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
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``target``; rename it onto ``target`` on success.

    The temporary file is fsync'ed before the rename and removed if the body
    raises, so ``target`` is either the old file or the complete new one.

    Raises
    ------
    OutputError
        The folder cannot be created, or writing, flushing or renaming the
        file is refused (an OSError of the body included).
    """
    target = Path(target)
    make_folder(target.parent)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{target.name}.", suffix=TEMP_SUFFIX, dir=target.parent)
    except OSError as error:
        raise output_error(error, target) from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        os.chmod(tmp, FILE_MODE & ~_umask())  # mkstemp makes 0600; outputs are as readable as any new file
        yield tmp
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
    """Remove ``old`` (the replaced file's second name) in a thread; the interpreter waits for it at exit."""
    _discards.append(Background(_unlink_quietly, old, finish_at_exit=True))


def discard(path: Path) -> None:
    """Remove ``path`` (if present) now; a large regular file is renamed to a temporary's name and removed in a thread."""
    path = Path(path)
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        return
    if not _freed_behind(info):
        path.unlink(missing_ok=True)
        return
    old = _temporary_name(path)
    os.rename(path, old)  # gone under its own name at once; its blocks are freed by the thread
    _discard_behind(old)


def discards_done() -> None:
    """Wait until every replaced file handed to a thread is removed."""
    while _discards:
        _discards.pop().result()


def atomic_write_bytes(target: str | Path, data: bytes) -> None:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(target: str | Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``target`` atomically."""
    atomic_write_bytes(target, text.encode("utf-8"))
