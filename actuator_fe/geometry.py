"""The parametric PneuNet bending actuator of Table S1 (SPEC.md section 2), in SI units.

Pure geometry, no mesher: every length of the actuator follows from the top-layer
thickness t. Coordinates: x along the length (clamped end face at x = 0), y across the
width (symmetry plane y = 0; the half model is y >= 0), z up (bottom face at z = 0).

Layers from the bottom: the Elite Double layer z in [0, 2t] over the full footprint,
then Ecoflex up to the top, z = h + 3t. The closed cavity is the 8 chambers
(z in [2t, 2t + h]) and the 7 channels joining neighbouring chambers, d_c long, 3 mm
wide and h/4 high, on the chamber floor z = 2t and centred at y = 0. The chamber floor
is the Elite/Ecoflex interface. The end walls are t_w + d_c thick in x (the end wall
t_w plus one d_c, SPEC.md's chamber x-ranges), the side walls t_w in y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_MM = 1e-3
THICKNESS_RANGE_M = (1.5e-3, 4.0e-3)  # the design range of the top layer [m]
_TOL_M = 1e-12  # slack on range checks for values given as e.g. 2.9e-3 or 0.0029


class GeometryError(ValueError):
    """An actuator parameter is out of range; the message names it."""


@dataclass(frozen=True, kw_only=True)
class Box:
    """An axis-aligned box [m]: ``lo`` and ``hi`` corners, each (x, y, z)."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    @property
    def size(self) -> tuple[float, float, float]:
        """Edge lengths (dx, dy, dz) [m]."""
        return tuple(b - a for a, b in zip(self.lo, self.hi))

    @property
    def volume(self) -> float:
        """Volume [m^3]."""
        dx, dy, dz = self.size
        return dx * dy * dz

    def clip_y(self, y_min: float) -> Box:
        """The part with y >= y_min (the half model for y_min = 0)."""
        return Box(lo=(self.lo[0], max(self.lo[1], y_min), self.lo[2]), hi=self.hi)


