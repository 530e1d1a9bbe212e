"""Figures of the design stage (the one module of `design` that draws).

Every function takes ``ax=None`` (or a figure-level path for the multi-panel ones) and
returns the axes; ``save_*`` helpers write PNG files. matplotlib is imported lazily with
the Agg backend when no display is set.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from actuator_fe.atomic import save_figure_atomic
from actuator_fe.constants import G_PA
from network.fluid import T_MAX_S
from network.plot_response import LEGEND_MAX_ACTUATORS, RAMP_TOP, ramp_colours

#: Convergence plots of more design variables put them all in two panels (means, standard
#: deviations) instead of one panel each.
PANELS_MAX_VARIABLES = 16


def _plt():
    import os

    import matplotlib
    if "MPLBACKEND" not in os.environ:
        matplotlib.use("Agg")  # files only; never needs a display
    import matplotlib.pyplot as plt
    return plt


def value_text(label: str, value: float) -> str:
    """A design variable's value as a reader wants it: the pulse in kPa and s (the
    optimiser's P = p/G and T = t/t_max otherwise), the others as they are."""
    if label.startswith("P_input"):
        return f"{value * G_PA / 1e3:.4g} kPa"
    if label.startswith("T_input"):
        return f"{value * T_MAX_S:.4g} s"
    return f"{value:.4g}"


def plot_response(T, K, K_target, T_target, *, ax=None, title="", dashed=None, pulse=None):
    """K_i(T) with the target points, like the paper's Fig. 5c/g.

    Parameters
    ----------
    T : ndarray, shape (n_T,)
        Normalised time [1].
    K : ndarray, shape (n_T, n_act)
        Normalised curvature [1].
    K_target, T_target : ndarray, shape (n_act,)
    dashed : ndarray, shape (n_T, n_act), optional
        A second response drawn dashed in the same colours (the physical check).
    pulse : (float, float), optional
        (T_input, p_input_kPa): the input pulse, shaded.
    """
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    if pulse is not None:
        ax.axvspan(0.0, pulse[0], color="0.92", zorder=0,
                   label=f"input: {pulse[1]:.3g} kPa for {pulse[0] * T_MAX_S:.3g} s")
    colors = ramp_colours(K.shape[1])
    for i in range(K.shape[1]):
        ax.plot(T, K[:, i], color=colors[i], lw=1.8, label=f"actuator {i + 1}")
        if dashed is not None:
            ax.plot(T, dashed[:, i], color=colors[i], lw=1.2, ls="--")
        ax.plot(T_target[i], K_target[i], "o", ms=8, mfc="white", mec=colors[i], mew=2)
    ax.plot([], [], "o", ms=7, mfc="white", mec="0.3", mew=2, label="target (T*, K*)")
    ax.set_xlim(0, 1)
    ax.set_xlabel("T = t / t_max")
    ax.set_ylabel("K = kappa / kappa_ref")
    sec = ax.secondary_xaxis("top", functions=(lambda x: x * T_MAX_S, lambda x: x / T_MAX_S))
    sec.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    if K.shape[1] <= LEGEND_MAX_ACTUATORS:  # beside the axes: inside, it hid late targets
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    else:  # forty entries hide the curves: the colour scale names the actuators instead
        handles, names = ax.get_legend_handles_labels()
        keep = [i for i, n in enumerate(names) if not n.startswith("actuator ")]
        ax.legend([handles[i] for i in keep], [names[i] for i in keep], fontsize=8, loc="best")
        mappable = plt.cm.ScalarMappable(cmap=plt.cm.viridis,
                                         norm=plt.Normalize(1, 1 + (K.shape[1] - 1) / RAMP_TOP))
        bar = plt.colorbar(mappable, ax=ax, pad=0.12, boundaries=np.arange(0.5, K.shape[1] + 1))
        bar.set_ticks(np.unique(np.linspace(1, K.shape[1], 8).round()))
        bar.set_label("actuator")
    if title:
        ax.set_title(title, fontsize=10)
    return ax


def save_response(path, design_panels):
    """One panel per response: list of dicts with T, K, K_target, T_target, title, dashed."""
    plt = _plt()
    n = len(design_panels)
    fig, axes = plt.subplots(1, n, figsize=(8.2 * n, 4.4), squeeze=False)
    for ax, panel in zip(axes[0], design_panels):
        plot_response(ax=ax, **panel)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=130)
    plt.close(fig)
    return Path(path)


