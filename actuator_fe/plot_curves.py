"""Pressure-volume and curvature-volume plots of inflation curves (like Fig. 2d, e).

Only this module imports matplotlib (lazily).
"""

from __future__ import annotations

import numpy as np

from .atomic import save_figure_atomic

__all__ = ["plot_curves", "save_curves_png"]


def plot_curves(volume_change, pressure, curvature, ax=None, label=None, **style):
    """Draw P(dV) and K(dV) side by side.

    Parameters
    ----------
    volume_change : ndarray, shape (n,)
        Normalised volume change dV = dv / v0 [-].
    pressure : ndarray, shape (n,)
        Normalised pressure P = p / G [-].
    curvature : ndarray, shape (n,)
        Normalised curvature K = kappa / kappa_ref [-].
    ax : sequence of two matplotlib Axes, optional
        Where to draw; a new figure with two panels when None.
    label : str, optional
        Legend label of the curves.
    **style
        Passed to ``Axes.plot``.

    Returns
    -------
    tuple of two Axes
        (pressure panel, curvature panel).
    """
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(1, 2, figsize=(9.0, 3.8), constrained_layout=True)
    ax_p, ax_k = ax
    ax_p.plot(volume_change, pressure, label=label, **style)
    ax_k.plot(volume_change, curvature, label=label, **style)
    ax_p.set_xlabel(r"$\Delta V = \Delta v / v_0$")
    ax_p.set_ylabel(r"$P = p / G$")
    ax_k.set_xlabel(r"$\Delta V = \Delta v / v_0$")
    ax_k.set_ylabel(r"$K = \kappa / \kappa_{ref}$")
    for a in (ax_p, ax_k):
        a.grid(True, alpha=0.3)
        a.set_xlim(left=0.0)
    if label is not None:
        ax_p.legend()
    return ax_p, ax_k


def save_curves_png(path, volume_change, pressure, curvature, title: str = "") -> None:
    """Write the two-panel figure of `plot_curves` to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .constants import G_PA, KAPPA_REF_PER_M, V0_M3

    ax_p, ax_k = plot_curves(np.asarray(volume_change), np.asarray(pressure), np.asarray(curvature),
                             marker=".", markersize=4)
    # the same curves in physical units on the opposite axes
    v0_mm3 = V0_M3 * 1e9
    for a, scale, unit in ((ax_p, G_PA / 1e3, "p [kPa]"), (ax_k, KAPPA_REF_PER_M, r"$\kappa$ [1/m]")):
        top = a.secondary_xaxis("top", functions=(lambda x: x * v0_mm3, lambda x: x / v0_mm3))
        top.set_xlabel(r"$\Delta v$ [mm$^3$]")
        right = a.secondary_yaxis("right", functions=(lambda y, c=scale: y * c, lambda y, c=scale: y / c))
        right.set_ylabel(unit)
    fig = ax_p.figure
    if title:
        fig.suptitle(title)
    save_figure_atomic(fig, path, dpi=120)
    plt.close(fig)
