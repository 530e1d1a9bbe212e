"""Figures of network responses in the style of the paper's Fig. 3.

The one module of :mod:`network` that draws. Curvature kappa_i [1/m] of every actuator
over time [s] on top; actuator pressures and the input pulse [kPa] below.
"""

from __future__ import annotations

import numpy as np

from .response import Response


def _pyplot():
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover
        raise ImportError("plotting needs matplotlib: pip install matplotlib") from exc
    return plt


def plot_curvature(response: Response, ax=None):
    """kappa_i(t) [1/m] of every actuator.

    Parameters
    ----------
    response : Response
    ax : matplotlib Axes, optional
        Drawn into; a new figure when None.

    Returns
    -------
    matplotlib Axes
    """
    if ax is None:
        _, ax = _pyplot().subplots(figsize=(6, 3))
    for j, name in enumerate(response.actuator_names or range(response.K.shape[1])):
        ax.plot(response.t_s, response.kappa_per_m[:, j], label=str(name))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("curvature $\\kappa$ [1/m]")
    ax.legend(frameon=False)
    return ax


def plot_pressure(response: Response, ax=None):
    """Actuator pressures p_i(t) and the input p_in(t) [kPa].

    Parameters
    ----------
    response : Response
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes
    """
    if ax is None:
        _, ax = _pyplot().subplots(figsize=(6, 3))
    ax.plot(response.t_s, response.p_in_Pa / 1e3, "k--", lw=1.0, label="input")
    for j, name in enumerate(response.actuator_names or range(response.P.shape[1])):
        ax.plot(response.t_s, response.p_Pa[:, j] / 1e3, label=str(name))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("pressure p [kPa]")
    ax.legend(frameon=False)
    return ax


def plot_response(response: Response, axes=None, title: str | None = None):
    """Curvature (top) and pressures (bottom) of a response.

    Parameters
    ----------
    response : Response
    axes : sequence of two matplotlib Axes, optional
        Drawn into; a new two-row figure when None.
    title : str, optional

    Returns
    -------
    ndarray of matplotlib Axes, shape (2,)
    """
    if axes is None:
        _, axes = _pyplot().subplots(2, 1, figsize=(6, 5.5), sharex=True)
    axes = np.asarray(axes).ravel()
    plot_curvature(response, axes[0])
    plot_pressure(response, axes[1])
    axes[0].set_xlabel("")
    if title:
        axes[0].set_title(title)
    axes[0].figure.tight_layout()
    return axes