def save_convergence(path, history, labels, values_of=None, design_x=None, title=None):
    """Best and median Z per generation, and every parameter's mean +- std (Fig. 5b, S15).

    Parameters
    ----------
    history : dict
        ``best_Z``, ``median_Z``, ``best_so_far`` (n_gen,), ``mean``, ``std``
        (n_gen, n_var) in the unit cube.
    labels : list of str, length n_var
    values_of : callable, optional
        Unit coordinates (n, n_var) -> physical values (n, n_var), for the titles.
    design_x : ndarray, shape (n_var,), optional
        The design (unit cube); its physical values go into the titles. Restarts
        (``history['run']``) are marked by dotted vertical lines.
    title : str, optional
        First line of the top panel's title (e.g. which run of a sweep this is).
    """
    plt = _plt()
    best = np.asarray(history["best_Z"], float)
    med = np.asarray(history["median_Z"], float)
    so_far = np.asarray(history["best_so_far"], float)
    mean = np.asarray(history["mean"], float)
    std = np.asarray(history["std"], float)
    g = np.arange(1, best.size + 1)
    n_var = mean.shape[1]
    compact = n_var > PANELS_MAX_VARIABLES
    cols = 2 if compact else min(4, n_var)
    rows = 2 if compact else 1 + int(np.ceil(n_var / cols))
    fig = plt.figure(figsize=(6.8, 5.6) if compact else (3.4 * cols, 2.6 * rows))
    ax = fig.add_subplot(rows, 1, 1)
    ax.semilogy(g, best, ".", ms=3, color="C0", label="best of generation")
    ax.semilogy(g, med, "-", lw=1, color="C1", label="median of generation")
    ax.semilogy(g, so_far, "-", lw=1.5, color="k", label="best so far")
    ax.set_xlabel("generation")
    ax.set_ylabel("Z")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    _plain_log_ticks(ax, np.concatenate([best, med, so_far]))
    point = mean[-1] if design_x is None else np.asarray(design_x, float)
    final = values_of(point[None])[0] if values_of is not None else None
    run = np.asarray(history.get("run", np.zeros(g.size, int)))
    starts = g[1:][np.diff(run) != 0] if run.size == g.size else []
    for s0 in starts:
        ax.axvline(s0, color="0.5", ls=":", lw=1)
    restarts = "dotted: CMA-ES restarts" if len(starts) else ""
    notes = restarts if compact else "; ".join(
        x for x in (restarts, "below: each variable's mean +- std in the unit cube, titled with the "
                              "design's value") if x)
    ax.set_title("\n".join(x for x in (title, notes) if x), fontsize=9)
    if compact:  # one panel per variable would be a poster: every variable in two panels
        a_mean, a_std = fig.add_subplot(2, 2, 3), fig.add_subplot(2, 2, 4)
        for j, colour in enumerate(ramp_colours(n_var)):
            a_mean.plot(g, mean[:, j], color=colour, lw=0.8)
            a_std.semilogy(g, std[:, j], color=colour, lw=0.8)
        _plain_log_ticks(a_std, std)
        a_mean.set_ylim(-0.05, 1.05)
        a_mean.set_ylabel("mean (unit cube)")
        a_std.set_ylabel("standard deviation")
        a_mean.set_title(f"{n_var} variables: {labels[0]} (dark) ... {labels[-1]} (yellow)", fontsize=8)
        a_std.set_title("values: design.json", fontsize=8)
        for a in (a_mean, a_std):
            a.set_xlabel("generation", fontsize=8)
            a.tick_params(labelsize=7)
            a.grid(alpha=0.3, which="both")
            for s0 in starts:
                a.axvline(s0, color="0.5", ls=":", lw=0.8)
    for j in range(0 if compact else n_var):
        a = fig.add_subplot(rows, cols, cols + j + 1)
        a.plot(g, mean[:, j], color="C2", lw=1.2)
        a.fill_between(g, mean[:, j] - std[:, j], mean[:, j] + std[:, j], color="C2", alpha=0.25)
        a.set_ylim(-0.05, 1.05)
        for s0 in starts:
            a.axvline(s0, color="0.5", ls=":", lw=0.8)
        a.set_title(labels[j] + (f" -> {value_text(labels[j], final[j])}" if final is not None else ""),
                    fontsize=9)
        a.set_xlabel("generation", fontsize=8)
        if j % cols == 0:
            a.set_ylabel("unit cube", fontsize=8)
        a.tick_params(labelsize=7)
        a.grid(alpha=0.3)
    from matplotlib.ticker import MaxNLocator

    for a in fig.axes:  # generations are whole numbers, also on short runs
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=120)
    plt.close(fig)
    return Path(path)