@dataclass(frozen=True, kw_only=True)
class ActuatorGeometry:
    """Dimensions of the PneuNet actuator for a top-layer thickness (Table S1).

    Parameters
    ----------
    thickness_m : float
        Top-layer thickness t [m], in [1.5, 4.0] mm; the design variable.
    length_m : float
        Actuator length l [m] (75 mm).
    n_chambers : int
        Number of chambers n (8).
    chamber_height_m : float
        Chamber height h [m] (7.5 mm).
    chamber_width_m : float
        Chamber width w_c [m] (16.5 mm).
    gap_m : float
        Solid between neighbouring chambers d_c [m] (3.0 mm); also the channel length.
    channel_width_m : float
        Width w_t of the channels [m] (3.0 mm); their height is h / 4.
    ceiling_fillet_m : float
        Radius r of the rounded ceiling edges [m]: the four edges of each chamber's
        ceiling (where the top layer meets the walls) are filleted with radius r, and
        where two meet the two fillets are mitred. 0 (default): SPEC.md's sharp box
        edges. Not in Table S1; a moulded chamber has some radius there, and a sharp
        re-entrant edge concentrates the stretch where the mesh converges slowest.

    Raises
    ------
    GeometryError
        If ``thickness_m`` is outside [1.5, 4.0] mm or a derived length is not positive.
    """

    thickness_m: float
    length_m: float = 75.0 * _MM
    n_chambers: int = 8
    chamber_height_m: float = 7.5 * _MM
    chamber_width_m: float = 16.5 * _MM
    gap_m: float = 3.0 * _MM
    channel_width_m: float = 3.0 * _MM
    ceiling_fillet_m: float = 0.0

    def __post_init__(self):
        t = self.thickness_m
        lo, hi = THICKNESS_RANGE_M
        if not isinstance(t, (int, float, np.floating)) or not np.isfinite(t):
            raise GeometryError(f"thickness_m must be a finite number in metres (got {t!r})")
        if not (lo - _TOL_M <= t <= hi + _TOL_M):
            raise GeometryError(
                f"thickness_m must be in [{lo / _MM:g}, {hi / _MM:g}] mm (got {t / _MM:g} mm)")
        if int(self.n_chambers) != self.n_chambers or self.n_chambers < 1:
            raise GeometryError(f"n_chambers must be a positive integer (got {self.n_chambers!r})")
        for name in ("length_m", "chamber_height_m", "chamber_width_m", "gap_m", "channel_width_m"):
            if not getattr(self, name) > 0:
                raise GeometryError(f"{name} must be positive (got {getattr(self, name)!r})")
        if self.channel_width_m >= self.chamber_width_m:
            raise GeometryError("channel_width_m must be smaller than chamber_width_m")
        if not self.chamber_length_m > 0:
            raise GeometryError(
                f"chamber length [l - 2 t_w - (n + 1) d_c] / n must be positive (got {self.chamber_length_m!r} m)")
        r = self.ceiling_fillet_m
        r_max = min(self.chamber_length_m / 2, (self.chamber_width_m - self.channel_width_m) / 2,
                    self.chamber_height_m - self.channel_height_m)
        if not (isinstance(r, (int, float, np.floating)) and np.isfinite(r) and 0 <= r < r_max):
            raise GeometryError(f"ceiling_fillet_m must be in [0, {r_max / _MM:g}) mm "
                                f"(half the chamber length, clear of the channels; got {r!r} m)")

    # --- derived lengths (SPEC.md section 2) ---------------------------------------
    @property
    def wall_thickness_m(self) -> float:
        """Side and end walls t_w = 2t [m]."""
        return 2.0 * self.thickness_m

    @property
    def bottom_thickness_m(self) -> float:
        """Elite Double bottom layer t_b = 2t [m]."""
        return 2.0 * self.thickness_m

    @property
    def width_m(self) -> float:
        """Total width w = w_c + 2 t_w = 16.5 mm + 4t [m]."""
        return self.chamber_width_m + 2.0 * self.wall_thickness_m

    @property
    def height_m(self) -> float:
        """Total height h + 3t (bottom 2t, chamber h, top t) [m]."""
        return self.chamber_height_m + 3.0 * self.thickness_m

    @property
    def chamber_length_m(self) -> float:
        """Chamber length l_c = [l - 2 t_w - (n + 1) d_c] / n [m]."""
        n = self.n_chambers
        return (self.length_m - 2.0 * self.wall_thickness_m - (n + 1) * self.gap_m) / n

    @property
    def channel_height_m(self) -> float:
        """Channel height h_t = h / 4 [m]."""
        return self.chamber_height_m / 4.0

    @property
    def chamber_floor_z_m(self) -> float:
        """z of the chamber floor, the Elite/Ecoflex interface, 2t [m]."""
        return self.bottom_thickness_m

    @property
    def chamber_ceiling_z_m(self) -> float:
        """z of the chamber ceiling, 2t + h, below the top layer [m]."""
        return self.bottom_thickness_m + self.chamber_height_m

    def chamber_x_ranges(self) -> np.ndarray:
        """x-range of every chamber, shape (n, 2) [m]: start t_w + d_c + k (l_c + d_c)."""
        k = np.arange(self.n_chambers)
        start = self.wall_thickness_m + self.gap_m + k * (self.chamber_length_m + self.gap_m)
        return np.column_stack([start, start + self.chamber_length_m])

    def channel_x_ranges(self) -> np.ndarray:
        """x-range of every channel, shape (n - 1, 2) [m]: from the end of chamber k to
        the start of chamber k + 1 (taken from the same numbers, so the boxes touch)."""
        xr = self.chamber_x_ranges()
        return np.column_stack([xr[:-1, 1], xr[1:, 0]])

    # --- boxes -----------------------------------------------------------------------
    def _y_min(self, half: bool) -> float:
        return 0.0 if half else -self.width_m / 2

    def elite_box(self, half: bool = True) -> Box:
        """The Elite Double layer, z in [0, 2t] over the footprint [m]."""
        return Box(lo=(0.0, self._y_min(half), 0.0),
                   hi=(self.length_m, self.width_m / 2, self.bottom_thickness_m))

    def ecoflex_box(self, half: bool = True) -> Box:
        """The box holding the Ecoflex part (before the cavity is cut), z in [2t, h + 3t] [m]."""
        return Box(lo=(0.0, self._y_min(half), self.bottom_thickness_m),
                   hi=(self.length_m, self.width_m / 2, self.height_m))

    def outer_box(self, half: bool = True) -> Box:
        """The whole actuator's bounding box [m]."""
        return Box(lo=(0.0, self._y_min(half), 0.0), hi=(self.length_m, self.width_m / 2, self.height_m))

    def chamber_boxes(self, half: bool = True) -> list[Box]:
        """The chambers, each l_c x w_c x h, centred at y = 0 [m]."""
        z0, z1, wc = self.chamber_floor_z_m, self.chamber_ceiling_z_m, self.chamber_width_m
        return [Box(lo=(a, -wc / 2, z0), hi=(b, wc / 2, z1)).clip_y(self._y_min(half))
                for a, b in self.chamber_x_ranges()]

    def channel_boxes(self, half: bool = True) -> list[Box]:
        """The channels, d_c x w_t x h/4 on the chamber floor, centred at y = 0 [m]."""
        z0, wt = self.chamber_floor_z_m, self.channel_width_m
        return [Box(lo=(a, -wt / 2, z0), hi=(b, wt / 2, z0 + self.channel_height_m)).clip_y(self._y_min(half))
                for a, b in self.channel_x_ranges()]

    def cavity_boxes(self, half: bool = True) -> list[Box]:
        """Chambers then channels: their union is the closed cavity [m]."""
        return self.chamber_boxes(half) + self.channel_boxes(half)

    # --- volumes ---------------------------------------------------------------------
    def cavity_volume(self, half: bool = False) -> float:
        """Exact cavity volume [m^3]: n l_c w_c h + (n - 1) d_c w_t h/4 (full model)
        less the fillets (`fillet_volume`); half of it for the half model.
        4078.125 mm^3 at t = 4 mm without fillets, the paper's v0."""
        n = self.n_chambers
        full = (n * self.chamber_length_m * self.chamber_width_m * self.chamber_height_m
                + (n - 1) * self.gap_m * self.channel_width_m * self.channel_height_m)
        full -= self.fillet_volume(half=False)
        return full / 2 if half else full

    def fillet_volume(self, half: bool = False) -> float:
        """Volume the ceiling fillets take from the cavity [m^3]: per chamber
        (1 - pi/4) r^2 (2 l_c + 2 w_c) along its four ceiling edges, less
        (5/3 - pi/2) r^3 at each of its four corners, counted twice there (full model).

        At a corner, at height s = z - (z_c - r) in [0, r], each fillet takes a strip
        r - sqrt(r^2 - s^2) wide from its wall, so the two overlap in a square of that
        side: integral_0^r (r - sqrt(r^2 - s^2))^2 ds = (5/3 - pi/2) r^3.
        """
        r = self.ceiling_fillet_m
        per_chamber = ((1 - np.pi / 4) * r**2 * 2 * (self.chamber_length_m + self.chamber_width_m)
                       - 4 * (5 / 3 - np.pi / 2) * r**3)
        full = self.n_chambers * per_chamber
        return full / 2 if half else full

    def elite_volume(self, half: bool = False) -> float:
        """Volume of the Elite Double layer [m^3]."""
        return self.elite_box(half).volume

    def ecoflex_volume(self, half: bool = False) -> float:
        """Volume of the Ecoflex part: its box minus the cavity [m^3]."""
        return self.ecoflex_box(half).volume - self.cavity_volume(half)

    def describe(self) -> dict[str, float]:
        """The main dimensions, for mesh and library metadata [m, m^3]."""
        return {"thickness_m": self.thickness_m, "length_m": self.length_m,
                "width_m": self.width_m, "height_m": self.height_m,
                "wall_thickness_m": self.wall_thickness_m,
                "bottom_thickness_m": self.bottom_thickness_m,
                "chamber_length_m": self.chamber_length_m,
                "chamber_width_m": self.chamber_width_m,
                "chamber_height_m": self.chamber_height_m, "gap_m": self.gap_m,
                "channel_width_m": self.channel_width_m,
                "channel_height_m": self.channel_height_m,
                "n_chambers": int(self.n_chambers),
                "ceiling_fillet_m": self.ceiling_fillet_m,
                "cavity_volume_full_m3": self.cavity_volume(half=False)}


