"""The contract between the meshers and the solver: a mesh with named regions.

The solver is geometry-agnostic: it inflates any `TaggedMesh` (the PneuNet actuator,
or a spherical shell for verification) by looking regions up by name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


class MissingRegionError(KeyError, ValueError):
    """A named region is absent from a mesh; the message lists the names present.

    A KeyError for lookups, and a ValueError like every input error of the package, so
    the command lines report it in one line."""

    def __str__(self) -> str:  # KeyError's would quote the message
        return str(self.args[0]) if self.args else ""


def _lookup(kind: str, table: dict[str, np.ndarray], name: str) -> np.ndarray:
    try:
        return table[name]
    except KeyError:
        present = ", ".join(sorted(table)) or "none"
        raise MissingRegionError(f"mesh has no {kind} named {name!r} (present: {present})") from None


@dataclass(frozen=True, kw_only=True)
class TaggedMesh:
    """A tetrahedral (or hexahedral) mesh with named regions, in SI units [m].

    Attributes
    ----------
    mesh : skfem.Mesh
        The scikit-fem mesh (order 1; P2 fields are built on it).
    subdomains : dict[str, ndarray of int]
        Element indices per material region, e.g. ``ecoflex``, ``elite``.
    boundaries : dict[str, ndarray of int]
        Facet indices per surface, e.g. ``cavity``, ``clamp``, ``symmetry``.
    edges : dict[str, ndarray of int]
        Node indices of named lines, ordered along the line, e.g. ``bottom_edge``.
    symmetry : dict[str, int]
        Boundary name -> displacement component held at zero on it (roller support),
        e.g. ``{"symmetry": 1}`` for the plane y = 0.
    meta : dict
        Free-form description (geometry parameters, preset, sizes).
    """

    mesh: Any
    subdomains: dict[str, np.ndarray]
    boundaries: dict[str, np.ndarray]
    edges: dict[str, np.ndarray] = field(default_factory=dict)
    symmetry: dict[str, int] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def subdomain(self, name: str) -> np.ndarray:
        return _lookup("subdomain", self.subdomains, name)

    def boundary(self, name: str) -> np.ndarray:
        return _lookup("boundary", self.boundaries, name)

    def edge(self, name: str) -> np.ndarray:
        return _lookup("edge", self.edges, name)
