"""Mesh presets of the actuator (`MeshPreset`, `PRESETS`): the element sizes of each named
mesh, chosen by the mesh-convergence study of docs/fe-convergence.md. No gmsh here:
`actuator_fe.meshing` builds the meshes from them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["MeshParameterError", "MeshPreset", "PRESETS", "get_preset", "preset_family"]

_MM = 1e-3  # metres per millimetre


class MeshParameterError(ValueError):
    """A meshing parameter is out of range; the message names it."""


@dataclass(frozen=True, kw_only=True)
class MeshPreset:
    """Element sizes of an actuator mesh [m]; the smallest applicable size wins.

    Parameters
    ----------
    size_m : float
        Background size, i.e. the size in the Elite layer.
    top_layer_size_m : float
        Size in the Ecoflex top layer z in [2t + h, 3t + h] (the skin that stretches
        most), capped at ``thickness / top_layer_elements``.
    top_layer_elements : float
        Least number of elements across the top-layer thickness.
    chamber_region_size_m : float
        Size in the Ecoflex between the chamber floor and ceiling (walls between
        chambers, side walls).
    channel_size_m : float
        Size in a box around every channel (channels are 3 x 1.875 mm).
    description : str
        What the preset is for.
    reference_thickness_m : float or None
        None: mesh every thickness on its own. A thickness [m]: mesh the actuator of
        that thickness (with these sizes) and map its nodes onto the requested one
        (`actuator_fe.geometry.morph_points`), so that all thicknesses share one
        topology and the response varies smoothly with t.
    ceiling_edge_size_m : float or None
        Size on the chambers' ceiling edges, the lines along which the top layer
        hinges on the walls and the stretch concentrates (re-entrant edges of the
        cavity); growing linearly to ``size_m`` at ``ceiling_edge_distance_m`` from them.
        None: no such refinement.
    ceiling_edge_distance_m : float
        Distance from the ceiling edges over which the size grows back.
    """

    size_m: float
    top_layer_size_m: float
    top_layer_elements: float
    chamber_region_size_m: float
    channel_size_m: float
    description: str = ""
    reference_thickness_m: float | None = None
    ceiling_edge_size_m: float | None = None
    ceiling_edge_distance_m: float = 3.0e-3

    def __post_init__(self):
        names = ("size_m", "top_layer_size_m", "top_layer_elements", "chamber_region_size_m", "channel_size_m",
                 "ceiling_edge_distance_m") + (("ceiling_edge_size_m",) if self.ceiling_edge_size_m is not None else ())
        for name in names:
            if not getattr(self, name) > 0:
                raise MeshParameterError(f"{name} must be positive (got {getattr(self, name)!r})")
        from actuator_fe.geometry import THICKNESS_RANGE_M

        ref, (lo, hi) = self.reference_thickness_m, THICKNESS_RANGE_M
        if ref is not None and not (isinstance(ref, (int, float)) and lo - 1e-12 <= ref <= hi + 1e-12):
            raise MeshParameterError(f"reference_thickness_m must be None or in [{lo / _MM:g}, {hi / _MM:g}] mm "
                                     f"(got {ref!r})")

    def parameters(self) -> dict:
        """The sizes as a plain dict (for metadata and fingerprints): no description,
        and no reference thickness when there is none (so older keys stay valid)."""
        out = {k: v for k, v in vars(self).items() if k != "description"}
        if out["reference_thickness_m"] is None:
            del out["reference_thickness_m"]
        if out["ceiling_edge_size_m"] is None:
            del out["ceiling_edge_size_m"], out["ceiling_edge_distance_m"]
        return out


def preset_family(size_m: float, top_layer_elements: float, description: str = "") -> MeshPreset:
    """A preset whose sizes all scale with ``size_m`` (top layer and chamber region
    0.75 of it, channels 0.4), the top layer capped at ``t / top_layer_elements``."""
    return MeshPreset(size_m=size_m, top_layer_size_m=0.75 * size_m, top_layer_elements=top_layer_elements,
                      chamber_region_size_m=0.75 * size_m, channel_size_m=0.4 * size_m,
                      description=description)


#: The named presets, chosen by the mesh-convergence study of docs/fe-convergence.md:
#: the pressure at fixed volume is most sensitive to the chambers' ceiling edges (the
#: re-entrant edges along which the top layer hinges on the walls, where the stretch
#: concentrates) and the top layer, then to the chamber region, hardly to the Elite
#: layer or the channels. ``library`` (the shipped library's, since the twenty-sixth
#: session) refines the top layer to t / 1.5, the chamber walls to 2.5 mm and the
#: ceiling edges to 0.75 mm on a 4 mm background; it meshes t = 2.75 mm and maps that
#: mesh onto every thickness: one topology, so P and K are smooth in t (meshing each t
#: on its own, ``library-remeshed``, makes K jump by up to 3 % of its range between
#: neighbours), and the edge elements are stretched at most 1.45x (at 4 mm). It is
#: within 1.31 % of ``finer`` at both ends of the range with 67606 dofs.
#: ``library-plain`` (the shipped library's preset until the twenty-fifth session, then
#: named ``library``) has no edge refinement and meshes t = 1.5 mm, so at 4 mm its edge
#: elements are stretched 2.67x: +3.65 % (1.5 mm) and +3.59 % (4 mm) above ``finer`` in
#: pressure at dV = 10, with 52579 dofs. ``library-edges`` refines the edges to 0.5 mm,
#: meshed at 1.5 mm: within 2 % too (+0.93 % and +1.92 %), but its curves reach the 0.98
#: Gent check at the edges sooner (t = 4 mm at dV = 16.4, K = 0.80); stopped at the lock
#: itself (``--gent-stop 1.0``) they reach K >= 1 again, at 3.6x the build time of
#: ``library-plain``'s (65.1 against 18.0 min): ``library/actuators-edges.h5``
#: (twenty-fourth session). ``fine`` and ``finer`` refine the edges too (references of
#: the study); the ``*-unrefined`` ones are those of the first ten sessions, to reproduce
#: older tables.
_LIBRARY_SIZES = dict(size_m=4.0e-3, top_layer_size_m=3.0e-3, top_layer_elements=1.5,
                      chamber_region_size_m=2.5e-3, channel_size_m=1.6e-3)
PRESETS: dict[str, MeshPreset] = {
    "coarse": preset_family(6.0e-3, 1.0, "CI tests and quick looks (the committed meshes)"),
    "library": MeshPreset(**_LIBRARY_SIZES, ceiling_edge_size_m=0.75e-3, reference_thickness_m=2.75e-3,
                          description="the shipped library: library sizes with 0.75 mm on the chambers' ceiling "
                                      "edges at t = 2.75 mm, mapped onto every t"),
    "library-plain": MeshPreset(**_LIBRARY_SIZES, reference_thickness_m=1.5e-3,
                                description="library sizes without edge refinement at t = 1.5 mm, mapped onto "
                                            "every t (the shipped library's until the twenty-fifth session)"),
    "library-edges": MeshPreset(**_LIBRARY_SIZES, ceiling_edge_size_m=0.5e-3, reference_thickness_m=1.5e-3,
                                description="library-plain, with 0.5 mm on the chambers' ceiling edges"),
    "library-remeshed": MeshPreset(**_LIBRARY_SIZES, description="library sizes, each thickness meshed on its own"),
    "fine": dataclasses.replace(preset_family(3.0e-3, 1.5, "mesh-convergence studies"), ceiling_edge_size_m=0.4e-3),
    "finer": dataclasses.replace(preset_family(2.0e-3, 2.0, "mesh-convergence reference"),
                                 ceiling_edge_size_m=0.35e-3),
    "fine-unrefined": preset_family(3.0e-3, 1.5, "the fine preset of sessions 1-10"),
    "finer-unrefined": preset_family(2.0e-3, 2.0, "the finer preset of sessions 1-10"),
}

def get_preset(preset: str | MeshPreset) -> MeshPreset:
    """The `MeshPreset` of a name in `PRESETS` (or the preset itself)."""
    if isinstance(preset, MeshPreset):
        return preset
    try:
        return PRESETS[preset]
    except (KeyError, TypeError):
        raise MeshParameterError(f"preset must be one of {', '.join(PRESETS)} (got {preset!r})") from None
