"""Outlines of resolution ellipses for plotting (Eq. 5, Fig. 3 and 6)."""

from __future__ import annotations

import math

import numpy as np
from plpipe.errors import NumericalError

OUTLINE_POINTS = 73  # points per ellipse outline, first == last (closed)
NICE_STEPS = (1.0, 2.0, 5.0)  # display scales are 1, 2 or 5 times a power of ten


def ellipse_outline(
    sxx: np.ndarray, sxy: np.ndarray, syy: np.ndarray, scale: float = 1.0, points: int = OUTLINE_POINTS
) -> tuple[np.ndarray, np.ndarray]:
    """Points of the ellipses ``dx^T Sigma^-1 dx = scale^2`` around the origin.

    Parameters
    ----------
    sxx, sxy, syy : ndarray, shape (m,) or scalar
        Entries of each symmetric positive semi-definite 2x2 Sigma [m^2].
    scale : float
        Magnification of the outline (1 = the resolution ellipse itself) [1].
    points : int
        Points per closed outline.

    Returns
    -------
    dx, dy : ndarray, shape (m, points) (or (points,) for scalar input)
        Outline offsets from the centre [m]. Projected on an axis, the
        outline spans ``+- scale sqrt(Sigma_aa)`` (Fig. 6).
    """
    sigma = np.stack([np.stack([sxx, sxy], -1), np.stack([sxy, syy], -1)], -2).astype(float)  # (..., 2, 2)
    eigenvalues, eigenvectors = np.linalg.eigh(sigma)
    if np.any(eigenvalues < -1e-12 * np.abs(eigenvalues).max(initial=0.0)):
        raise NumericalError("resolution covariance is not positive semi-definite")
    angle = np.linspace(0.0, 2.0 * np.pi, points)
    circle = np.stack([np.cos(angle), np.sin(angle)])  # (2, points) unit circle
    semi_axes = np.sqrt(np.clip(eigenvalues, 0.0, None))  # (..., 2) sqrt of eigenvalues
    # dx = scale V diag(sqrt(lambda)) [cos; sin]
    outline = scale * eigenvectors @ (semi_axes[..., :, None] * circle)
    return outline[..., 0, :], outline[..., 1, :]


def largest_semi_axis(sxx: np.ndarray, sxy: np.ndarray, syy: np.ndarray) -> float:
    """Largest semi-axis over all ellipses: sqrt of the largest eigenvalue of Sigma [m]."""
    # lambda_max = (sxx + syy)/2 + sqrt(((sxx - syy)/2)^2 + sxy^2)
    half_trace = 0.5 * (np.asarray(sxx) + np.asarray(syy))
    radius = np.hypot(0.5 * (np.asarray(sxx) - np.asarray(syy)), sxy)
    return float(np.sqrt(np.nanmax(half_trace + radius)))


def display_scale(semi_axis: float, span: float, fraction: float = 0.1) -> float:
    """Magnification, 1, 2 or 5 times a power of ten, that makes an ellipse visible.

    The largest such scale with ``scale * semi_axis <= fraction * span``.

    Parameters
    ----------
    semi_axis : float
        Largest semi-axis to show [m], > 0.
    span : float
        Extent of the plotted data on the tighter axis [m], > 0.
    fraction : float
        Share of ``span`` the magnified semi-axis may take [1].

    Returns
    -------
    float
        The scale [1].
    """
    if not (semi_axis > 0 and span > 0 and math.isfinite(semi_axis) and math.isfinite(span)):
        raise NumericalError(f"cannot scale an ellipse of semi-axis {semi_axis} to a span of {span}")
    wanted = fraction * span / semi_axis
    decade = 10.0 ** math.floor(math.log10(wanted))
    return max(step * decade for step in NICE_STEPS if step * decade <= wanted * (1 + 1e-12))
