"""How well the library predicts thicknesses it was not built with (pure).

The network and the designer use the library between its thicknesses, by linear
interpolation in t. Its accuracy there is measured by holding thicknesses out: build an
interpolator from a subset of the library's rows and predict the held-out rows.

- `leave_one_out`: each interior thickness in turn is left out and predicted from all
  the others (so from its two neighbours: a local spacing of twice the library's).
- `subset_study`: keep every ``step``-th thickness (both ends always kept) and predict
  all the others: the accuracy of a library with fewer thicknesses.

Errors are measured on the library's dV grid over the range where both the held-out
curve and the prediction are valid, as the largest absolute difference, and relative to
the range (max - min) of the held-out curve there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .interpolation import ActuatorInterpolator


@dataclass(frozen=True, kw_only=True)
class HoldoutError:
    """Prediction error for one held-out thickness.

    Attributes
    ----------
    thickness_m : float
        The held-out thickness [m].
    neighbours_m : tuple of float
        The library thicknesses it was interpolated from [m].
    dV_checked : float
        Upper end of the compared range [1] (from 0).
    dV_max : float
        The held-out curve's own valid range [1].
    P_abs, K_abs : float
        Largest |prediction - truth| of P = p/G and K = kappa/kappa_ref [1].
    P_rel, K_rel : float
        The same relative to the held-out curve's range of P and K over the compared
        range [1] (0.02 is 2 %).
    """

    thickness_m: float
    neighbours_m: tuple[float, float]
    dV_checked: float
    dV_max: float
    P_abs: float
    K_abs: float
    P_rel: float
    K_rel: float


def _row_last(row: np.ndarray) -> int:
    ok = np.isfinite(row)
    return row.size - 1 if ok.all() else int(np.argmin(ok)) - 1


def holdout_errors(thickness_m, dV, P, K, train: Sequence[int]) -> list[HoldoutError]:
    """Predict every row not in ``train`` from the rows in ``train``.

    Parameters
    ----------
    thickness_m : ndarray, shape (n_t,)
        Library thicknesses [m], increasing.
    dV : ndarray, shape (n_v,)
        Regular grid from 0 [1].
    P, K : ndarray, shape (n_t, n_v)
        Library rows, NaN beyond each row's range [1].
    train : sequence of int
        Row indices to build the interpolator from (at least 2). Held-out rows
        outside the training thickness range are skipped (no extrapolation).

    Returns
    -------
    list of HoldoutError, by thickness
    """
    t = np.asarray(thickness_m, dtype=float)
    train = np.unique(np.asarray(train, dtype=int))
    if train.size < 2:
        raise ValueError("train needs at least two rows")
    interp = ActuatorInterpolator(thickness_m=t[train], dV=dV, P=P[train], K=K[train])
    out = []
    for i in sorted(set(range(t.size)) - set(train.tolist())):
        if not t[train[0]] < t[i] < t[train[-1]]:
            continue
        cs = interp.curves(t[i])
        own = dV[min(_row_last(P[i]), _row_last(K[i]))]
        top = min(own, float(cs.dV_max))
        x = dV[dV <= top * (1 + 1e-12)]
        p_true, k_true = P[i, : x.size], K[i, : x.size]
        p_pred, k_pred = cs.pressure(x[:, None])[:, 0], cs.curvature(x[:, None])[:, 0]
        p_abs = float(np.max(np.abs(p_pred - p_true)))
        k_abs = float(np.max(np.abs(k_pred - k_true)))
        j = np.searchsorted(t[train], t[i])
        out.append(HoldoutError(
            thickness_m=float(t[i]), neighbours_m=(float(t[train][j - 1]), float(t[train][j])),
            dV_checked=float(x[-1]), dV_max=float(own), P_abs=p_abs, K_abs=k_abs,
            P_rel=p_abs / max(float(np.ptp(p_true)), 1e-300), K_rel=k_abs / max(float(np.ptp(k_true)), 1e-300)))
    return out


def leave_one_out(thickness_m, dV, P, K) -> list[HoldoutError]:
    """Each interior thickness predicted from all the others."""
    n = np.asarray(thickness_m).size
    out = []
    for i in range(1, n - 1):
        out.extend(holdout_errors(thickness_m, dV, P, K, [j for j in range(n) if j != i]))
    return out


def subset_indices(n: int, step: int) -> list[int]:
    """Every ``step``-th of ``n`` rows, both ends always included."""
    idx = list(range(0, n, step))
    if idx[-1] != n - 1:
        idx.append(n - 1)
    return idx


def subset_study(thickness_m, dV, P, K, step: int) -> list[HoldoutError]:
    """Keep every ``step``-th thickness (and both ends), predict the rest."""
    n = np.asarray(thickness_m).size
    return holdout_errors(thickness_m, dV, P, K, subset_indices(n, step))


def library_holdout(lib, kind: str = "loo", step: int = 2) -> list[HoldoutError]:
    """`leave_one_out` (``kind="loo"``) or `subset_study` on an `ActuatorLibrary`."""
    args = (lib.thickness_m, lib.dV, lib.P, lib.K)
    return leave_one_out(*args) if kind == "loo" else subset_study(*args, step)


def format_table(errors: Sequence[HoldoutError]) -> str:
    """A markdown table of holdout errors (percent of each curve's range)."""
    rows = ["| t [mm] | from [mm] | dV checked | max err P [% of range] | max err K [% of range] |",
            "|---|---|---|---|---|"]
    for e in errors:
        rows.append(f"| {e.thickness_m * 1e3:.3f} | {e.neighbours_m[0] * 1e3:.3f}, {e.neighbours_m[1] * 1e3:.3f} "
                    f"| 0 .. {e.dV_checked:.3f} | {100 * e.P_rel:.2f} | {100 * e.K_rel:.2f} |")
    if errors:
        rows.append(f"| **max** | | | **{100 * max(e.P_rel for e in errors):.2f}** "
                    f"| **{100 * max(e.K_rel for e in errors):.2f}** |")
    return "\n".join(rows)
