"""Figures of an actuator library (the one module of the build that draws).

- `plot_family`: p-dv and kappa-dv curves over t, raw SI units or normalised
  (the paper's Fig. 2d,e and S6c,d);
- `plot_surfaces`: the interpolated P(t, dV) and K(t, dV) (Fig. S6e,f);
- `plot_ranges`: plateau pressure and valid volume range per thickness;
- `plot_holdout`: leave-one-out prediction errors per thickness.

Every plot function takes ``axes=None`` (or ``ax=None``) and returns the axes it drew
on. `write_figures` writes them all as PNG files; ``python -m actuator_fe.plot_library
LIBRARY [--out DIR]`` does that from the command line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .atomic import save_figure_atomic
from .library import ActuatorLibrary, read_library


def _pyplot():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colours(lib: ActuatorLibrary):
    plt = _pyplot()
    t_mm = lib.thickness_m * 1e3
    norm = plt.Normalize(t_mm.min(), t_mm.max() if t_mm.max() > t_mm.min() else t_mm.min() + 1)
    cmap = plt.get_cmap("viridis")
    return [cmap(norm(x)) for x in t_mm], plt.cm.ScalarMappable(norm=norm, cmap=cmap)


def plot_family(lib: ActuatorLibrary, *, normalised: bool = False, axes=None):
    """Pressure-volume and curvature-volume curves, one line per thickness.

    Parameters
    ----------
    lib : ActuatorLibrary
    normalised : bool
        False: the raw converged FE points in SI-derived units (p [kPa], kappa [1/m]
        against dv [mm^3]); True: the library grid rows P = p/G and K = kappa/kappa_ref
        against dV = dv/v0.
    axes : pair of matplotlib Axes, optional

    Returns
    -------
    pair of Axes
    """
    plt = _pyplot()
    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    ax_p, ax_k = axes
    colours, mappable = _colours(lib)
    for i, c in enumerate(lib.raw):
        if normalised:
            ok = np.isfinite(lib.P[i]) & np.isfinite(lib.K[i])
            x, p, k = lib.dV[ok], lib.P[i, ok], lib.K[i, ok]
        else:
            dv, p, k = c.valid_points()
            x, p, k = dv * 1e9, p / 1e3, k
        ax_p.plot(x, p, color=colours[i], lw=1.2)
        ax_k.plot(x, k, color=colours[i], lw=1.2)
    if normalised:
        ax_p.set(xlabel="dV = dv / v0", ylabel="P = p / G")
        ax_k.set(xlabel="dV = dv / v0", ylabel="K = kappa / kappa_ref")
    else:
        ax_p.set(xlabel="volume change dv [mm$^3$]", ylabel="pressure p [kPa]")
        ax_k.set(xlabel="volume change dv [mm$^3$]", ylabel="curvature kappa [1/m]")
    for ax in axes:
        ax.grid(alpha=0.3)
    cb = ax_k.figure.colorbar(mappable, ax=list(axes), shrink=0.9)
    cb.set_label("top-layer thickness t [mm]")
    return axes


def plot_surfaces(lib: ActuatorLibrary, *, n_t: int = 60, n_v: int = 200, axes=None):
    """The interpolated surfaces P(t, dV) and K(t, dV) over the valid range.

    Returns
    -------
    pair of 3-D Axes
    """
    plt = _pyplot()
    if axes is None:
        fig = plt.figure(figsize=(11, 4.6), constrained_layout=True)
        axes = (fig.add_subplot(1, 2, 1, projection="3d"), fig.add_subplot(1, 2, 2, projection="3d"))
    interp = lib.interpolator()
    t = np.linspace(lib.thickness_m[0], lib.thickness_m[-1], n_t)
    dV = np.linspace(0.0, float(np.nanmax(lib.dV_max)), n_v)
    cs = interp.curves(t)
    grid = np.broadcast_to(dV[:, None], (n_v, n_t))
    inside = cs.in_range(grid)
    P = np.where(inside, cs.pressure(grid, strict=False), np.nan)
    K = np.where(inside, cs.curvature(grid, strict=False), np.nan)
    T, V = np.meshgrid(t * 1e3, dV)
    for ax, Z, label in ((axes[0], P, "P = p / G"), (axes[1], K, "K = kappa / kappa_ref")):
        ax.plot_surface(T, V, np.ma.masked_invalid(Z), cmap="viridis", rstride=4, cstride=2,
                        linewidth=0, antialiased=True)
        ax.set(xlabel="t [mm]", ylabel="dV", zlabel=label)
        ax.view_init(elev=25, azim=-60)
    return axes


def plot_ranges(lib: ActuatorLibrary, *, axes=None):
    """Plateau pressure and valid volume range (with why it ends) against t."""
    plt = _pyplot()
    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    t_mm = lib.thickness_m * 1e3
    from .features import curve_plateau

    plateau = np.array([curve_plateau(c).pressure_Pa for c in lib.raw]) / 1e3
    axes[0].plot(t_mm, plateau, "o-")
    axes[0].set(xlabel="t [mm]", ylabel="plateau pressure [kPa]", title="plateau (first maximum, or dp/dv < 5 % of initial)")
    reasons = [c.stop_reason or "?" for c in lib.raw]
    for reason, marker in zip(sorted(set(reasons)), "osD^v<>"):
        sel = np.array([r == reason for r in reasons])
        axes[1].plot(t_mm[sel], lib.dV_max[sel], marker, ls="none", label=reason)
    axes[1].plot(t_mm, lib.dV_max, "-", color="0.6", lw=0.8, zorder=0)
    axes[1].set(xlabel="t [mm]", ylabel="valid range dV_max", title="end of each curve")
    axes[1].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    return axes


def plot_holdout(errors, *, ax=None, title: str = "leave-one-out in thickness"):
    """Holdout errors (percent of each curve's range) against the held-out t."""
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 3.8), constrained_layout=True)
    t = [e.thickness_m * 1e3 for e in errors]
    ax.plot(t, [100 * e.P_rel for e in errors], "o-", label="P")
    ax.plot(t, [100 * e.K_rel for e in errors], "s-", label="K")
    ax.axhline(2.0, color="k", ls="--", lw=0.8, label="2 % target")
    ax.set(xlabel="held-out t [mm]", ylabel="max error [% of curve range]", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def write_figures(library, out_dir) -> list[Path]:
    """Draw every figure of a library into ``out_dir`` (PNG).

    Parameters
    ----------
    library : path-like or ActuatorLibrary
    out_dir : path-like

    Returns
    -------
    list of Path
        The files written.
    """
    from .loo import library_holdout

    plt = _pyplot()
    lib = library if isinstance(library, ActuatorLibrary) else read_library(library)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []

    def save(fig, name):
        path = out_dir / name
        save_figure_atomic(fig, path, dpi=120, metadata={"Software": None})
        plt.close(fig)
        written.append(path)

    for normalised, name in ((False, "family_si.png"), (True, "family_normalised.png")):
        axes = plot_family(lib, normalised=normalised)
        axes[0].figure.suptitle(f"{lib.thickness_m.size} thickness{'es' if lib.thickness_m.size != 1 else ''}, mesh preset "
                                f"{(lib.attrs.get('mesh') or {}).get('preset', '?')}")
        save(axes[0].figure, name)
    if lib.thickness_m.size >= 2:
        save(plot_surfaces(lib)[0].figure, "surfaces.png")
    save(plot_ranges(lib)[0].figure, "plateau_and_range.png")
    if lib.thickness_m.size >= 3:
        save(plot_holdout(library_holdout(lib)).figure, "leave_one_out.png")
    return written


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m actuator_fe.plot_library",
                                     description="Draw the figures of an actuator library.")
    parser.add_argument("library", help="library file (.h5)")
    parser.add_argument("--out", default=None, help="folder (default: <library folder>/figures)")
    args = parser.parse_args(argv)
    out = Path(args.out) if args.out else Path(args.library).parent / "figures"
    for p in write_figures(args.library, out):
        print(f"wrote {p}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["plot_family", "plot_surfaces", "plot_ranges", "plot_holdout", "write_figures"]