def _plain_log_ticks(ax, values):
    """Plain numbers (1, 2, 5, not 2 x 10^0) on a log axis; the minor ticks labelled too
    when the data span less than two decades, so a narrow band of Z still reads."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    v = np.asarray(values, float)
    v = v[np.isfinite(v) & (v > 0)]
    plain = FuncFormatter(lambda x, _: f"{x:g}")
    ax.yaxis.set_major_formatter(plain)
    if v.size and np.log10(v.max() / v.min()) < 2:
        ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 3.0, 5.0)))
        ax.yaxis.set_minor_formatter(plain)
    else:
        ax.yaxis.set_minor_formatter(NullFormatter())


def plot_pareto(Z1, Z2, alpha, pareto_mask, compromise, *, ax=None):
    """(Z1, Z2) of each alpha's optimum, the Pareto set joined (the paper's Fig. 6c)."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 4.5))
    Z1, Z2, alpha = (np.asarray(a, float) for a in (Z1, Z2, alpha))
    sc = ax.scatter(Z1, Z2, c=alpha, cmap="coolwarm", s=50, edgecolor="k", zorder=3)
    m = np.asarray(pareto_mask, bool)
    order = np.argsort(Z1[m])
    ax.plot(Z1[m][order], Z2[m][order], "k-", lw=1, zorder=2, label="Pareto set")
    ax.plot(Z1[compromise], Z2[compromise], "*", ms=18, mfc="gold", mec="k", zorder=4,
            label=f"compromise (alpha = {alpha[compromise]:g})")
    plt.colorbar(sc, ax=ax, label="alpha")
    ax.set_xlabel("Z1 (target 1)")
    ax.set_ylabel("Z2 (target 2)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def _save_single(path, plot, figsize, *args, **kw):
    """Draw ``plot(*args, ax=ax, **kw)`` on a new figure and write it to ``path``."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=figsize)
    plot(*args, ax=ax, **kw)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=130)
    plt.close(fig)
    return Path(path)


def save_pareto(path, *args, **kw):
    return _save_single(path, plot_pareto, (5.8, 4.6), *args, **kw)


def plot_sensitivity(p_kPa, t_s, Z, *, design_point=None, ax=None, title="", over_limit=None,
                     reynolds_limit=None):
    """Z over input pressure and duration (the paper's Fig. S17a).

    Parameters
    ----------
    p_kPa : ndarray, shape (n_p,)
    t_s : ndarray, shape (n_t,)
    Z : ndarray, shape (n_p, n_t)
        NaN where the simulation left the library's range (drawn hatched grey).
    design_point : (float, float), optional
        (p_input_kPa, t_input_s) of the design.
    over_limit : ndarray of bool, shape (n_p, n_t), optional
        Points whose peak Reynolds number exceeds the design's ``reynolds_limit`` (hatched).
    """
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.6))
    ax.set_facecolor("0.85")
    Zm = np.ma.masked_invalid(np.asarray(Z, float))
    mesh = ax.pcolormesh(t_s, p_kPa, Zm, shading="nearest", cmap="viridis")
    if np.isfinite(Zm).sum() > 4:
        ax.contour(t_s, p_kPa, Zm, levels=10, colors="w", linewidths=0.5)
    plt.colorbar(mesh, ax=ax, label="Z")
    notes = ["grey: left the library's range"]
    if over_limit is not None and np.any(over_limit):
        ax.contourf(t_s, p_kPa, np.asarray(over_limit, float), levels=[0.5, 1.5], colors="none",
                    hatches=["////"])
        notes.append(f"hatched: peak Re > {reynolds_limit:g}")
    t_lo, t_hi, p_lo, p_hi = float(np.min(t_s)), float(np.max(t_s)), float(np.min(p_kPa)), float(np.max(p_kPa))
    if design_point is not None:
        ax.plot(design_point[1], design_point[0], "*", ms=16, mfc="red", mec="k", label="design")
        ax.legend(fontsize=8, loc="upper right")
        # the design stays in view when the grid does not reach it
        t_lo, t_hi = min(t_lo, design_point[1]), max(t_hi, design_point[1])
        p_lo, p_hi = min(p_lo, design_point[0]), max(p_hi, design_point[0])
    ax.set_xlabel("t_input [s]")
    ax.set_ylabel("p_input [kPa]")
    ax.set_xlim(t_lo, t_hi)
    ax.set_ylim(p_lo, p_hi)
    ax.set_title((f"{title}\n" if title else "") + "; ".join(notes), fontsize=8)
    return ax


def save_sensitivity(path, *args, **kw):
    return _save_single(path, plot_sensitivity, (6.2, 4.8), *args, **kw)
