"""Target files: what each actuator should do, and how to search for it (TOML).

A target names, per actuator, the peak curvature K*_i and its time T*_i (normalised:
K = kappa / kappa_ref, T = t / t_max with t_max = 25 s), the actuators' top-layer
thicknesses (fixed, or ``thickness = "free"`` to optimise them too) and, optionally, the
search settings. One response per file, or two for the multi-objective problem::

    name = "fig5a"
    thickness_mm = [4.0, 2.9, 2.1, 1.5]    # or: thickness = "free"
    K_max = [1.0, 1.0, 1.0, 1.0]
    T_max = [0.1, 0.3, 0.5, 0.7]
    # optional:
    seed = 1
    population = 50
    max_generations = 200     # default: 200, or 10 per design variable where that is more
    sigma0 = 0.4
    restarts = 2              # fresh CMA-ES starts after an early stop, same budget
    diagonal_generations = 0  # default: 100 from 20 design variables on, else 0
    mode = "paper"            # or "physical": the variables are tube lengths
    tube_law = "minor-loss"   # physical law ("minor-loss", "minor-loss-printed" or "poiseuille")
    tube_radius_mm = 0.381    # one value or one per tube
    reynolds_limit = 2300       # candidates whose tubes' peak Re exceed this are infeasible
    tau_weight = 0.25         # w in Z = sum(d_i + w tau_i) (the paper's 1/4)
    topology = "chain"        # or, per actuator, the node its tube comes from (a tree):
                              # ["source", "a1", "a2", "source", "a4", "a5"]
    xi_map = "log"            # or "linear" (the paper's)
    [bounds]                  # any of: xi, thickness_mm, P_input, T_input, length_cm
    xi = [31.4, 62863]

Multi-objective (two targets over the same tubes, one input pulse each)::

    name = "fig6"
    thickness_mm = [4.0, 2.9, 2.1, 1.5]
    alpha = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
    [[responses]]
    K_max = [1.0, 0.8, 0.6, 0.4]
    T_max = [0.1, 0.3, 0.5, 0.7]
    [[responses]]
    K_max = [0.1, 0.4, 0.7, 1.0]
    T_max = [0.1, 0.3, 0.5, 0.7]

Actuators are named ``a1 ... aN`` in the order of K_max. Tube i feeds actuator i: from the
source or from another actuator, and every actuator must be reached from the source, so
every network here is a tree with one tube per actuator. The paper's chain is
``["source", "a1", ..., "a{N-1}"]``; parallel chains (branches from the source) let long
sequences start each branch at its own delay.

This module reads and validates; it never touches the library (the library-dependent
checks, a thickness or curvature outside its range, are in `design.evaluate`).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from design.objective import TAU_WEIGHT
from design.scaling import (LENGTH_BOUNDS_CM, MAP_KINDS, P_INPUT_BOUNDS, T_INPUT_BOUNDS,
                            THICKNESS_BOUNDS_MM, XI_BOUNDS, ScalingError, VariableMap)
from actuator_fe.constants import G_PA
from network.system import MAX_PRESSURE_KPA, MAX_RADIUS_MM
from network.tube_laws import PHYSICAL_LAWS

#: Default tube inner radius [mm]: 0.03 in ID PEEK (SPEC.md section 5).
DEFAULT_TUBE_RADIUS_MM = 0.381
#: Longest target name: it names the results folder (most file systems allow 255 bytes).
MAX_NAME_LENGTH = 100
MODES = ("paper", "physical")
#: Default stop: at most this many generations, or GENERATIONS_PER_VARIABLE per design
#: variable where that is more. Planted-design recoveries on parallel chains
#: (bench/bench_design_scaling.py, twentieth session) came within 1 % of their final Z
#: at generation 136 with 22 variables and 325 with 42, so a flat 200 cut large
#: networks short; the shipped targets (at most 10 variables) keep 200.
DEFAULT_MAX_GENERATIONS = 200
GENERATIONS_PER_VARIABLE = 10
#: From DIAGONAL_FROM_VARIABLES design variables on, each CMA-ES run starts with
#: DIAGONAL_GENERATIONS generations of a diagonal covariance (pycma's CMA_diagonal),
#: whose learning rates are about n times the full matrix's (sep-CMA-ES). Measured on
#: planted-design recoveries (400 generations, twentieth session), generation within
#: 1 % of the final Z and the final Z, full / diagonal first: 20 actuators in 4 chains
#: (22 variables) 136 / 100, 2.8686 / 2.8685; 40 in 4 chains (42) 325 / 190, 8.5820 /
#: 8.5067. Below, the full matrix wins: after 100 diagonal generations 4 actuators (6
#: variables) were at Z = 0.668 and 10 (12) at 2.538, where the full one had come within
#: 1 % of 0.5878 and 2.3246 by generations 34 and 94.
DIAGONAL_FROM_VARIABLES = 20
DIAGONAL_GENERATIONS = 100
#: Fresh CMA-ES starts after an early stop, within max_generations. The paper runs once;
#: on the synthetic library one run of two random-design recoveries stopped in a local
#: optimum (Z 1.22 against 0.20 reachable) and fig6's alpha = 1 ended at Z1 = 3.02 where
#: alpha = 0.7 reached 1.54; with 2 restarts both recoveries got every d_i <= 0.004.
DEFAULT_RESTARTS = 2
#: Largest target curvature accepted before the library is consulted [1].
K_TARGET_LIMIT = 5.0
DEFAULT_ALPHAS = tuple(np.round(np.linspace(0.0, 1.0, 11), 10))

_TOP_KEYS = {"name", "description", "thickness_mm", "thickness", "K_max", "T_max",
             "responses", "alpha", "seed", "population", "max_generations", "sigma0", "restarts",
             "diagonal_generations",
             "mode", "tube_law", "tube_radius_mm", "xi_map", "bounds", "topology", "reynolds_limit",
             "tau_weight"}
_RESPONSE_KEYS = {"name", "K_max", "T_max"}
_BOUND_KEYS = {"xi", "thickness_mm", "P_input", "T_input", "length_cm"}
#: Widest bounds accepted for the tube variables: 1 km of tube, xi up to 1e9 (beyond,
#: the flow is numerically nil or the tube law's arithmetic overflows).
_BOUND_LIMITS = {"length_cm": (0.0, 1e5), "xi": (0.0, 1e9)}
#: Largest CMA-ES population (each generation is one batch of this many simulations).
MAX_POPULATION = 10000
_DEFAULT_BOUNDS = {"xi": XI_BOUNDS, "thickness_mm": THICKNESS_BOUNDS_MM,
                   "P_input": P_INPUT_BOUNDS, "T_input": T_INPUT_BOUNDS,
                   "length_cm": LENGTH_BOUNDS_CM}


class TargetError(ValueError):
    """A target file is malformed; the message names the file, the key and the rule."""


@dataclass(frozen=True, kw_only=True)
class ResponseTarget:
    """One target response: a peak (K*_i, T*_i) per actuator.

    Attributes
    ----------
    K_max : ndarray, shape (n_act,)
        Target peak curvatures, normalised by kappa_ref [1], in (0, K_TARGET_LIMIT].
    T_max : ndarray, shape (n_act,)
        Target peak times, normalised by t_max [1], in (0, 1).
    label : str
    """

    K_max: np.ndarray
    T_max: np.ndarray
    label: str = ""

    def __post_init__(self):
        K = np.asarray(self.K_max, dtype=float)
        T = np.asarray(self.T_max, dtype=float)
        if K.ndim != 1 or K.size < 1:
            raise TargetError("K_max must be a non-empty list of numbers")
        if T.shape != K.shape:
            raise TargetError(f"T_max has {T.size} entries but K_max has {K.size}")
        if not np.all(np.isfinite(K)) or np.any(K <= 0) or np.any(K > K_TARGET_LIMIT):
            raise TargetError(f"K_max entries must lie in (0, {K_TARGET_LIMIT:g}], got {K.tolist()}")
        if not np.all(np.isfinite(T)) or np.any(T <= 0) or np.any(T >= 1):
            raise TargetError(f"T_max entries must lie in (0, 1) (normalised time), got {T.tolist()}")
        object.__setattr__(self, "K_max", K)
        object.__setattr__(self, "T_max", T)

    @property
    def n_act(self) -> int:
        return self.K_max.size


@dataclass(frozen=True, kw_only=True)
class Target:
    """A validated design problem.

    Attributes
    ----------
    name : str
        Used for the results folder; letters, digits, ``-``, ``_``, ``.``.
    responses : tuple of ResponseTarget
        One (single objective) or two (Z = alpha Z1 + (1 - alpha) Z2).
    thickness_mm : ndarray, shape (n_act,) or None
        Fixed top-layer thicknesses [mm]; None when they are design variables.
    alpha : tuple of float
        Weights of the multi-objective sweep (empty for one response).
    seed : int
    population : int
    max_generations : int or None
        Generation budget of the run (all restarts together); None: the default,
        `generation_budget`.
    restarts : int
        New starts after a run stops early (see `design.optimiser.OptimiserSettings`).
    diagonal_generations : int or None
        Generations of each run with a diagonal covariance first; None: the default,
        `diagonal_phase`.
    sigma0 : float
        Initial CMA-ES step size in the unit cube.
    mode : {'paper', 'physical'}
        'paper': variables xi (constant tube resistance, tube law 'xi'); 'physical':
        variables tube lengths, simulated with ``tube_law``.
    tube_law : {'minor-loss', 'minor-loss-printed', 'poiseuille'}
        Physical tube law (the optimisation law in physical mode, the re-simulation law
        in paper mode); 'minor-loss-printed' is the paper's Eq. S20 as printed (R for D,
        `network.tube_laws`).
    tube_radius_mm : ndarray, shape (n_tube,)
        Tube inner radii [mm].
    topology : tuple of str
        Per actuator, the node its tube comes from: ``"source"`` or ``"a<k>"`` (the k-th
        actuator, 1-based); empty for the paper's chain (see `network_topology`).
    xi_map : {'log', 'linear'}
        Map of xi (paper mode) or tube length (physical mode) onto [0, 1].
    bounds : dict
        Variable name -> (lower, upper), see `_DEFAULT_BOUNDS`.
    reynolds_limit : float or None
        A constraint: candidates whose peak Reynolds number in any tube exceeds it are
        infeasible (2300 keeps every tube in the laminar range of the tube laws); None
        (default): no constraint, the paper's problem.
    tau_weight : float
        w in Z = sum_i (d_i + w tau_i), >= 0; the paper's 1/4 by default. Smaller values
        favour reaching the targets' points over deflating soon after them (the paper:
        "w -> 0 expresses a bias towards solutions that just minimize d").
    source : str
        Where the target came from (a path or ``shipped:<name>``).
    """

    name: str
    responses: tuple[ResponseTarget, ...]
    thickness_mm: np.ndarray | None = None
    alpha: tuple[float, ...] = ()
    seed: int = 1
    population: int = 50
    max_generations: int | None = None
    restarts: int = DEFAULT_RESTARTS
    diagonal_generations: int | None = None
    sigma0: float = 0.4
    mode: str = "paper"
    tube_law: str = "minor-loss"
    tube_radius_mm: np.ndarray = field(default_factory=lambda: np.array([DEFAULT_TUBE_RADIUS_MM]))
    topology: tuple[str, ...] = ()
    xi_map: str = "log"
    bounds: dict = field(default_factory=lambda: dict(_DEFAULT_BOUNDS))
    reynolds_limit: float | None = None
    tau_weight: float = TAU_WEIGHT
    source: str = ""

    def __post_init__(self):
        if not self.name or not all(c.isalnum() or c in "-_." for c in self.name) or self.name.startswith("."):
            raise TargetError(f"name must be letters, digits, '-', '_' or '.', not starting with '.' "
                              f"(it names the results folder), got {self.name!r}")
        if len(self.name) > MAX_NAME_LENGTH:  # a folder name, with room for the run's files
            raise TargetError(f"name must be at most {MAX_NAME_LENGTH} characters (it names the results "
                              f"folder), got {len(self.name)}")
        if len(self.responses) not in (1, 2):
            raise TargetError(f"a target has one response or two (multi-objective), got {len(self.responses)}")
        n = self.responses[0].n_act
        for r in self.responses[1:]:
            if r.n_act != n:
                raise TargetError(f"both responses need the same number of actuators, got {n} and {r.n_act}")
        if self.thickness_mm is not None:
            t = np.asarray(self.thickness_mm, dtype=float)
            if t.shape != (n,):
                raise TargetError(f"thickness_mm has {t.size} entries but K_max has {n}")
            if not np.all(np.isfinite(t)) or np.any(t <= 0):
                raise TargetError(f"thickness_mm entries must be positive, got {t.tolist()}")
            object.__setattr__(self, "thickness_mm", t)
        if len(self.responses) == 2:
            a = tuple(float(v) for v in (self.alpha or DEFAULT_ALPHAS))
            if not all(0.0 <= v <= 1.0 for v in a) or len(set(a)) != len(a):
                raise TargetError(f"alpha values must be distinct and lie in [0, 1], got {list(a)}")
            object.__setattr__(self, "alpha", a)
        elif self.alpha:
            raise TargetError("alpha is only for two responses ([[responses]] twice)")
        for key, lo, ok in (("seed", 0, isinstance(self.seed, int)),
                            ("population", 4, isinstance(self.population, int)),
                            ("max_generations", 1, isinstance(self.max_generations, int)),
                            ("restarts", 0, isinstance(self.restarts, int)),
                            ("diagonal_generations", 0, isinstance(self.diagonal_generations, int))):
            if key in ("max_generations", "diagonal_generations") and getattr(self, key) is None:
                continue
            if not ok or isinstance(getattr(self, key), bool) or getattr(self, key) < lo:
                raise TargetError(f"{key} must be an integer >= {lo}, got {getattr(self, key)!r}")
        if self.population > MAX_POPULATION:
            raise TargetError(f"population must be at most {MAX_POPULATION} (one batch of simulations "
                              f"per generation), got {self.population}")
        if self.diagonal_generations == 1:
            raise TargetError("diagonal_generations must be 0 or >= 2 (pycma refuses 1)")
        if not (_is_number(self.sigma0) and 0 < self.sigma0 <= 1):
            raise TargetError(f"sigma0 must lie in (0, 1], got {self.sigma0!r}")
        if self.mode not in MODES:
            raise TargetError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.tube_law not in PHYSICAL_LAWS:
            raise TargetError(f"tube_law must be one of {PHYSICAL_LAWS}, got {self.tube_law!r}")
        if self.xi_map not in MAP_KINDS:
            raise TargetError(f"xi_map must be one of {MAP_KINDS}, got {self.xi_map!r}")
        r_max = self.reynolds_limit
        if r_max is not None:
            if not (_is_number(r_max) and math.isfinite(r_max) and r_max > 0):
                raise TargetError(f"reynolds_limit must be a positive number, got {r_max!r}")
            object.__setattr__(self, "reynolds_limit", float(r_max))  # 2300 and 2300.0: one key
        if not (_is_number(self.tau_weight) and math.isfinite(self.tau_weight) and self.tau_weight >= 0):
            raise TargetError(f"tau_weight must be a number >= 0, got {self.tau_weight!r}")
        object.__setattr__(self, "tau_weight", float(self.tau_weight))
        r = np.atleast_1d(np.asarray(self.tube_radius_mm, dtype=float))
        if r.size == 1:
            r = np.full(n, r[0])
        if r.shape != (n,) or not np.all(np.isfinite(r)) or np.any(r <= 0) or np.any(r > MAX_RADIUS_MM):
            given = np.asarray(self.tube_radius_mm)
            raise TargetError(f"tube_radius_mm must be one value in (0, {MAX_RADIUS_MM:g}] or {n} (one per tube), "
                              f"got {given.item() if given.size == 1 else given.tolist()}")
        object.__setattr__(self, "tube_radius_mm", r)
        object.__setattr__(self, "topology", _checked_topology(self.topology, n))
        b = dict(_DEFAULT_BOUNDS)
        for key, val in dict(self.bounds).items():
            if key not in _BOUND_KEYS:
                raise TargetError(f"unknown bounds key {key!r}; known: {sorted(_BOUND_KEYS)}"
                                  f"{_below_header(key, '[bounds]')}")
            try:
                if not (isinstance(val, (list, tuple)) and all(_is_number(v) for v in val)):
                    raise TypeError("not a list of numbers")
                lo, hi = (float(v) for v in val)
                VariableMap(lower=lo, upper=hi,
                            kind=self.xi_map if key in ("xi", "length_cm") else "linear")
            except (TypeError, ValueError, ScalingError) as exc:
                log = " (and lower > 0 for a log map)" if key in ("xi", "length_cm") else ""
                raise TargetError(f"bounds.{key} must be [lower, upper] with lower < upper{log}, "
                                  f"got {val!r}") from exc
            if key in _BOUND_LIMITS and not (_BOUND_LIMITS[key][0] <= lo and hi <= _BOUND_LIMITS[key][1]):
                raise TargetError(f"bounds.{key} must lie within {list(_BOUND_LIMITS[key])}, got {[lo, hi]}")
            b[key] = (lo, hi)
        p_max = MAX_PRESSURE_KPA * 1e3 / G_PA
        if b["P_input"][0] < 0 or b["P_input"][1] > p_max:
            raise TargetError(f"bounds.P_input must lie within [0, {p_max:.6g}] (p / G; {MAX_PRESSURE_KPA:g} kPa, "
                              f"what a system file accepts), got {list(b['P_input'])}")
        if b["T_input"][0] < 0 or b["T_input"][1] > 1:
            raise TargetError(f"bounds.T_input must lie within [0, 1] (t / t_max), got {list(b['T_input'])}")
        object.__setattr__(self, "bounds", b)
        if self.thickness_mm is not None:
            lo, hi = b["thickness_mm"]
            if np.any(self.thickness_mm < lo) or np.any(self.thickness_mm > hi):
                raise TargetError(f"thickness_mm {self.thickness_mm.tolist()} outside the design "
                                  f"range [{lo:g}, {hi:g}] mm")

    @property
    def n_act(self) -> int:
        return self.responses[0].n_act

    @property
    def n_tube(self) -> int:
        return self.n_act  # a tree: one tube into each actuator

    def network_topology(self):
        """The network's `network.graph.Topology`: tube i into actuator ``a{i+1}``."""
        from network.graph import Topology
        if not self.topology:
            return Topology.chain(self.n_act)
        names = actuator_names(self.n_act)
        return Topology(actuators=names, tubes=tuple(zip(self.topology, names)))

    @property
    def n_var(self) -> int:
        """Design variables: one per tube, one per free thickness, two per input pulse."""
        return self.n_tube + (self.n_act if self.free_thickness else 0) + 2 * len(self.responses)

    @property
    def generation_budget(self) -> int:
        """``max_generations``, or by default the larger of DEFAULT_MAX_GENERATIONS and
        GENERATIONS_PER_VARIABLE per design variable."""
        if self.max_generations is not None:
            return self.max_generations
        return max(DEFAULT_MAX_GENERATIONS, GENERATIONS_PER_VARIABLE * self.n_var)

    @property
    def diagonal_phase(self) -> int:
        """``diagonal_generations``, or by default DIAGONAL_GENERATIONS from
        DIAGONAL_FROM_VARIABLES design variables on and 0 below."""
        if self.diagonal_generations is not None:
            return self.diagonal_generations
        return DIAGONAL_GENERATIONS if self.n_var >= DIAGONAL_FROM_VARIABLES else 0

    @property
    def multi(self) -> bool:
        return len(self.responses) == 2

    @property
    def free_thickness(self) -> bool:
        return self.thickness_mm is None

    def replace(self, **changes) -> "Target":
        """A copy with some fields changed (validated again)."""
        fields = {k: getattr(self, k) for k in self.__dataclass_fields__}
        fields.update(changes)
        return Target(**fields)