# --- a mesh of one thickness mapped onto another ---------------------------------------
def box_breakpoints(geo: ActuatorGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distinct x, y and z coordinates of the half model's box faces [m].

    Every boundary and interface of the actuator (outer faces, the Elite/Ecoflex
    interface, the cavity's faces) lies in a plane x, y or z = one of these values.
    With ceiling fillets of radius r, x also breaks at r inside each chamber's ends:
    the fillets lie in cells whose widths do not change with t (in y and z they do not
    anyway), so `morph_points` moves them rigidly and they stay circular.
    """
    boxes = [geo.elite_box(half=True), geo.ecoflex_box(half=True), *geo.cavity_boxes(half=True)]
    axes = []
    for axis in range(3):
        values = [c for b in boxes for c in (b.lo[axis], b.hi[axis])]
        if axis == 0 and geo.ceiling_fillet_m > 0:  # the fillets' ends: mapped by translation
            r = geo.ceiling_fillet_m
            values += [c for a, b in geo.chamber_x_ranges() for c in (a + r, b - r)]
        axes.append(np.unique(np.round(values, 12)))
    return tuple(axes)


def morph_points(points: np.ndarray, source: ActuatorGeometry, target: ActuatorGeometry) -> np.ndarray:
    """Map the nodes of a half-model mesh of ``source`` onto the geometry of ``target``.

    Each coordinate is mapped on its own, piecewise linearly between the two
    geometries' `box_breakpoints`, so every box face of ``source`` lands on the same
    face of ``target`` and every facet in it stays in it: the mapped mesh fills the
    target's boxes exactly, with the source's topology. Meshes of every thickness
    mapped from one reference mesh therefore differ smoothly in t, with no jumps from
    element counts that change with t (the remeshing noise of a library in t).

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        Node coordinates of the half model (y >= 0) of ``source`` [m].
    source, target : ActuatorGeometry

    Raises
    ------
    GeometryError
        If the two geometries' breakpoints do not correspond one to one.
    """
    points = np.asarray(points, dtype=float)
    out = np.empty_like(points)
    for axis, (src, dst) in enumerate(zip(box_breakpoints(source), box_breakpoints(target))):
        if src.shape != dst.shape:  # both strictly increasing (np.unique)
            raise GeometryError(f"morph_points: the box faces along axis {axis} of the two geometries "
                                f"do not correspond ({len(src)} against {len(dst)})")
        out[:, axis] = np.interp(points[:, axis], src, dst)
    return out
