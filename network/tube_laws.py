"""Flow laws of the narrow tubes (Eqs. S14-S26; SPEC.md section 5).

Every law is written in the same closed form for the normalised flow ``Q`` driven by the
normalised pressure difference ``dP = P_from - P_to``::

    Q = 2 xi0 dP / (1 + sqrt(1 + 4 beta xi0 |dP|))

which is the root of ``beta |Q|^2 + |Q| = xi0 |dP|``, i.e. of ``Q = xi(Q) dP`` with the
flow-dependent resistance ``xi(Q) = xi0 / (1 + beta |Q|)``. The laws differ only in the
pair ``(xi0, beta)``:

``"xi"``
    the given xi (the paper's optimisation variable), ``beta = 0``.
``"poiseuille"``
    ``xi0 = C R^4 / L`` with ``C = pi G t_max / (8 mu v0)`` (Eq. S28), ``beta = 0``.
``"minor-loss"``
    Poiseuille with the equivalent length ``L_eq = L + D sum(K) / f_D`` (standard form,
    D = 2R, f_D = 64/Re, Re = 2 rho |q| / (mu pi R)). Since ``D / f_D = rho |q| /
    (16 pi mu)`` and the only Re-dependent K-value is ``K2 = (1.2 + 160/Re) c`` with
    ``c = (Rt/R)^4 - 1``, ``L_eq = L + 5 c R + a |q|`` with
    ``a = (K1 + 1.2 c + K3 + K4 + K5) rho / (16 pi mu)``: affine in ``|q|``, hence the
    quadratic and its exact root. No inner iteration.
``"minor-loss-printed"``
    the same with ``L_eq = L + R sum(K) / f_D``, the paper's Eqs. S20-S21 as printed (R
    where the standard form has D = 2R): every minor loss counts half. SPEC.md section 5
    chose the standard form; this law is there to compare with the paper's designs.

The slope is ``dQ/d(dP) = xi0 / sqrt(1 + 4 beta xi0 |dP|)``, continuous at ``dP = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .fluid import AIR, T_MAX_S, Fluid, flow_scale_m3_s, xi_coefficient

TUBE_LAWS = ("xi", "poiseuille", "minor-loss", "minor-loss-printed")
#: The laws with minor losses, and the factor on D = 2R in their equivalent length.
MINOR_LOSS_LAWS = {"minor-loss": 1.0, "minor-loss-printed": 0.5}
#: The laws of real tubes (length and radius), as opposed to a given xi.
PHYSICAL_LAWS = (*MINOR_LOSS_LAWS, "poiseuille")

#: Laminar limit of the Reynolds number in a pipe.
LAMINAR_REYNOLDS_LIMIT = 2300.0


class TubeLawError(ValueError):
    """A tube law or its parameters are invalid."""


@dataclass(frozen=True, kw_only=True)
class MinorLosses:
    """The five minor losses of each tube (Eqs. S22-S26).

    Parameters
    ----------
    entrance : float
        K1, actuator chamber into the inserted connector (re-entrant inlet).
    contraction_turbulent, contraction_laminar : float
        K2 = (contraction_turbulent + contraction_laminar / Re) ((Rt/R)^4 - 1),
        connector bore into the narrow tube.
    expansion : float
        K3 = expansion (1 - (R/Rt)^4), narrow tube into the connector bore.
    exit : float
        K4, connector into the chamber.
    bend : float
        K5, the tube's curvature.
    connector_radius_m : float
        Rt, bore of the connector inserted into the actuator [m] (1/16 in PVC).

    Notes
    -----
    The contraction and expansion formulas hold for R <= Rt. For a tube wider than the
    connector they would turn negative; this code sets K2 = K3 = 0 there (a decision,
    documented in docs/system-format.md). Setting every coefficient to zero reduces the
    law to Poiseuille.
    """

    entrance: float = 0.78
    contraction_turbulent: float = 1.2
    contraction_laminar: float = 160.0
    expansion: float = 2.0
    exit: float = 1.0
    bend: float = 1.5
    connector_radius_m: float = 0.79375e-3

    #: The dimensionless coefficients (every field but the connector radius).
    COEFFICIENTS = ("entrance", "contraction_turbulent", "contraction_laminar", "expansion", "exit", "bend")

    def __post_init__(self):
        for key in self.COEFFICIENTS:
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0):
                raise TubeLawError(f"MinorLosses `{key}` must be finite and >= 0, got {value!r}.")
        if not (math.isfinite(self.connector_radius_m) and self.connector_radius_m > 0):
            raise TubeLawError("MinorLosses `connector_radius_m` must be positive.")

    def area_ratio_term(self, radius_m):
        """``c = (Rt/R)^4 - 1``, clipped at 0 for R > Rt; shape of ``radius_m``."""
        return np.maximum((self.connector_radius_m / np.asarray(radius_m, float)) ** 4 - 1.0, 0.0)

    def coefficients(self, radius_m, reynolds):
        """The five K-values at the given Reynolds number.

        Parameters
        ----------
        radius_m : array_like
            Tube radius R [m].
        reynolds : array_like
            Reynolds number (> 0), broadcast against ``radius_m``.

        Returns
        -------
        ndarray, shape broadcast(radius_m, reynolds) + (5,)
            K1 ... K5 [-].
        """
        radius_m, reynolds = np.broadcast_arrays(np.asarray(radius_m, float),
                                                 np.asarray(reynolds, float))
        c = self.area_ratio_term(radius_m)
        with np.errstate(divide="ignore"):
            k2 = (self.contraction_turbulent + self.contraction_laminar / reynolds) * c
        k3 = self.expansion * np.maximum(1.0 - (radius_m / self.connector_radius_m) ** 4, 0.0)
        return np.stack([np.full_like(c, self.entrance), k2, k3,
                         np.full_like(c, self.exit), np.full_like(c, self.bend)], axis=-1)


#: The minor losses of the paper's tubes.
PAPER_MINOR_LOSSES = MinorLosses()


def losses_for_law(tube_law: str, losses: MinorLosses = PAPER_MINOR_LOSSES) -> MinorLosses | None:
    """The minor losses that ``tube_law`` applies: ``losses`` for ``"minor-loss"``, every
    coefficient halved for ``"minor-loss-printed"`` (R sum(K) / f_D is half of D sum(K) /
    f_D, the 160/Re part of K2 included), None for the laws without minor losses."""
    factor = MINOR_LOSS_LAWS.get(tube_law)
    if factor is None:
        return None
    if factor == 1.0:
        return losses
    return replace(losses, **{key: factor * getattr(losses, key) for key in MinorLosses.COEFFICIENTS})


def reynolds_number(flow_m3_s, radius_m, fluid: Fluid = AIR):
    """Reynolds number ``Re = 2 rho |q| / (mu pi R)`` of a tube flow.

    Parameters
    ----------
    flow_m3_s : array_like
        Volumetric flow q [m^3/s].
    radius_m : array_like
        Tube radius R [m], broadcast against ``flow_m3_s``.

    Returns
    -------
    ndarray
        Re [-].
    """
    return (2.0 * fluid.density_kg_m3 * np.abs(flow_m3_s)
            / (fluid.viscosity_Pa_s * math.pi * np.asarray(radius_m, float)))


def explicit_pressure_drop(flow_m3_s, radius_m, length_m, *, fluid: Fluid = AIR,
                           losses: MinorLosses = PAPER_MINOR_LOSSES):
    """Pressure drop along a tube for a given flow, term by term (no quadratic).

    ``dp = 8 mu L q / (pi R^4) + sum_k K_k rho u |u| / 2`` with ``u = q / (pi R^2)`` and
    the K-values evaluated at the flow's Reynolds number. This is the definition that
    :func:`tube_coefficients` turns into the closed-form root; tests compare the two.

    Parameters
    ----------
    flow_m3_s : array_like
        Flow q [m^3/s], positive from the tube's first to its second node.
    radius_m, length_m : array_like
        Tube radius R and length L [m], broadcast against ``flow_m3_s``.

    Returns
    -------
    ndarray
        dp [Pa], with the sign of q.
    """
    q, radius, length = np.broadcast_arrays(*(np.asarray(a, float)
                                              for a in (flow_m3_s, radius_m, length_m)))
    mu, rho = fluid.viscosity_Pa_s, fluid.density_kg_m3
    poiseuille = 8.0 * mu * length * q / (math.pi * radius**4)
    re = reynolds_number(q, radius, fluid)
    u = q / (math.pi * radius**2)
    with np.errstate(invalid="ignore"):
        minor = losses.coefficients(radius, re).sum(axis=-1) * 0.5 * rho * u * np.abs(u)
    return poiseuille + np.where(q == 0.0, 0.0, minor)


def equivalent_length(flow_m3_s, radius_m, length_m, *, fluid: Fluid = AIR,
                      losses: MinorLosses = PAPER_MINOR_LOSSES):
    """Equivalent length ``L_eq = L + 5 c R + a |q|`` of the minor-loss law [m].

    Parameters
    ----------
    flow_m3_s, radius_m, length_m : array_like
        Flow q [m^3/s], radius R [m] and length L [m], broadcast together.

    Returns
    -------
    ndarray
        L_eq [m].
    """
    offset, slope = _equivalent_length_terms(radius_m, fluid, losses)
    return np.asarray(length_m, float) + offset + slope * np.abs(flow_m3_s)


def _equivalent_length_terms(radius_m, fluid, losses):
    """``(5 c R, a)`` of ``L_eq = L + 5 c R + a |q|``: [m] and [s/m^2]."""
    radius = np.asarray(radius_m, float)
    c = losses.area_ratio_term(radius)
    k3 = losses.expansion * np.maximum(1.0 - (radius / losses.connector_radius_m) ** 4, 0.0)
    k_const = losses.entrance + losses.contraction_turbulent * c + k3 + losses.exit + losses.bend
    # D / f_D = 2R Re / 64 = rho |q| / (16 pi mu); the 160/Re part of K2 gives 160 c 2R / 64.
    offset = losses.contraction_laminar * c * 2.0 * radius / 64.0
    slope = k_const * fluid.density_kg_m3 / (16.0 * math.pi * fluid.viscosity_Pa_s)
    return offset, slope


def length_for_xi(xi, radius_m, flow_m3_s, *, fluid: Fluid = AIR, t_max_s: float = T_MAX_S,
                  losses: MinorLosses | None = PAPER_MINOR_LOSSES):
    """Tube length L [m] that gives resistance ``xi`` at the flow ``q`` (inverse of L_eq).

    Parameters
    ----------
    xi : array_like
        Normalised conductance xi [-].
    radius_m : array_like
        Tube radius R [m].
    flow_m3_s : array_like
        The flow at which xi is to hold (e.g. the tube's peak flow) [m^3/s].
    losses : MinorLosses or None
        None inverts plain Poiseuille (L = C R^4 / xi).

    Returns
    -------
    ndarray
        L [m]; may be <= 0 when the minor losses alone exceed the requested resistance.
    """
    l_eq = xi_coefficient(fluid, t_max_s) * np.asarray(radius_m, float) ** 4 / np.asarray(xi, float)
    if losses is None:
        return l_eq
    offset, slope = _equivalent_length_terms(radius_m, fluid, losses)
    return l_eq - offset - slope * np.abs(flow_m3_s)


def tube_coefficients(tube_law: str, *, conductance=None, length_m=None, radius_m=None,
                      fluid: Fluid = AIR, t_max_s: float = T_MAX_S,
                      losses: MinorLosses = PAPER_MINOR_LOSSES):
    """The pair ``(xi0, beta)`` of the closed-form law for every tube.

    Parameters
    ----------
    tube_law : {"xi", "poiseuille", "minor-loss", "minor-loss-printed"}
        Which law.
    conductance : array_like, optional
        xi [-] for ``"xi"``.
    length_m, radius_m : array_like, optional
        Tube length L and radius R [m] for ``"poiseuille"`` and the minor-loss laws.
    fluid, t_max_s, losses
        Fluid, response time [s] and minor-loss coefficients (of the standard form;
        ``"minor-loss-printed"`` halves them, `losses_for_law`).

    Returns
    -------
    xi0 : ndarray
        Zero-flow conductance [-], shape of the inputs.
    beta : ndarray
        Flow coefficient of the resistance [-] (``xi = xi0 / (1 + beta |Q|)``).
    """
    if tube_law not in TUBE_LAWS:
        raise TubeLawError(f"`tube_law` must be one of {TUBE_LAWS}, got {tube_law!r}.")
    if tube_law == "xi":
        if conductance is None:
            raise TubeLawError("tube law 'xi' needs `conductance` (xi per tube).")
        xi0 = _positive(conductance, "conductance")
        return xi0, np.zeros_like(xi0)
    if length_m is None or radius_m is None:
        raise TubeLawError(f"tube law {tube_law!r} needs `tube_length_m` and `tube_radius_m`.")
    length = _positive(length_m, "tube_length_m")
    radius = _positive(radius_m, "tube_radius_m")
    length, radius = np.broadcast_arrays(length, radius)
    coefficient = xi_coefficient(fluid, t_max_s)
    if tube_law == "poiseuille":
        xi0 = coefficient * radius**4 / length
        return xi0, np.zeros_like(xi0)
    offset, slope = _equivalent_length_terms(radius, fluid, losses_for_law(tube_law, losses))
    l0 = length + offset
    xi0 = coefficient * radius**4 / l0
    beta = slope * flow_scale_m3_s(t_max_s) / l0
    return xi0, np.broadcast_to(beta, xi0.shape).copy()


def _positive(values, name):
    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise TubeLawError(f"`{name}` must be positive and finite for every tube.")
    return array


def tube_flow(pressure_drop, xi0, beta):
    """Normalised tube flow Q for the normalised pressure difference dP.

    Parameters
    ----------
    pressure_drop : array_like
        ``P_from - P_to`` [-].
    xi0, beta : array_like
        Coefficients from :func:`tube_coefficients`, broadcast against it.

    Returns
    -------
    ndarray
        Q [-], positive from the tube's first to its second node.
    """
    dp = np.asarray(pressure_drop, float)
    root = np.sqrt(1.0 + 4.0 * beta * xi0 * np.abs(dp))
    return 2.0 * xi0 * dp / (1.0 + root)


def tube_flow_slope(pressure_drop, xi0, beta):
    """``dQ / d(dP) = xi0 / sqrt(1 + 4 beta xi0 |dP|)`` [-], for Jacobians."""
    return xi0 / np.sqrt(1.0 + 4.0 * beta * xi0 * np.abs(np.asarray(pressure_drop, float)))


def effective_conductance(flow, xi0, beta):
    """``xi(Q) = xi0 / (1 + beta |Q|)`` [-] at the normalised flow Q."""
    return xi0 / (1.0 + beta * np.abs(flow))