def actuator_names(n: int) -> tuple[str, ...]:
    """The actuators' names in a target of n actuators: ``a1 ... a{n}``."""
    return tuple(f"a{k + 1}" for k in range(n))


def _checked_topology(topology, n: int) -> tuple[str, ...]:
    """Validate a feeding list (see `Target.topology`); the chain's comes back empty."""
    from network.graph import SOURCE, Topology, TopologyError
    if isinstance(topology, str):
        if topology != "chain":
            raise TargetError(f"topology must be \"chain\" or a list of {n} node names, got {topology!r}")
        return ()
    feeds = tuple(topology)
    if not feeds:
        return ()
    names = actuator_names(n)
    if len(feeds) != n or not all(isinstance(f, str) for f in feeds):
        raise TargetError(f"topology must list, for each of the {n} actuators, the node its tube comes "
                          f"from (\"source\" or \"a1\" ... \"a{n}\"), got {list(feeds)!r}")
    for i, f in enumerate(feeds):
        if f != SOURCE and f not in names:
            raise TargetError(f"topology: the feed of actuator a{i + 1}, {f!r}, is not \"source\" or one of a1 ... a{n}")
        if f == names[i]:
            raise TargetError(f"topology: actuator {f} cannot feed itself")
    try:
        Topology(actuators=names, tubes=tuple(zip(feeds, names)))
    except TopologyError as exc:  # a loop of feeds: those actuators never see the source
        raise TargetError(f"topology: {exc}") from exc
    chain = (SOURCE, *names[:-1])
    return () if feeds == chain else feeds


