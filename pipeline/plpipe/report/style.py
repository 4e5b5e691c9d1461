"""Colours and names of the plotted series (the paper's Fig. 9-10 colours)."""

from __future__ import annotations

from collections.abc import Sequence

MLE = "mle"  # name of the fused estimate in every table and DataFrame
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


def display_name(system: str) -> str:
    """Name of a system as the paper prints it: ``pl1`` -> ``PL1``, ``mle`` -> ``MLE``.

    ``mle`` and names of up to three letters followed by digits are
    upper-cased; other names get a capital first letter (``manipulator`` ->
    ``Manipulator``).
    """
    letters = system.rstrip("0123456789")
    if system == MLE or (letters != system and letters.isalpha() and len(letters) <= 3):
        return system.upper()
    return system[:1].upper() + system[1:]
