"""Colours and names of the plotted series (the paper's Fig. 9-10 colours)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

MLE = "mle"  # name of the fused estimate in every table and DataFrame
MLE_LABEL = "MLE"  # how the fused estimate is shown
PAPER_COLOURS = {
    "manipulator": "black",
    "pl1": "tab:red",
    "pl2": "tab:blue",
    MLE: "tab:purple",
}
LASER_COLOUR = "tab:green"  # band of the true range Y_r (Eq. 31)
OTHER_COLOURS = ("tab:orange", "tab:cyan", "tab:brown", "tab:olive", "tab:pink", "tab:gray")


def series_colours(names: Sequence[str]) -> dict[str, str]:
    """Colour of every series: the paper's where it has one, then distinct others in order."""
    spare = iter(OTHER_COLOURS)
    colours = {}
    for name in names:
        colours[name] = PAPER_COLOURS.get(name) or next(spare, "tab:gray")
    return colours


def display_name(system: str, labels: Mapping[str, str] | None = None) -> str:
    """Name of a series as the report and the exported tables show it.

    A system's display ``label`` from experiment.toml when it has one, else
    its name exactly as written there (no capitalisation: ``pl_left`` stays
    ``pl_left``); the fused estimate ``mle`` is ``MLE``.
    """
    if labels and labels.get(system):
        return labels[system]
    return MLE_LABEL if system == MLE else system