def shipped_names() -> list[str]:
    """Names of the targets shipped in ``design/targets/``."""
    folder = resources.files("design") / "targets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def resolve_target_path(spec: str) -> tuple[Path, str]:
    """A shipped name or a path -> (path, source label)."""
    path = Path(spec)
    if path.suffix == ".toml" or path.exists() or "/" in spec:
        if not path.exists():
            raise TargetError(f"target file {spec!r} does not exist")
        if not path.is_file():
            raise TargetError(f"target {spec!r} is not a file")
        return path, str(path)
    shipped = resources.files("design") / "targets" / f"{spec}.toml"
    if not shipped.is_file():
        raise TargetError(f"unknown target {spec!r}: not a file, and not a shipped name "
                          f"({', '.join(shipped_names())})")
    return Path(str(shipped)), f"shipped:{spec}"


def load_target(spec: str, overrides: dict | None = None) -> Target:
    """Read and validate a target (a shipped name or a TOML path), with ``overrides`` of
    its settings (`parse_target`).

    Raises
    ------
    TargetError
        With a one-line message naming the file and the offending key.
    """
    path, source = resolve_target_path(spec)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise TargetError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise TargetError(f"{path}: cannot be read ({exc.strerror})") from None
    try:
        return parse_target(data, source=source, default_name=path.stem, overrides=overrides)
    except TargetError as exc:
        raise TargetError(f"{path}: {exc}") from exc


