"""Characteristic numbers of one pressure-volume curve (pure).

The plateau of the p(dv) curve is where the top layer balloons and the actuator stops
getting stiffer. Depending on the thickness the FE curve either has a true limit point
(a first local maximum of p, then a dip) or only flattens into a slowly rising plateau
before the Gent stiffening. `plateau_pressure` covers both: the first local maximum with
a dip of at least ``min_dip`` (1 %) of its pressure after it, if there is one, else the
pressure where the tangent stiffness dp/dv first falls below ``slope_fraction`` of its
initial (small-strain) value. The dip rule keeps out the small steps of p where the skin
snaps locally late on a rising curve (0.04 % at t = 2.571 mm, dV = 27.37, in the
fifteenth session's library), which are not the balloon's limit point. It also passes
over a true limit point whose recorded dip is under 1 % because the curve ends just
after it; the plateau is then read at the slope onset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Default threshold of `plateau_pressure`: 5 % of the small-strain stiffness.
PLATEAU_SLOPE_FRACTION = 0.05
#: Smallest relative drop of p after a local maximum for it to count as the plateau.
PLATEAU_MIN_DIP = 0.01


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


def _dip_after(p: np.ndarray, i: int) -> float:
    """Relative drop of p after the local maximum at ``i``, down to its lowest point
    before p rises above ``p[i]`` again (or the curve ends)."""
    after = p[i + 1:]
    above = np.nonzero(after > p[i])[0]
    low = after[:above[0]] if above.size else after
    return float((p[i] - low.min()) / abs(p[i])) if low.size and p[i] != 0 else 0.0


def plateau_pressure(dv, p, slope_fraction: float = PLATEAU_SLOPE_FRACTION,
                     min_dip: float = PLATEAU_MIN_DIP) -> Plateau:
    """Plateau pressure of a curve p(dv) given by points from the undeformed state.

    Parameters
    ----------
    dv : ndarray, shape (n,)
        Volume change, increasing from 0 [m^3].
    p : ndarray, shape (n,)
        Pressure [Pa].
    slope_fraction : float
        Stiffness threshold relative to the first segment's slope [1].
    min_dip : float
        A local maximum is the plateau only if p falls by at least this fraction of
        it afterwards [1].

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
    inner = [i + 1 for i in np.nonzero((p[1:-1] >= p[:-2]) & (p[1:-1] > p[2:]))[0]]
    limit_points = [i for i in inner if _dip_after(p, i) >= min_dip]
    if limit_points:
        i = limit_points[0]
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
