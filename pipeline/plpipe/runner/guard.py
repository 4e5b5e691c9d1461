"""Where outputs may go: never into raw data, never onto the batch's own files.

Checked before anything is written, so a refused run changes no file:

- an output root (``--processed``, ``--reports``) that is a raw experiment
  folder, lies inside one or contains one is refused (the outputs, and the
  clean-up of plpipe's temporaries, would otherwise touch raw data);
- an output root that exists but is not a folder (``--processed /dev/null``)
  is refused;
- an experiment folder named like a file the batch writes beside the
  experiments' folders (``reports/index.html``, ``processed/batch-summary.json``)
  is refused: its output folder would take that file's place.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from plpipe.errors import OutputError
from plpipe.io.experiment import RunOptions

SUMMARY_NAME = "batch-summary.json"  # in the processed root
INDEX_NAME = "index.html"  # in the reports root
RESERVED_NAMES = frozenset({SUMMARY_NAME, INDEX_NAME})


def overlaps(first: Path, second: Path) -> bool:
    """Whether two folders are the same or one lies inside the other (after resolving symlinks)."""
    a, b = first.resolve(), second.resolve()
    return a == b or a.is_relative_to(b) or b.is_relative_to(a)


def output_roots(options: RunOptions) -> dict[str, Path]:
    """The output roots by the option that sets them."""
    return {"--processed": Path(options.processed_root), "--reports": Path(options.reports_root)}


def refuse_overlaps(raw_folders: Iterable[Path], options: RunOptions) -> None:
    """Refuse output roots that are not folders or overlap any of ``raw_folders``.

    Raises
    ------
    OutputError
        Naming the root, its option and the raw folder.
    """
    raw = list(raw_folders)
    for option, root in output_roots(options).items():
        if root.exists() and not root.is_dir():
            raise OutputError("is not a folder", root, option)
        clash = next((folder for folder in raw if overlaps(root, folder)), None)
        if clash is not None:
            raise OutputError(
                f"overlaps the raw folder {clash} (outputs and raw data must not share a folder; choose a root outside it)",
                root,
                option,
            )


def refuse_reserved_name(folder: Path) -> None:
    """Refuse an experiment folder whose name is that of a file the batch writes.

    Raises
    ------
    OutputError
        Naming the folder.
    """
    if folder.name in RESERVED_NAMES:
        raise OutputError(
            f"the experiment folder's name is reserved for the batch's {', '.join(sorted(RESERVED_NAMES))}; rename the folder",
            folder,
        )
