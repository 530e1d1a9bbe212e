"""FE stage: parametric PneuNet meshes, the bilayer hyperelastic inflation solver and
the actuator library file.

Importing this package is light: gmsh and scikit-fem are imported only by the modules
that need them, so `actuator_fe.library` and `actuator_fe.interpolation` can be read
by the network and design stages without the FE dependencies.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("viscous-sequencing")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"
