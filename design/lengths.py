"""Tube lengths from the designed resistances (SPEC.md section 6).

The paper's design variable is the tube resistance xi, constant in time. A real tube of
radius R and length L has, with the minor losses, the flow-dependent equivalent length
L_eq = L + D sum(K) / f_D, so xi = C R^4 / L_eq(q). The length reported for a designed xi
is the one that gives exactly that xi at the tube's peak flow in the optimal response:
L = C R^4 / xi - (minor-loss length at that flow). It can come out negative when the
minor losses alone exceed the requested resistance; `design.evaluate` penalises that.

The physics (C, the minor-loss terms) lives in `network.tube_laws`; this module only
chooses the flow at which to invert.
"""

from __future__ import annotations

import numpy as np

from network.fluid import flow_scale_m3_s
from network.tube_laws import (PHYSICAL_LAWS, effective_conductance, length_for_xi, losses_for_law,
                                 tube_coefficients)

__all__ = ["flow_scale_m3_s", "length_from_xi", "mean_flow_m3_s", "peak_flow_m3_s", "xi_at_flow"]


def peak_flow_m3_s(Q) -> np.ndarray:
    """Largest |q| of each tube over a response.

    Parameters
    ----------
    Q : ndarray, shape (n_sys, n_T, n_tube)
        Normalised tube flows (q t_max / v0) [1].

    Returns
    -------
    ndarray, shape (n_sys, n_tube)
        Peak dimensional flow [m^3/s].
    """
    Q = np.asarray(Q, float)
    return np.where(np.isfinite(Q), np.abs(Q), 0.0).max(axis=1) * flow_scale_m3_s()


def length_from_xi(xi, radius_m, peak_flow, *, law: str = "minor-loss") -> np.ndarray:
    """Tube length giving resistance xi at the peak flow.

    Parameters
    ----------
    xi : ndarray, shape (..., n_tube)
        Designed normalised resistances [1].
    radius_m : ndarray, broadcastable to xi
        Tube radii [m].
    peak_flow : ndarray, broadcastable to xi
        Flow at which xi must hold [m^3/s].
    law : {'minor-loss', 'minor-loss-printed', 'poiseuille'}
        'poiseuille' ignores the minor losses (L = C R^4 / xi).

    Returns
    -------
    ndarray, shape of xi
        Length L [m]; <= 0 where the minor losses alone exceed the resistance.
    """
    if law not in PHYSICAL_LAWS:
        raise ValueError(f"law must be one of {PHYSICAL_LAWS}, got {law!r}")
    return length_for_xi(xi, radius_m, peak_flow, losses=losses_for_law(law))


def xi_at_flow(length_m, radius_m, flow_m3_s, *, law: str = "minor-loss") -> np.ndarray:
    """Resistance xi of real tubes at a given flow (the inverse of `length_from_xi`).

    Parameters
    ----------
    length_m, radius_m, flow_m3_s : ndarray, broadcast together
        Tube length L [m], radius R [m], flow q [m^3/s].
    law : {'minor-loss', 'minor-loss-printed', 'poiseuille'}

    Returns
    -------
    ndarray
        xi = C R^4 / L_eq(q) [1].
    """
    xi0, beta = tube_coefficients(law, length_m=length_m, radius_m=radius_m)
    return effective_conductance(np.abs(np.asarray(flow_m3_s, float)) / flow_scale_m3_s(), xi0, beta)


def mean_flow_m3_s(Q, fraction: float = 0.01) -> np.ndarray:
    """Mean |q| of each tube over the times it carries flow (|q| > fraction * peak).

    An alternative flow for the length recovery (reported next to SPEC.md's peak-flow
    rule): the peak of the tube from the source is the surge at the pulse's start, which
    the tube sees only for an instant.

    Parameters
    ----------
    Q : ndarray, shape (n_sys, n_T, n_tube)
        Normalised tube flows on a uniform time grid [1].
    fraction : float
        Share of the peak below which a time does not count.

    Returns
    -------
    ndarray, shape (n_sys, n_tube)
        Mean dimensional flow [m^3/s] (0 for a tube that never carries flow).
    """
    A = np.where(np.isfinite(np.asarray(Q, float)), np.abs(np.asarray(Q, float)), 0.0)
    peak = A.max(axis=1, keepdims=True)
    on = (A > fraction * peak) & (peak > 0)
    n = on.sum(axis=1)
    return np.where(n > 0, (A * on).sum(axis=1) / np.maximum(n, 1), 0.0) * flow_scale_m3_s()
