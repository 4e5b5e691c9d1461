"""The experiment lock on a filesystem that refuses flock: an error naming the folder, never an unlocked run."""

import errno
import fcntl

import pytest
from plpipe.errors import LockError
from plpipe.runner import lock


@pytest.mark.parametrize("code", [errno.ENOLCK, errno.EOPNOTSUPP])
def test_a_refused_flock_is_a_lock_error(tmp_path, monkeypatch, code):
    def refuse(fd, operation):
        raise OSError(code, "refused by the filesystem")

    monkeypatch.setattr(fcntl, "flock", refuse)
    entered = []
    with pytest.raises(LockError, match=r"refuses to lock \.lock \(refused by the filesystem\)") as caught:
        with lock.experiment_lock(tmp_path / "exp"):
            entered.append(True)
    assert entered == [] and caught.value.file == str(tmp_path / "exp")


def test_a_free_lock_is_taken_without_waiting(tmp_path):
    waited = []
    with lock.experiment_lock(tmp_path / "exp", on_wait=lambda: waited.append(True)):
        assert (tmp_path / "exp" / lock.LOCK_NAME).is_file()
    assert waited == []
