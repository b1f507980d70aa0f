"""Axis angles of an elliptical beam: epsilon is an axis (period 180 deg), not a direction.

The major axis at epsilon and at epsilon + 180 deg is the same axis, so means and
intervals of epsilon draws are taken on one continuous branch: :func:`axis_mean_deg` by
the doubled-angle method, :func:`axis_centred` moving each angle by multiples of 180 deg
to within 90 deg of a centre. Pure numpy; the report, the products and the models use
these, and nothing else unwraps epsilon.
"""

from __future__ import annotations

import math

import numpy as np


def axis_mean_deg(eps_deg) -> float:
    """Circular mean of axis angles (period 180 deg), by the doubled-angle method.

    Parameters
    ----------
    eps_deg : array_like
        Angles in degrees (any range).

    Returns
    -------
    float
        ``1/2 atan2(<sin 2 eps>, <cos 2 eps>)`` in degrees, in (-90, 90]; NaN for
        no angles.
    """
    two = np.radians(2.0 * np.asarray(eps_deg, dtype=float).ravel())
    if two.size == 0:
        return math.nan
    mean = 0.5 * math.degrees(math.atan2(float(np.mean(np.sin(two))), float(np.mean(np.cos(two)))))
    return 90.0 if mean == -90.0 else mean


def axis_centred(eps_deg, centre_deg: float):
    """Axis angles moved by multiples of 180 deg to within 90 deg of ``centre_deg``.

    Parameters
    ----------
    eps_deg : array_like
        Angles in degrees.
    centre_deg : float
        The centre (e.g. :func:`axis_mean_deg` of the draws, or the MAP's angle).

    Returns
    -------
    numpy.ndarray
        ``eps + 180 k`` with the integer k that brings each angle within 90 deg of
        the centre: the same axes on one continuous branch, so that linear moments
        and intervals mean something. Angles already within 90 deg are returned
        unchanged, bit for bit.
    """
    eps = np.asarray(eps_deg, dtype=float)
    return eps + 180.0 * np.rint((centre_deg - eps) / 180.0)


__all__ = ["axis_centred", "axis_mean_deg"]
