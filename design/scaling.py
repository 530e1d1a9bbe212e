"""Maps between the design variables and the unit cube CMA-ES searches (Eqs. S58-S61).

The paper maps every variable linearly onto [0, 1]. The tube resistance xi spans three
orders of magnitude (31.4 ... 62863), so a linear map crowds every useful tube (xi of
order 10^2) into the first percent of the interval; `VariableMap` therefore also offers a
logarithmic map, u = ln(x / lower) / ln(upper / lower). Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: The paper's bounds (after Eq. S61). xi and P_input, T_input are normalised [1];
#: thickness in mm.
XI_BOUNDS = (31.4, 62863.0)
THICKNESS_BOUNDS_MM = (1.5, 4.0)
P_INPUT_BOUNDS = (0.0, 25.0)
T_INPUT_BOUNDS = (0.0, 0.25)
#: Tube-length bounds of the physical mode [cm]: the Poiseuille lengths of the xi bounds
#: for the paper's tube, R = 0.381 mm (L = 2.98309e15 R^4 / xi: 0.1 ... 200 cm).
LENGTH_BOUNDS_CM = (0.1, 200.0)

MAP_KINDS = ("linear", "log")


class ScalingError(ValueError):
    """Inconsistent variable bounds or map."""


@dataclass(frozen=True, kw_only=True)
class VariableMap:
    """Map of one variable's interval [lower, upper] onto [0, 1].

    Attributes
    ----------
    lower, upper : float
        Bounds in the variable's own units, lower < upper.
    kind : {'linear', 'log'}
        ``'log'`` needs lower > 0.
    """

    lower: float
    upper: float
    kind: str = "linear"

    def __post_init__(self):
        if not (np.isfinite(self.lower) and np.isfinite(self.upper) and self.lower < self.upper):
            raise ScalingError(f"bounds must be finite with lower < upper, got [{self.lower}, {self.upper}]")
        if self.kind not in MAP_KINDS:
            raise ScalingError(f"map kind must be one of {MAP_KINDS}, got {self.kind!r}")
        if self.kind == "log" and self.lower <= 0:
            raise ScalingError(f"a logarithmic map needs lower > 0, got {self.lower}")

    def to_unit(self, x):
        """Variable values -> [0, 1] coordinates (same shape)."""
        x = np.asarray(x, dtype=float)
        if self.kind == "log":
            return np.log(x / self.lower) / np.log(self.upper / self.lower)
        return (x - self.lower) / (self.upper - self.lower)

    def from_unit(self, u):
        """[0, 1] coordinates -> variable values (same shape)."""
        u = np.asarray(u, dtype=float)
        if self.kind == "log":
            return self.lower * (self.upper / self.lower) ** u
        return self.lower + u * (self.upper - self.lower)


@dataclass(frozen=True, kw_only=True)
class Block:
    """A named group of variables sharing one map, e.g. the n_tube resistances."""

    name: str
    size: int
    map: VariableMap

    def __post_init__(self):
        if self.size < 1:
            raise ScalingError(f"block {self.name!r} needs size >= 1, got {self.size}")


@dataclass(frozen=True, kw_only=True)
class DesignSpace:
    """The concatenated design vector: blocks in order, each mapped onto [0, 1].

    Attributes
    ----------
    blocks : tuple of Block
    """

    blocks: tuple[Block, ...]
    _slices: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            raise ScalingError(f"block names must be unique, got {names}")
        slices, start = {}, 0
        for b in self.blocks:
            slices[b.name] = slice(start, start + b.size)
            start += b.size
        object.__setattr__(self, "_slices", slices)

    @property
    def n_var(self) -> int:
        return sum(b.size for b in self.blocks)

    @property
    def labels(self) -> list[str]:
        """One label per coordinate, e.g. ``xi_1``, ``P_input``."""
        out = []
        for b in self.blocks:
            out += [b.name] if b.size == 1 else [f"{b.name}_{k + 1}" for k in range(b.size)]
        return out

    def block(self, name: str) -> Block:
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(name)

    def has(self, name: str) -> bool:
        return name in self._slices

    def from_unit(self, U) -> dict[str, np.ndarray]:
        """Unit-cube points -> variables.

        Parameters
        ----------
        U : ndarray, shape (n, n_var)

        Returns
        -------
        dict
            Block name -> ndarray, shape (n, size), in the block's units.
        """
        U = np.atleast_2d(np.asarray(U, dtype=float))
        if U.shape[1] != self.n_var:
            raise ScalingError(f"U must have {self.n_var} columns, got {U.shape[1]}")
        return {b.name: b.map.from_unit(U[:, self._slices[b.name]]) for b in self.blocks}

    def to_unit(self, values: dict) -> np.ndarray:
        """Variables (block name -> array broadcastable to (n, size)) -> shape (n, n_var)."""
        cols = []
        n = max(np.atleast_2d(np.asarray(values[b.name], dtype=float)).shape[0] for b in self.blocks)
        for b in self.blocks:
            v = np.atleast_2d(np.asarray(values[b.name], dtype=float))
            cols.append(np.broadcast_to(b.map.to_unit(v), (n, b.size)))
        return np.concatenate(cols, axis=1)

    def in_bounds(self, U) -> np.ndarray:
        """Boolean mask, shape (n,): rows of U inside [0, 1]^n_var."""
        U = np.atleast_2d(np.asarray(U, dtype=float))
        return np.all((U >= 0.0) & (U <= 1.0), axis=1)
