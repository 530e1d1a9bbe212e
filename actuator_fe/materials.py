"""Hyperelastic materials of the actuator for the mixed displacement-pressure formulation.

Two models, both with an isochoric part written in ``I1bar = J^(-2/3) tr(F^T F)``:

- `Gent` (Ecoflex 00-30): exactly incompressible,
  ``W = -(G Jm / 2) ln(1 - (I1bar - 3) / Jm) + p (J - 1)``, ``p`` a Lagrange multiplier.
- `NeoHookean` (Elite Double 32): nearly incompressible, perturbed Lagrangian
  ``W = G/2 (I1bar - 3) + p (J - 1) - p^2 / (2 K)``; eliminating ``p`` gives
  ``K/2 (J - 1)^2``.

The kernels are pure and vectorised: arrays of deformation gradients ``F`` of shape
``(3, 3, ...)`` (component axes first, then any batch axes such as elements and
quadrature points) go in, stresses and tangents come out. SI units: moduli in Pa.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["Gent", "NeoHookean", "ecoflex", "elite_double", "PointResponse",
           "point_response", "cofactor", "determinant", "gent_lock_fraction"]

#: Shear modulus of Ecoflex 00-30 [Pa] (SPEC.md section 3).
ECOFLEX_SHEAR_MODULUS_PA = 19.43e3
#: Gent locking parameter Jm of Ecoflex 00-30 [-].
ECOFLEX_JM = 37.54
#: Shear modulus of Elite Double 32 [Pa].
ELITE_SHEAR_MODULUS_PA = 0.375e6
#: Poisson ratio of Elite Double 32 [-].
ELITE_POISSON_RATIO = 0.4998


@dataclass(frozen=True, kw_only=True)
class Gent:
    """Exactly incompressible Gent solid.

    Parameters
    ----------
    shear_modulus_Pa : float
        Small-strain shear modulus G [Pa], > 0.
    locking_parameter : float
        Jm [-], > 0: the energy diverges as ``I1bar - 3 -> Jm``.
    """

    shear_modulus_Pa: float
    locking_parameter: float

    def __post_init__(self):
        if not (math.isfinite(self.shear_modulus_Pa) and self.shear_modulus_Pa > 0):
            raise ValueError(f"Gent: `shear_modulus_Pa` must be finite and > 0, got {self.shear_modulus_Pa!r}")
        if not (self.locking_parameter > 0):
            raise ValueError(f"Gent: `locking_parameter` must be > 0, got {self.locking_parameter!r}")

    @property
    def inverse_bulk_modulus(self) -> float:
        """1/K [1/Pa]: zero, the material is exactly incompressible."""
        return 0.0

    def energy_derivatives(self, i1bar: np.ndarray):
        """Isochoric energy density and its derivatives in ``I1bar``.

        Parameters
        ----------
        i1bar : ndarray
            Modified first invariant [-], any shape, with ``i1bar - 3 < Jm``.

        Returns
        -------
        psi, dpsi, d2psi : ndarray
            ``W`` [Pa], ``dW/dI1bar`` [Pa] and ``d2W/dI1bar2`` [Pa], same shape.
        """
        G, Jm = self.shear_modulus_Pa, self.locking_parameter
        s = 1.0 - (i1bar - 3.0) / Jm
        with np.errstate(divide="ignore", invalid="ignore"):
            psi = -0.5 * G * Jm * np.log(s)
            dpsi = 0.5 * G / s
            d2psi = 0.5 * G / (Jm * s * s)
        return psi, dpsi, d2psi


@dataclass(frozen=True, kw_only=True)
class NeoHookean:
    """Nearly incompressible neo-Hookean solid (perturbed-Lagrangian pressure).

    Parameters
    ----------
    shear_modulus_Pa : float
        Shear modulus G [Pa], > 0.
    bulk_modulus_Pa : float
        Bulk modulus K [Pa], > 0; ``math.inf`` makes it exactly incompressible.
    """

    shear_modulus_Pa: float
    bulk_modulus_Pa: float

    def __post_init__(self):
        if not (math.isfinite(self.shear_modulus_Pa) and self.shear_modulus_Pa > 0):
            raise ValueError(f"NeoHookean: `shear_modulus_Pa` must be finite and > 0, got {self.shear_modulus_Pa!r}")
        if not (self.bulk_modulus_Pa > 0):
            raise ValueError(f"NeoHookean: `bulk_modulus_Pa` must be > 0, got {self.bulk_modulus_Pa!r}")

    @classmethod
    def from_poisson_ratio(cls, *, shear_modulus_Pa: float, poisson_ratio: float) -> "NeoHookean":
        """Build from G and the small-strain Poisson ratio, ``K = 2G(1+nu)/(3(1-2nu))``."""
        if not (-1.0 < poisson_ratio < 0.5):
            raise ValueError(f"NeoHookean: `poisson_ratio` must lie in (-1, 0.5), got {poisson_ratio!r}")
        bulk = 2.0 * shear_modulus_Pa * (1.0 + poisson_ratio) / (3.0 * (1.0 - 2.0 * poisson_ratio))
        return cls(shear_modulus_Pa=shear_modulus_Pa, bulk_modulus_Pa=bulk)

    @property
    def inverse_bulk_modulus(self) -> float:
        """1/K [1/Pa]."""
        return 0.0 if math.isinf(self.bulk_modulus_Pa) else 1.0 / self.bulk_modulus_Pa

    def energy_derivatives(self, i1bar: np.ndarray):
        """``W``, ``dW/dI1bar``, ``d2W/dI1bar2`` [Pa] of the isochoric part; see `Gent`."""
        G = self.shear_modulus_Pa
        return 0.5 * G * (i1bar - 3.0), np.full_like(i1bar, 0.5 * G), np.zeros_like(i1bar)


def ecoflex() -> Gent:
    """Ecoflex 00-30 of SPEC.md: Gent, G = 19.43 kPa, Jm = 37.54."""
    return Gent(shear_modulus_Pa=ECOFLEX_SHEAR_MODULUS_PA, locking_parameter=ECOFLEX_JM)


def elite_double() -> NeoHookean:
    """Elite Double 32 of SPEC.md: neo-Hookean, G = 0.375 MPa, nu = 0.4998 (K = 937.3 MPa)."""
    return NeoHookean.from_poisson_ratio(shear_modulus_Pa=ELITE_SHEAR_MODULUS_PA,
                                         poisson_ratio=ELITE_POISSON_RATIO)


def determinant(F: np.ndarray) -> np.ndarray:
    """det F for ``F`` of shape ``(3, 3, ...)``; returns shape ``(...)``."""
    return (F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1])
            - F[0, 1] * (F[1, 0] * F[2, 2] - F[1, 2] * F[2, 0])
            + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]))


def cofactor_into(F, C) -> None:
    """Write the cofactor ``J F^-T`` of ``F`` into ``C`` (same shape ``(3, 3, ...)``).

    Plain indexing only, so `actuator_fe.kernels` compiles this same function for its
    per-quadrature-point loops.
    """
    C[0, 0] = F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]
    C[0, 1] = F[1, 2] * F[2, 0] - F[1, 0] * F[2, 2]
    C[0, 2] = F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]
    C[1, 0] = F[0, 2] * F[2, 1] - F[0, 1] * F[2, 2]
    C[1, 1] = F[0, 0] * F[2, 2] - F[0, 2] * F[2, 0]
    C[1, 2] = F[0, 1] * F[2, 0] - F[0, 0] * F[2, 1]
    C[2, 0] = F[0, 1] * F[1, 2] - F[0, 2] * F[1, 1]
    C[2, 1] = F[0, 2] * F[1, 0] - F[0, 0] * F[1, 2]
    C[2, 2] = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]


def cofactor(F: np.ndarray) -> np.ndarray:
    """Cofactor ``J F^-T`` (polynomial in F, defined for any F); shape ``(3, 3, ...)``."""
    C = np.empty_like(F)
    cofactor_into(F, C)
    return C


def gent_lock_fraction(material, F: np.ndarray) -> np.ndarray:
    """``(I1bar - 3) / Jm`` for a Gent material (zero for others); shape ``(...)``.

    A state is admissible for Gent only where this is < 1.
    """
    if not isinstance(material, Gent):
        return np.zeros(F.shape[2:])
    J = determinant(F)
    i1bar = np.einsum("ij...,ij...->...", F, F) / np.cbrt(J) ** 2
    return (i1bar - 3.0) / material.locking_parameter


class PointResponse(NamedTuple):
    """Mixed-formulation response at quadrature points (batch shape ``(...)``).

    Attributes
    ----------
    stress : ndarray, shape (3, 3, ...)
        First Piola-Kirchhoff stress ``P = dW/dF`` including ``p cof F`` [Pa].
    tangent : ndarray, shape (3, 3, 3, 3, ...)
        ``dP_iJ / dF_kL`` at fixed pressure [Pa].
    cof : ndarray, shape (3, 3, ...)
        ``dJ/dF = J F^-T`` [-]: the displacement-pressure coupling.
    constraint : ndarray, shape (...)
        ``J - 1 - p / K`` [-]: the pressure equation's integrand.
    energy : ndarray, shape (...)
        Isochoric energy density [Pa] (diagnostics).
    """

    stress: np.ndarray
    tangent: np.ndarray
    cof: np.ndarray
    constraint: np.ndarray
    energy: np.ndarray


def point_response(material, F: np.ndarray, p: np.ndarray, tangent: bool = True) -> PointResponse:
    """Stress and consistent tangent of the mixed formulation at quadrature points.

    Parameters
    ----------
    material : Gent or NeoHookean
    F : ndarray, shape (3, 3, ...)
        Deformation gradient [-]; must be admissible (J > 0, Gent limit not reached).
    p : ndarray, shape (...)
        Pressure field value [Pa] (positive in tension: Cauchy stress ``dev + p I``).
    tangent : bool
        Skip the fourth-order tangent (residual only) when False.

    Returns
    -------
    PointResponse
    """
    J = determinant(F)
    cof = cofactor(F)
    FiT = cof / J
    I1 = np.einsum("ij...,ij...->...", F, F)
    a = 1.0 / np.cbrt(J) ** 2
    i1bar = a * I1
    psi, d1, d2 = material.energy_derivatives(i1bar)
    D = a * (2.0 * F - (2.0 / 3.0) * I1 * FiT)  # d I1bar / dF
    P = d1 * D + p * cof
    constraint = J - 1.0 - p * material.inverse_bulk_modulus
    if not tangent:
        return PointResponse(P, None, cof, constraint, psi)
    eye = np.eye(3)
    A = np.einsum("ij...,kl...->ijkl...", d2 * D, D)
    ad1 = a * d1
    A += (2.0 * ad1) * np.einsum("ik,jl->ijkl", eye, eye).reshape((3, 3, 3, 3) + (1,) * J.ndim)
    FF = np.einsum("ij...,kl...->ijkl...", F, FiT)
    A -= (4.0 / 3.0) * ad1 * (FF + FF.transpose((2, 3, 0, 1) + tuple(range(4, 4 + J.ndim))))
    TT = np.einsum("ij...,kl...->ijkl...", FiT, FiT)
    TTx = TT.transpose((0, 3, 2, 1) + tuple(range(4, 4 + J.ndim)))  # FiT_iL FiT_kJ
    A += ((4.0 / 9.0) * ad1 * I1) * TT + ((2.0 / 3.0) * ad1 * I1) * TTx
    A += (p * J) * (TT - TTx)  # d(p cof)/dF
    return PointResponse(P, A, cof, constraint, psi)
