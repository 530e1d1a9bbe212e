"""Characteristic numbers of one pressure-volume curve (pure).

The plateau of the p(dv) curve is where the top layer balloons and the actuator stops
getting stiffer. Depending on the thickness the FE curve either has a true limit point
(a first local maximum of p, then a dip) or only flattens into a slowly rising plateau
before the Gent stiffening. `plateau_pressure` covers both: the first local maximum if
there is one, else the pressure where the tangent stiffness dp/dv first falls below
``slope_fraction`` of its initial (small-strain) value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Default threshold of `plateau_pressure`: 5 % of the small-strain stiffness.
PLATEAU_SLOPE_FRACTION = 0.05


@dataclass(frozen=True, kw_only=True)
class Plateau:
    """The plateau of a pressure-volume curve.

    Attributes
    ----------
    pressure_Pa : float
        Plateau pressure [Pa]; NaN if the curve ends before it.
    volume_change_m3 : float
        Volume change where it is reached [m^3]; NaN if not reached.
    kind : str
        ``"local maximum"``, ``"slope below 5 % of initial"`` or ``"not reached"``.
    """

    pressure_Pa: float
    volume_change_m3: float
    kind: str


def plateau_pressure(dv, p, slope_fraction: float = PLATEAU_SLOPE_FRACTION) -> Plateau:
    """Plateau pressure of a curve p(dv) given by points from the undeformed state.

    Parameters
    ----------
    dv : ndarray, shape (n,)
        Volume change, increasing from 0 [m^3].
    p : ndarray, shape (n,)
        Pressure [Pa].
    slope_fraction : float
        Stiffness threshold relative to the first segment's slope [1].

    Returns
    -------
    Plateau
        The slope crossing is located by linear interpolation of the segment slopes
        (assigned to segment midpoints) and the pressure read off p(dv) there.
    """
    dv = np.asarray(dv, dtype=float)
    p = np.asarray(p, dtype=float)
    if dv.size < 3:
        return Plateau(pressure_Pa=float("nan"), volume_change_m3=float("nan"), kind="not reached")
    inner = np.nonzero((p[1:-1] >= p[:-2]) & (p[1:-1] > p[2:]))[0]
    if inner.size:
        i = inner[0] + 1
        return Plateau(pressure_Pa=float(p[i]), volume_change_m3=float(dv[i]), kind="local maximum")
    slope = np.diff(p) / np.diff(dv)
    mid = 0.5 * (dv[1:] + dv[:-1])
    threshold = slope_fraction * slope[0]
    below = np.nonzero(slope < threshold)[0]
    label = f"slope below {100 * slope_fraction:g} % of initial"
    if not below.size:
        return Plateau(pressure_Pa=float("nan"), volume_change_m3=float("nan"), kind="not reached")
    j = below[0]
    if j == 0:
        x = mid[0]
    else:  # slope crosses the threshold between segment midpoints j-1 and j
        w = (slope[j - 1] - threshold) / (slope[j - 1] - slope[j])
        x = mid[j - 1] + w * (mid[j] - mid[j - 1])
    return Plateau(pressure_Pa=float(np.interp(x, dv, p)), volume_change_m3=float(x), kind=label)


def curve_plateau(curve, slope_fraction: float = PLATEAU_SLOPE_FRACTION) -> Plateau:
    """`plateau_pressure` of a `RawCurve`'s converged points."""
    dv, p, _ = curve.valid_points()
    return plateau_pressure(dv, p, slope_fraction)