def _is_number(v) -> bool:
    """An int or float of TOML, not a bool (which Python counts as an int)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _numbers(data, key):
    val = data[key]
    if not isinstance(val, list) or not all(_is_number(v) for v in val):
        raise TargetError(f"{key} must be a list of numbers, got {val!r}")
    return np.asarray(val, dtype=float)


def _below_header(key: str, header: str) -> str:
    """The hint for a top-level key found in a table: in TOML, every key after a table's
    header belongs to that table, so a setting written below [bounds] lands in it."""
    if key not in _TOP_KEYS:
        return ""
    return (f" ({key} is a top-level key: in TOML every key after a {header} header belongs to that table; "
            f"top-level keys go above it)")


def _misplaced(data: dict, *keys: str) -> str:
    """`_below_header`'s hint for the first of the missing top-level ``keys`` that sits
    in [bounds] or the last [[responses]] table, else "". A ``thickness_mm`` in
    [bounds] is that table's own key (the bounds of free thicknesses), so it gets a
    hint that says both."""
    tables = [("[bounds]", data.get("bounds"))]
    if isinstance(data.get("responses"), list) and data["responses"]:
        tables.append(("[[responses]]", data["responses"][-1]))
    for key in keys:
        for header, table in tables:
            if not (isinstance(table, dict) and key in table):
                continue
            if header == "[bounds]" and key in _BOUND_KEYS:
                return (f" ({key} under [bounds] bounds free thicknesses; the actuators' {key}, or "
                        f"thickness = \"free\", is a top-level key and goes above [bounds])")
            return _below_header(key, header)
    return ""


def parse_target(data: dict, *, source: str = "", default_name: str = "target",
                 overrides: dict | None = None) -> Target:
    """Validate a parsed TOML table into a `Target` (see the module docstring).

    ``overrides`` (field -> value, e.g. the command line's ``xi_map``) replace the
    table's settings before anything is checked, so that, e.g., bounds that only a
    linear map accepts pass with ``xi_map = "linear"`` given here."""
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise TargetError(f"unknown key(s) {sorted(unknown)}; known: {sorted(_TOP_KEYS)}")
    responses = []
    if "responses" in data:
        if "K_max" in data or "T_max" in data:
            raise TargetError("give either K_max/T_max or [[responses]], not both")
        if not isinstance(data["responses"], list):
            raise TargetError("responses must be an array of tables ([[responses]])")
        for k, r in enumerate(data["responses"]):
            if not isinstance(r, dict):
                raise TargetError("responses must be an array of tables ([[responses]])")
            bad = set(r) - _RESPONSE_KEYS
            if bad:
                raise TargetError(f"responses[{k}]: unknown key(s) {sorted(bad)}; known: {sorted(_RESPONSE_KEYS)}"
                                  f"{_below_header(min(bad & _TOP_KEYS, default=''), '[[responses]]')}")
            for key in ("K_max", "T_max"):
                if key not in r:
                    raise TargetError(f"responses[{k}]: missing {key}")
            if not isinstance(r.get("name", ""), str):
                raise TargetError(f"responses[{k}]: name must be a string, got {r['name']!r}")
            try:
                responses.append(ResponseTarget(K_max=_numbers(r, "K_max"), T_max=_numbers(r, "T_max"),
                                                label=str(r.get("name", f"target {k + 1}"))))
            except TargetError as exc:
                raise TargetError(f"responses[{k}]: {exc}") from exc
    else:
        for key in ("K_max", "T_max"):
            if key not in data:
                raise TargetError(f"missing {key}{_misplaced(data, key)}")
        responses.append(ResponseTarget(K_max=_numbers(data, "K_max"), T_max=_numbers(data, "T_max"),
                                        label="target"))
    if "thickness" in data:
        if data["thickness"] != "free":
            raise TargetError(f"thickness must be \"free\" (or give thickness_mm), got {data['thickness']!r}")
        if "thickness_mm" in data:
            raise TargetError("give either thickness_mm or thickness = \"free\", not both")
        thickness = None
    elif "thickness_mm" in data:
        thickness = _numbers(data, "thickness_mm")
    else:
        raise TargetError(f"missing thickness_mm (or thickness = \"free\")"
                          f"{_misplaced(data, 'thickness', 'thickness_mm')}")
    kwargs = {}
    for key in ("seed", "population", "max_generations", "restarts", "diagonal_generations", "sigma0", "mode",
                "tube_law", "xi_map", "reynolds_limit", "tau_weight"):
        if key in data:
            kwargs[key] = data[key]
    if "tube_radius_mm" in data:
        v = data["tube_radius_mm"]
        if isinstance(v, list):
            kwargs["tube_radius_mm"] = _numbers(data, "tube_radius_mm")
        elif _is_number(v):
            kwargs["tube_radius_mm"] = np.array([float(v)])
        else:
            raise TargetError(f"tube_radius_mm must be a number or a list of numbers, got {v!r}")
    if "bounds" in data:
        if not isinstance(data["bounds"], dict):
            raise TargetError("bounds must be a table ([bounds])")
        kwargs["bounds"] = data["bounds"]
    if "topology" in data:
        v = data["topology"]
        if not isinstance(v, (str, list)) or (isinstance(v, list) and not v):
            raise TargetError(f"topology must be \"chain\" or a list of node names, one per actuator, got {v!r}")
        kwargs["topology"] = v
    if "alpha" in data:
        kwargs["alpha"] = tuple(_numbers(data, "alpha").tolist())
        if not kwargs["alpha"]:
            raise TargetError("alpha must list at least one weight (leave it out for 0, 0.1, ..., 1)")
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise TargetError(f"name must be a string, got {name!r}")
    if not isinstance(data.get("description", ""), str):
        raise TargetError(f"description must be a string, got {data['description']!r}")
    target = Target(name=name, responses=tuple(responses), thickness_mm=thickness, source=source,
                    **{**kwargs, **(overrides or {})})
    if overrides:
        # the file's own values must hold too, not only be hidden by the command line's
        # (the map and the mode decide which bounds hold, so those two overrides stay)
        kept = {k: v for k, v in overrides.items() if k in ("xi_map", "mode")}
        try:
            Target(name=name, responses=tuple(responses), thickness_mm=thickness, source=source,
                   **{**kwargs, **kept})
        except TargetError as exc:
            raise TargetError(f"{exc} in the target file") from None
    return target
