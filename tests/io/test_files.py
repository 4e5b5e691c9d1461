"""Only regular files are read: everything else is refused by stat, before an open could block."""

import os
import socket

import pytest
from plpipe.errors import ConfigError, InputError
from plpipe.io.files import regular_file


def make_socket(path):
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(path))
    return server


@pytest.mark.parametrize(
    ("make", "what"),
    [
        (os.mkfifo, "is a named pipe (FIFO), not a regular file"),
        (os.mkdir, "is a directory, not a regular file"),
        (make_socket, "is a socket, not a regular file"),
    ],
)
def test_special_files_are_named_for_what_they_are(tmp_path, make, what):
    kept = make(tmp_path / "x")
    with pytest.raises(InputError) as caught:
        regular_file(tmp_path / "x", where="laser.file")
    assert (caught.value.file, caught.value.where, caught.value.message) == (str(tmp_path / "x"), "laser.file", what)
    if kept is not None:
        kept.close()


def test_a_device(tmp_path):
    with pytest.raises(ConfigError, match="is a character device, not a regular file"):
        regular_file("/dev/null", ConfigError)


@pytest.mark.parametrize(
    ("name", "what"),
    [
        ("missing.csv", "file not found"),
        ("a\0b.csv", "the file name contains a NUL character"),
        ("n" * 5000, "file name too long for the filesystem"),
        ("file.csv/inner.csv", "file not found (a folder on its path is a file)"),
    ],
)
def test_paths_the_os_refuses(tmp_path, name, what):
    (tmp_path / "file.csv").write_text("t\n0\n")
    with pytest.raises(InputError) as caught:
        regular_file(os.path.join(tmp_path, name))
    assert caught.value.message == what


def test_regular_file_and_link_to_one(tmp_path):
    (tmp_path / "f.csv").write_text("t\n0\n")
    (tmp_path / "link.csv").symlink_to(tmp_path / "f.csv")
    assert regular_file(tmp_path / "f.csv").st_size == 4
    assert regular_file(tmp_path / "link.csv").st_size == 4
