"""Normalisation constants and the library's thickness range (SPEC.md section 4).

These are the only constants shared by all three stages; they are also written into
every library file, and readers take them from the file.
"""

import math

#: Reference cavity volume v0 [m^3]: the cavity of the t = 4 mm actuator (4078.125 mm^3).
V0_M3 = 4078.125e-9
#: Pressure scale G [Pa]: the shear modulus of Ecoflex 00-30.
G_PA = 19.43e3
#: Actuator length l [m].
ACTUATOR_LENGTH_M = 0.075
#: Curvature scale kappa_ref = pi / l [1/m] (a half circle over the actuator's length).
KAPPA_REF_PER_M = math.pi / ACTUATOR_LENGTH_M
#: Top-layer thickness range of the design space [m].
THICKNESS_MIN_M = 1.5e-3
THICKNESS_MAX_M = 4.0e-3
