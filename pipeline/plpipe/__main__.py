"""``python -m plpipe`` runs the command line."""

from plpipe.cli import entry

entry()
