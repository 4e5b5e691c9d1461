"""Number formats shared by the HTML report and the exported tables.

Table III prints millimetres with two decimals, Table II prints millimetres
in scientific notation with three significant digits (``6.01 x 10^-3``), as
the paper does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

MM_PER_M = 1e3  # [mm/m]
MISSING = "n/a"  # shown for a value that is NaN or absent


@dataclass(frozen=True)
class Scientific:
    """A number split as ``mantissa x 10^exponent`` for typesetting.

    Attributes
    ----------
    mantissa : str
        Mantissa with a fixed number of decimals (``"6.01"``, ``"-1.50"``).
    exponent : int
        Power of ten.
    """

    mantissa: str
    exponent: int


def is_missing(value: object) -> bool:
    """True for None and for a float NaN."""
    return value is None or (isinstance(value, float) and math.isnan(value))


def format_fixed(value: float | None, decimals: int) -> str:
    """Fixed-point text with ``decimals`` digits after the point, ``n/a`` if missing."""
    if is_missing(value):
        return MISSING
    text = f"{value:.{decimals}f}"
    # "-0.00" reads as a sign error: print zero without sign
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def scientific_parts(value: float, decimals: int) -> Scientific:
    """Split ``value`` into mantissa and exponent, mantissa rounded to ``decimals``.

    ``decimals=2`` gives three significant digits. Zero gives exponent 0.
    """
    mantissa, exponent = f"{value:.{decimals}e}".split("e")
    return Scientific(mantissa=mantissa, exponent=int(exponent))


def format_scientific(value: float | None, decimals: int) -> str:
    """Plain-text scientific notation (``6.01e-03``), ``n/a`` if missing."""
    if is_missing(value):
        return MISSING
    return f"{value:.{decimals}e}"

