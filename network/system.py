"""One network system: topology, actuators, tubes, tube laws and input; its TOML file.

The file format is documented in ``docs/system-format.md``. This is the one module of
:mod:`network` that reads a system file.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from actuator_fe.constants import G_PA

from .fluid import AIR, T_MAX_S, Fluid
from .graph import SOURCE, Topology, TopologyError
from .schedule import PulseSchedule, ScheduleError
from .tube_laws import PAPER_MINOR_LOSSES, TUBE_LAWS, TubeLawError, tube_coefficients


class SystemFileError(ValueError):
    """A system file or system description is invalid; the message names the key."""


@dataclass(frozen=True, kw_only=True)
class System:
    """A network system ready to simulate (SI units; schedule normalised).

    Parameters
    ----------
    topology : Topology
    thickness_m : ndarray, shape (n_act,)
        Top-layer thickness of every actuator [m].
    tube_law : tuple of str, length n_tube
        Law of every tube ("xi", "poiseuille", "minor-loss" or "minor-loss-printed").
    tube_xi : ndarray, shape (n_tube,)
        Given conductance xi [-] (NaN where the law is not "xi").
    tube_length_m, tube_radius_m : ndarray, shape (n_tube,)
        Tube length and radius [m] (NaN where not given).
    schedule : PulseSchedule
        One system's input in normalised units (P = p/G, T = t/t_max).
    t_max_s : float
        Response time t_max [s].
    t_end : float
        Horizon in normalised time [-] (default 1).
    n_out : int
        Output times.
    fluid : Fluid
    inertia : bool
        Use the inertial tube law of Eq. S13 (reference path only).
    library : Path or None
        Library file; None means the shipped default.
    name : str
    source : dict
        The parsed file, echoed into results.
    """

    topology: Topology
    thickness_m: np.ndarray
    tube_law: tuple
    tube_xi: np.ndarray
    tube_length_m: np.ndarray
    tube_radius_m: np.ndarray
    schedule: PulseSchedule
    t_max_s: float = T_MAX_S
    t_end: float = 1.0
    n_out: int = 1001
    fluid: Fluid = AIR
    inertia: bool = False
    library: Path | None = None
    name: str = "system"
    source: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        n_act, n_tube = self.topology.n_act, self.topology.n_tube
        t = np.asarray(self.thickness_m, float)
        if t.shape != (n_act,) or not np.all(np.isfinite(t)) or np.any(t <= 0):
            raise SystemFileError(f"`thickness_m` must be {n_act} positive values.")
        arrays = {}
        for key in ("tube_xi", "tube_length_m", "tube_radius_m"):
            a = np.asarray(getattr(self, key), float)
            if a.shape != (n_tube,):
                raise SystemFileError(f"`{key}` must have shape ({n_tube},), got {a.shape}.")
            arrays[key] = a
        if len(self.tube_law) != n_tube or any(law not in TUBE_LAWS for law in self.tube_law):
            raise SystemFileError(f"`tube_law` must give one of {TUBE_LAWS} per tube.")
        if self.schedule.n_sys != 1:
            raise SystemFileError("a System has one input schedule (n_sys = 1).")
        for key in ("t_max_s", "t_end"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise SystemFileError(f"`{key}` must be positive, got {value!r}.")
        if int(self.n_out) < 2:
            raise SystemFileError(f"`n_out` must be >= 2, got {self.n_out!r}.")
        if self.inertia and np.any(~np.isfinite(arrays["tube_radius_m"])):
            raise SystemFileError("the inertial tube law needs `radius_mm` on every tube.")
        object.__setattr__(self, "thickness_m", t)
        object.__setattr__(self, "tube_law", tuple(self.tube_law))
        for key, value in arrays.items():
            object.__setattr__(self, key, value)
        self.coefficients()  # validates every tube's parameters for its law

    def coefficients(self):
        """Closed-form tube-law coefficients ``(xi0, beta)``, each shape (n_tube,)."""
        xi0 = np.empty(self.topology.n_tube)
        beta = np.empty(self.topology.n_tube)
        for e, law in enumerate(self.tube_law):
            try:
                a, b = tube_coefficients(law, conductance=self.tube_xi[e],
                                         length_m=self.tube_length_m[e],
                                         radius_m=self.tube_radius_m[e], fluid=self.fluid,
                                         t_max_s=self.t_max_s, losses=PAPER_MINOR_LOSSES)
            except TubeLawError as exc:
                raise SystemFileError(f"tube {self.topology.tube_names[e]!r}: {exc}") from None
            xi0[e], beta[e] = float(a), float(b)
        return xi0, beta


#: Largest input pressure accepted [kPa]: the library's pressures stay below 100 kPa, and
#: astronomically large inputs stall the reference integrator in tiny steps.
MAX_PRESSURE_KPA = 1e5
#: Widest tube accepted [mm]: the model is for narrow tubes (the paper's are 0.38 and 0.79
#: mm), and a tube of 0.1 m or more stalls the reference integrator in tiny steps.
MAX_RADIUS_MM = 10.0
#: Most output times of one simulation (each is a row of timeseries.csv).
MAX_N_OUT = 1_000_000
#: Actuator name that would collide with the input's columns in timeseries.csv.
RESERVED_INPUT_NAME = "in"
_TOP_KEYS = {"library", "name", "description", "input", "model", "actuator", "tube"}
_INPUT_KEYS = {"pressure_kPa", "duration_s", "pulse"}
_PULSE_KEYS = {"start_s", "duration_s", "pressure_kPa"}
_MODEL_KEYS = {"tube_law", "t_max_s", "t_end_s", "n_out", "inertia", "viscosity_Pa_s",
               "density_kg_m3"}
_ACTUATOR_KEYS = {"name", "thickness_mm"}
_TUBE_KEYS = {"name", "from", "to", "length_cm", "radius_mm", "xi", "law"}


def load_system(path, *, resolve_library: bool = True) -> System:
    """Read and validate a system TOML file.

    Parameters
    ----------
    path : path-like
        The system file.
    resolve_library : bool
        False: the file's ``library`` is not looked up (and ``System.library`` is None),
        for a caller that is given another library (``--library``).

    Returns
    -------
    System
        With ``library`` resolved to an existing path: relative to the file's folder
        first, then the current directory (None when the file names no library).

    Raises
    ------
    SystemFileError
        With one line naming the file, the key and the constraint.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SystemFileError(f"cannot read system file {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:  # TOML is UTF-8 (a BOM or Latin-1 bytes are not)
        raise SystemFileError(f"{path}: not a UTF-8 text file (TOML must be UTF-8): {exc.reason} "
                              f"at byte {exc.start}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SystemFileError(f"{path}: malformed TOML: {exc}") from None
    try:
        return system_from_dict(data, base=path.parent, default_name=path.stem,
                                resolve_library=resolve_library)
    except SystemFileError as exc:
        raise SystemFileError(f"{path}: {exc}") from None


def system_from_dict(data: dict, *, base: Path | None = None, default_name: str = "system",
                     resolve_library: bool = True) -> System:
    """Build a :class:`System` from the parsed TOML table (see :func:`load_system`)."""
    _keys(data, _TOP_KEYS, "top level")
    model = _table(data, "model") if "model" in data else {}  # every [model] key has a default
    _keys(model, _MODEL_KEYS, "[model]")
    t_max_s = _number(model, "t_max_s", "[model]", default=T_MAX_S)
    t_end_s = _number(model, "t_end_s", "[model]", default=t_max_s)
    n_out = model.get("n_out", 1001)
    if not isinstance(n_out, int) or isinstance(n_out, bool) or not 2 <= n_out <= MAX_N_OUT:
        raise SystemFileError(f"[model] `n_out` must be an integer in [2, {MAX_N_OUT}], got {n_out!r}.")
    if not isinstance(data.get("description", ""), str):
        raise SystemFileError(f"`description` must be a string, got {data['description']!r}.")
    default_law = model.get("tube_law", "minor-loss")
    if default_law not in TUBE_LAWS:
        raise SystemFileError(f"[model] `tube_law` must be one of {list(TUBE_LAWS)}, got {default_law!r}.")
    inertia = model.get("inertia", False)
    if not isinstance(inertia, bool):
        raise SystemFileError(f"[model] `inertia` must be true or false, got {inertia!r}.")
    fluid = Fluid(viscosity_Pa_s=_number(model, "viscosity_Pa_s", "[model]", default=AIR.viscosity_Pa_s),
                  density_kg_m3=_number(model, "density_kg_m3", "[model]", default=AIR.density_kg_m3),
                  name="air" if not ({"viscosity_Pa_s", "density_kg_m3"} & model.keys()) else "custom")

    actuators = _array_of_tables(data, "actuator")
    names, thickness = [], []
    for k, act in enumerate(actuators):
        where = f"[[actuator]] {k + 1}"
        _keys(act, _ACTUATOR_KEYS, where)
        name = act.get("name", f"a{k + 1}")
        if not isinstance(name, str) or not name:
            raise SystemFileError(f"{where}: `name` must be a non-empty string.")
        if name == RESERVED_INPUT_NAME:
            raise SystemFileError(f"{where}: the name {name!r} is reserved (the input's columns "
                                  "P_in and p_in_kPa in timeseries.csv); rename the actuator.")
        names.append(name)
        thickness.append(_number(act, "thickness_mm", f"{where} ({name})") * 1e-3)

    tubes = _array_of_tables(data, "tube")
    ends, tube_names, laws = [], [], []
    xi, length, radius = (np.full(len(tubes), np.nan) for _ in range(3))
    for k, tube in enumerate(tubes):
        tname = tube.get("name", f"t{k + 1}")
        if not isinstance(tname, str) or not tname:
            raise SystemFileError(f"[[tube]] {k + 1}: `name` must be a non-empty string, got {tname!r}.")
        if tname in tube_names:
            raise SystemFileError(f"[[tube]] {k + 1}: the name {tname!r} is already taken by another tube.")
        where = f"[[tube]] {k + 1} ({tname})"
        _keys(tube, _TUBE_KEYS, where)
        for key in ("from", "to"):
            if not isinstance(tube.get(key), str):
                raise SystemFileError(f"{where}: `{key}` must name a node ('{SOURCE}' or an actuator).")
        ends.append((tube["from"], tube["to"]))
        tube_names.append(tname)
        law = tube.get("law", default_law)
        if law not in TUBE_LAWS:
            raise SystemFileError(f"{where}: `law` must be one of {list(TUBE_LAWS)}, got {law!r}.")
        laws.append(law)
        if "radius_mm" in tube:
            radius[k] = _number(tube, "radius_mm", where) * 1e-3
            if radius[k] > MAX_RADIUS_MM * 1e-3:
                raise SystemFileError(f"{where}: `radius_mm` must be at most {MAX_RADIUS_MM:g} (a narrow tube; "
                                      f"the actuators' channels are 3 mm wide), got {radius[k] * 1e3:g}.")
        if law == "xi":
            xi[k] = _number(tube, "xi", where)
            if "length_cm" in tube:
                length[k] = _number(tube, "length_cm", where) * 1e-2
        else:
            if "xi" in tube:
                raise SystemFileError(f"{where}: `xi` is only used with tube law 'xi' (law here: {law!r}).")
            length[k] = _number(tube, "length_cm", where) * 1e-2
            if "radius_mm" not in tube:
                raise SystemFileError(f"{where}: missing `radius_mm` (needed by tube law {law!r}).")
    try:
        topology = Topology(actuators=tuple(names), tubes=tuple(ends), tube_names=tuple(tube_names))
    except TopologyError as exc:
        raise SystemFileError(str(exc)) from None

    schedule = _schedule(_table(data, "input"), t_max_s)
    late = [a * t_max_s for a, _, level in schedule.intervals(0, np.inf)
            if level != 0 and a * t_max_s >= t_end_s]
    if late:
        import warnings
        warnings.warn(f"[input]: pressure from t = {late[0]:g} s on comes after the horizon "
                      f"t_end_s = {t_end_s:g} s and is never applied", stacklevel=2)
    library = data.get("library")
    if library is not None:
        if not isinstance(library, str) or not library:
            raise SystemFileError("`library` must be a file path string.")
        library = resolve_library_path(library, base) if resolve_library else None
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise SystemFileError("`name` must be a string.")
    return System(topology=topology, thickness_m=np.array(thickness), tube_law=tuple(laws),
                  tube_xi=xi, tube_length_m=length, tube_radius_m=radius, schedule=schedule,
                  t_max_s=t_max_s, t_end=t_end_s / t_max_s, n_out=n_out, fluid=fluid,
                  inertia=inertia, library=library, name=name, source=data)


def resolve_library_path(library: str, base: Path | None) -> Path:
    """A library path relative to ``base`` (the system file's folder), else to the cwd."""
    candidate = Path(library).expanduser()
    if candidate.is_absolute():
        tries = [candidate]
    else:
        tries = ([base / candidate] if base is not None else []) + [Path.cwd() / candidate]
    for p in tries:
        if p.exists():  # a folder too: the library reader says what is wrong with it
            return p.resolve()
    raise SystemFileError(f"`library` file not found: {library!r} (looked in "
                          + ", ".join(str(p) for p in tries) + ").")


def _schedule(table: dict, t_max_s: float) -> PulseSchedule:
    _keys(table, _INPUT_KEYS, "[input]")
    pulses = table.get("pulse")
    simple = {"pressure_kPa", "duration_s"} & table.keys()
    try:
        if pulses is not None:
            if simple:
                raise SystemFileError("[input]: give either `pressure_kPa` and `duration_s` "
                                      "or a list of [[input.pulse]], not both.")
            if not isinstance(pulses, list) or not pulses:
                raise SystemFileError("[input] `pulse` must be a non-empty array of tables.")
            starts, durations, pressures = [], [], []
            for k, pulse in enumerate(pulses):
                where = f"[[input.pulse]] {k + 1}"
                if not isinstance(pulse, dict):
                    raise SystemFileError(f"{where} must be a table.")
                _keys(pulse, _PULSE_KEYS, where)
                start = _number(pulse, "start_s", where, default=0.0, minimum=0.0)
                starts.append(start / t_max_s)
                durations.append(_number(pulse, "duration_s", where) / t_max_s)
                pressures.append(_pressure(pulse, where))
            return PulseSchedule.pulses(starts, durations, pressures, t_max_s=t_max_s)
        pressure = _pressure(table, "[input]")
        duration = _number(table, "duration_s", "[input]") / t_max_s
        return PulseSchedule.rectangular(pressure, duration)
    except ScheduleError as exc:
        raise SystemFileError(f"[input]: {exc}") from None


def _pressure(table, where) -> float:
    """A pulse's pressure in units of G; >= 0, since the library holds inflation only (a
    negative input would deflate the actuators below dV = 0 at once)."""
    value = _number(table, "pressure_kPa", where, minimum=None)
    if value < 0:
        raise SystemFileError(f"{where}: `pressure_kPa` must be >= 0 (the library covers inflation only, "
                              f"dV >= 0), got {value:g}.")
    if value > MAX_PRESSURE_KPA:
        raise SystemFileError(f"{where}: `pressure_kPa` must be at most {MAX_PRESSURE_KPA:g} (100 MPa, far "
                              f"beyond any elastomer actuator), got {value:g}.")
    return value * 1e3 / G_PA


def _keys(table, allowed, where):
    if not isinstance(table, dict):
        raise SystemFileError(f"{where} must be a table.")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise SystemFileError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}.")


def _table(data, key):
    value = data.get(key)
    if not isinstance(value, dict):
        raise SystemFileError(f"missing [{key}] table." if value is None else f"`{key}` must be a table.")
    return value


def _array_of_tables(data, key):
    value = data.get(key)
    if not isinstance(value, list) or not value or not all(isinstance(v, dict) for v in value):
        raise SystemFileError(f"need at least one [[{key}]] table.")
    return value


def _number(table, key, where, *, default=None, minimum=0.0):
    """A finite number; > minimum (strictly) unless minimum is None; >= 0 for start_s."""
    if key not in table:
        if default is None:
            raise SystemFileError(f"{where}: missing `{key}`.")
        return float(default)
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SystemFileError(f"{where}: `{key}` must be a finite number, got {value!r}.")
    if minimum is not None:
        if key == "start_s" and value < minimum:
            raise SystemFileError(f"{where}: `{key}` must be >= {minimum:g}, got {value!r}.")
        if key != "start_s" and value <= minimum:
            raise SystemFileError(f"{where}: `{key}` must be > {minimum:g}, got {value!r}.")
    return float(value)
