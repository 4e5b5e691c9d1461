"""Atomic file output: write beside the target, then rename into place.

A failed or killed run therefore leaves the previous output exactly as it
was, and a reader never sees a half-written file.

Temporary files are named ``.plpipe-<target name>.<random>.tmp``: a prefix and
suffix of plpipe's own (``TEMP_PATTERN``), so that the clean-up after a
killed run can never take a user's file for one of them.

Whatever the operating system refuses on the way (a full disk, a file-size
limit, a read-only filesystem, a path that is not a folder) is raised as
:class:`~plpipe.errors.OutputError` naming the target and the refusal.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from plpipe.errors import OutputError

FILE_MODE = 0o666  # before the umask, as open() would create it
TEMP_PREFIX = ".plpipe-"
TEMP_SUFFIX = ".tmp"
TEMP_PATTERN = f"{TEMP_PREFIX}*{TEMP_SUFFIX}"  # glob of plpipe's own temporaries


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
        os.replace(tmp, target)
    except OSError as error:
        raise output_error(error, target) from None
    finally:
        with contextlib.suppress(OSError):  # a filesystem that refused the write may refuse this too
            tmp.unlink(missing_ok=True)


def atomic_write_bytes(target: str | Path, data: bytes) -> None:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(target: str | Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``target`` atomically."""
    atomic_write_bytes(target, text.encode("utf-8"))
