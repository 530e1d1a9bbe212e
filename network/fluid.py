"""The working fluid and the normalisation of the network equations.

The network ODE is written in the paper's normalised variables (SPEC.md section 5):
time ``T = t / t_max``, pressure ``P = p / G``, volume ``dV = dv / v0`` and tube flow
``Q = q t_max / v0``. This module holds the fluid's constants and the factors that
convert between the two unit systems; everything else in :mod:`network` is SI outside
the ODE variables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from actuator_fe.constants import G_PA, V0_M3

#: Default response time of the system [s] (Table S2).
T_MAX_S = 25.0


@dataclass(frozen=True, kw_only=True)
class Fluid:
    """A Newtonian fluid in laminar flow.

    Parameters
    ----------
    viscosity_Pa_s : float
        Dynamic viscosity mu [Pa s].
    density_kg_m3 : float
        Density rho [kg/m^3].
    name : str
        Label for reports.
    """

    viscosity_Pa_s: float
    density_kg_m3: float
    name: str = "fluid"

    def __post_init__(self):
        for key in ("viscosity_Pa_s", "density_kg_m3"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"Fluid `{key}` must be a positive finite number, got {value!r}.")


#: Air at room temperature: mu from the paper (S28); rho at 20 C (the paper gives none).
AIR = Fluid(viscosity_Pa_s=1.568e-5, density_kg_m3=1.204, name="air")


def xi_coefficient(fluid: Fluid = AIR, t_max_s: float = T_MAX_S) -> float:
    """Factor C of ``xi = C R^4 / L_eq`` (Eq. S14, S28).

    Parameters
    ----------
    fluid : Fluid
        Working fluid.
    t_max_s : float
        Response time t_max [s].

    Returns
    -------
    float
        ``pi G t_max / (8 mu v0)`` [m^-3]; 2.98309e15 for air and t_max = 25 s.
    """
    return math.pi * G_PA * t_max_s / (8.0 * fluid.viscosity_Pa_s * V0_M3)


def flow_scale_m3_s(t_max_s: float = T_MAX_S) -> float:
    """Dimensional flow [m^3/s] of one unit of normalised flow Q: ``v0 / t_max``."""
    return V0_M3 / t_max_s


def inertia_parameter(radius_m, fluid: Fluid = AIR, t_max_s: float = T_MAX_S):
    """Inertia coefficient ``eps = R^2 rho / (8 mu t_max)`` of Eq. S13-S14.

    Parameters
    ----------
    radius_m : float or ndarray
        Tube radius R [m].

    Returns
    -------
    float or ndarray
        eps [-], same shape as ``radius_m``; eps * xi << 1 means inertia is negligible.
    """
    return radius_m**2 * fluid.density_kg_m3 / (8.0 * fluid.viscosity_Pa_s * t_max_s)
