"""The output path rule: outputs mirror an experiment folder's path below the raw root."""

from pathlib import Path

import pytest
from plpipe.errors import ConfigError
from plpipe.io.experiment import output_subpath


@pytest.mark.parametrize(
    ("folder", "root", "expected"),
    [
        ("raw/2026-01/run1", "raw", "2026-01/run1"),
        ("raw/2026-01/run1", None, "run1"),
        ("raw/run1", "raw", "run1"),
        ("raw/a/b/c", "raw/a", "b/c"),
        ("raw/run1", "raw/run1", "run1"),  # the root itself keeps its name
        ("raw/2026-01/../2026-02/run1", "raw", "2026-02/run1"),
    ],
)
def test_output_subpath(tmp_path, monkeypatch, folder, root, expected):
    monkeypatch.chdir(tmp_path)
    assert output_subpath(Path(folder), root) == Path(expected)


def test_a_folder_outside_the_root_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="not inside the raw root") as caught:
        output_subpath(tmp_path / "other" / "run1", tmp_path / "raw")
    assert caught.value.file == str(tmp_path / "other" / "run1") and caught.value.where == "--raw-root"
