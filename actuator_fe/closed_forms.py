"""Closed-form inflation of a thick incompressible spherical shell (solver verification).

Reference radii ``A < B``, inner stretch ``la = a/A``; incompressibility gives the outer
stretch ``lb`` from ``lb^3 = 1 + (A/B)^3 (la^3 - 1)``. With ``W_hat(lambda) =
W(lambda, lambda, lambda^-2)`` the equilibrium of the shell integrates to

    p = integral from lb to la of W_hat'(lambda) / (lambda^3 - 1) dlambda.

For an ``I1``-based energy ``psi(I1)``, ``I1 = 2 lambda^2 + lambda^-4`` and
``W_hat' = 4 psi'(I1) (lambda - lambda^-5)``, so the integrand is the regular
``4 psi'(I1) (lambda^-2 + lambda^-5)``. For neo-Hookean (``psi' = mu/2``) it is
``p = mu/2 (4/lb + lb^-4 - 4/la - la^-4)`` (SPEC.md section 4).
"""

from __future__ import annotations

import numpy as np

__all__ = ["outer_stretch", "neo_hookean_sphere_pressure", "gent_sphere_pressure",
           "sphere_cavity_volume", "inner_stretch_from_volume"]


def outer_stretch(inner_stretch, radius_ratio: float):
    """Outer stretch ``lb`` [-] for inner stretch ``la`` [-] and ``B/A`` [-] (array-friendly)."""
    la = np.asarray(inner_stretch, dtype=float)
    return np.cbrt(1.0 + (la ** 3 - 1.0) / radius_ratio ** 3)


def neo_hookean_sphere_pressure(inner_stretch, radius_ratio: float, shear_modulus_Pa: float):
    """Cavity pressure [Pa] of an incompressible neo-Hookean thick sphere.

    Parameters
    ----------
    inner_stretch : array_like
        ``la = a/A`` [-].
    radius_ratio : float
        ``B/A`` [-] > 1.
    shear_modulus_Pa : float
        mu [Pa].
    """
    la = np.asarray(inner_stretch, dtype=float)
    lb = outer_stretch(la, radius_ratio)
    return 0.5 * shear_modulus_Pa * (4.0 / lb + lb ** -4 - 4.0 / la - la ** -4)


def gent_sphere_pressure(inner_stretch, radius_ratio: float, shear_modulus_Pa: float,
                         locking_parameter: float, n_points: int = 64):
    """Cavity pressure [Pa] of an incompressible Gent thick sphere, by Gauss-Legendre quadrature.

    ``psi'(I1) = (mu/2) / (1 - (I1 - 3)/Jm)``; the integrand is smooth on
    ``[lb, la]``, so a fixed Gauss-Legendre rule of ``n_points`` is accurate to
    round-off for moderate stretches. Returns NaN where the wall locks (``I1 - 3 >= Jm``).
    """
    la = np.atleast_1d(np.asarray(inner_stretch, dtype=float))
    lb = outer_stretch(la, radius_ratio)
    x, w = np.polynomial.legendre.leggauss(n_points)
    lam = 0.5 * (la + lb)[:, None] + 0.5 * (la - lb)[:, None] * x[None, :]
    i1 = 2.0 * lam ** 2 + lam ** -4
    s = 1.0 - (i1 - 3.0) / locking_parameter
    with np.errstate(divide="ignore", invalid="ignore"):
        integrand = 2.0 * shear_modulus_Pa / s * (lam ** -2 + lam ** -5)
        p = 0.5 * (la - lb) * (integrand @ w)
    # the inner surface is the most stretched: it locks first
    i1a = 2.0 * la ** 2 + la ** -4
    p = np.where(i1a - 3.0 < locking_parameter, p, np.nan)
    return p.reshape(np.shape(inner_stretch))


def sphere_cavity_volume(inner_radius_m: float, inner_stretch):
    """Cavity volume ``4/3 pi a^3`` [m^3] of the whole sphere at inner stretch ``la``."""
    return 4.0 / 3.0 * np.pi * (inner_radius_m * np.asarray(inner_stretch, dtype=float)) ** 3


def inner_stretch_from_volume(inner_radius_m: float, cavity_volume_m3):
    """Inverse of `sphere_cavity_volume`: ``la`` [-] from the whole cavity volume [m^3]."""
    v = np.asarray(cavity_volume_m3, dtype=float)
    return np.cbrt(3.0 * v / (4.0 * np.pi)) / inner_radius_m
