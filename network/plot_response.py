"""Figures of network responses in the style of the paper's Fig. 3.

The one module of :mod:`network` that draws. Curvature kappa_i [1/m] of every actuator
over time [s] on top; actuator pressures and the input pulse [kPa] below.
"""

from __future__ import annotations

import numpy as np

from .response import Response

#: Networks of more actuators are drawn in a colour ramp (first dark, last yellow)
#: without a per-actuator legend, which would cover the curves.
LEGEND_MAX_ACTUATORS = 10
#: The ramp: viridis from 0 to this fraction (its last yellow is too pale on white).
RAMP_TOP = 0.85


def _pyplot():
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover
        raise ImportError("plotting needs matplotlib: pip install matplotlib") from exc
    return plt


def ramp_colours(n: int) -> np.ndarray:
    """RGBA colours of n curves along the ramp, shape (n, 4): first dark, last yellow."""
    return _pyplot().cm.viridis(np.linspace(0.0, RAMP_TOP, n))


def _actuator_styles(names):
    """Per-actuator plot keywords, and whether each gets a legend entry."""
    n = len(names)
    if n <= LEGEND_MAX_ACTUATORS:
        return [{"label": str(name)} for name in names], True
    return [{"color": c, "lw": 1.0} for c in ramp_colours(n)], False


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
    names = list(response.actuator_names or range(response.K.shape[1]))
    styles, named = _actuator_styles(names)
    for j, style in enumerate(styles):
        ax.plot(response.t_s, response.kappa_per_m[:, j], **style)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("curvature $\\kappa$ [1/m]")
    if named:
        ax.legend(frameon=False)
    else:
        ax.text(0.99, 0.97, f"{len(names)} actuators: dark (first) to yellow (last)",
                transform=ax.transAxes, ha="right", va="top", fontsize=8)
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
    styles, _ = _actuator_styles(list(response.actuator_names or range(response.P.shape[1])))
    for j, style in enumerate(styles):
        ax.plot(response.t_s, response.p_Pa[:, j] / 1e3, **style)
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
