"""One lock per experiment, so two plpipe processes never write the same folder at once.

The lock is an ``flock`` on ``processed/<experiment>/.lock``: the kernel
releases it when the holder exits, even on ``kill -9``, so no stale lock
outlives a killed process (the empty file may stay; it means nothing).
A filesystem that refuses ``flock`` is a LockError, never an unlocked run.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Callable, Iterator
from pathlib import Path

from plpipe.errors import LockError
from plpipe.io.atomic import make_folder, output_error

LOCK_NAME = ".lock"


@contextlib.contextmanager
def experiment_lock(processed: Path, wait: bool = True, on_wait: Callable[[], None] | None = None) -> Iterator[None]:
    """Hold the experiment's lock for the duration of the block.

    Parameters
    ----------
    processed : Path
        ``processed/<experiment>/`` (created if missing).
    wait : bool
        Wait for another holder to finish; otherwise raise LockError at once.
    on_wait : callable, optional
        Called once before waiting, to tell the user.

    Raises
    ------
    OutputError
        The folder or its lock file cannot be created (a read-only or full filesystem, a file in the way).
    """
    make_folder(processed)
    try:
        fd = os.open(processed / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as error:
        raise output_error(error, processed / LOCK_NAME) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if not wait:
                raise LockError("another plpipe process is processing this experiment; skipped", processed) from None
            if on_wait is not None:
                on_wait()
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError as error:  # e.g. ENOLCK: an NFS mount without a lock service, Lustre without -o flock
            raise LockError(f"the filesystem refuses to lock {LOCK_NAME} ({error.strerror}); mount it with file locking (see the README on clusters)", processed) from None
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock
