"""Actuator laws for tests and benchmarks, written through the real library writer.

Not physics: analytic stand-ins until the FE library exists, so that the network code is
exercised through ``actuator_fe.library.write_library`` / ``read_library`` and the
library's interpolation exactly as with the real file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from actuator_fe.constants import G_PA, KAPPA_REF_PER_M, THICKNESS_MAX_M, THICKNESS_MIN_M, V0_M3


def _raw(thickness_m, dV, P, K):
    from actuator_fe.library import RawCurve
    return RawCurve(thickness_m=float(thickness_m), volume_change_m3=dV * V0_M3,
                    pressure_Pa=P * G_PA, curvature_per_m=K * KAPPA_REF_PER_M,
                    converged=np.ones(dV.size, bool), stop_reason="analytic (test)",
                    meta={"synthetic": True})


def linear_curves(dV_end: float = 3.0, n_points: int = 61, slope: float = 1.0):
    """P = slope * dV and K = dV / dV_end at the two ends of the thickness range."""
    dV = np.linspace(0.0, dV_end, n_points)
    return [_raw(t, dV, slope * dV, dV / dV_end) for t in (THICKNESS_MIN_M, THICKNESS_MAX_M)]


def stiff_plateau_curves(thicknesses_m=None, n_points: int = 240):
    """Plateau-shaped p-V laws that stay in range up to P ~ 6 (60 kPa is P = 3.09).

    P rises to a plateau near dV ~ 0.15 (higher for thicker actuators) and stiffens
    quadratically after it; K grows smoothly to 2.
    """
    if thicknesses_m is None:
        thicknesses_m = np.linspace(THICKNESS_MIN_M, THICKNESS_MAX_M, 6)
    out = []
    for t in np.atleast_1d(np.asarray(thicknesses_m, float)):
        s = (t - THICKNESS_MIN_M) / (THICKNESS_MAX_M - THICKNESS_MIN_M)
        plateau = 1.0 + 1.0 * s
        dV_end = 3.0 + 1.0 * s
        dV = np.linspace(0.0, dV_end, n_points)
        P = (plateau * (1 - np.exp(-dV / 0.04)) * (1 + 0.25 * np.exp(-dV / 0.3))
             + 0.4 * dV ** 2)
        K = 2.0 * (dV / dV_end) ** 1.2
        out.append(_raw(t, dV, P, K))
    return out


def write_test_library(path, curves, n_grid: int = 601) -> Path:
    """Write ``curves`` (RawCurve list) as a library file; returns its path."""
    from actuator_fe.library import write_library
    return write_library(path, curves, provenance={"source": "synthetic (network tests)"},
                         n_grid=n_grid)
