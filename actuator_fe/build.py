"""Building the actuator library: one FE inflation per thickness, resumable, parallel.

A build is a plan of independent tasks, one per top-layer thickness. A task meshes the
actuator at that thickness and inflates it (`fe_task`), giving a `RawCurve`. Tasks run
in local worker processes (`concurrent.futures.ProcessPoolExecutor`, spawned, each
with its own BLAS/PARDISO thread count) or, given a scheduler address, on a Dask
distributed cluster. The coordinating process keeps every finished thickness as a part
file (`actuator_fe.parts`, atomic), so a rerun of an interrupted or killed build
continues where it stopped; when every task is done it writes the library file
(atomic, `actuator_fe.library.write_library`).

The task function is a parameter of the plan: `fe_task` for the real library,
`synthetic_task` (analytic stand-in curves, no FE) for testing the machinery. A task
function takes a `ThicknessTask` and returns a `TaskOutcome`; it must be a module-level
function (it is pickled to the workers) and must not raise for a numerical failure:
that is a recorded outcome.
"""

from __future__ import annotations

import dataclasses
import os
import resource
import socket
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .cli_base import is_terminal
from .constants import THICKNESS_MAX_M, THICKNESS_MIN_M
from .interrupts import check_interrupt, interrupted
from .library import DEFAULT_GRID_POINTS, RawCurve, write_library
from .plain import plain
from .parts import TIMING_META_KEYS, find_part, fingerprint, prepare_parts_dir, write_part
from .schedule import expected_makespan, expected_task_times, longest_first, refinement_order

#: The paper's library had 22 thicknesses evenly spaced in [1.5, 4.0] mm.
PAPER_COUNT = 22
#: Default: 8 (every third of the paper's 22, neighbours 0.357 mm apart). On the
#: `library` mesh (one topology mapped onto every t) the curves are smooth in t and the
#: leave-one-out error of 8 thicknesses is within the 2 % target (library/README.md);
#: on per-thickness meshes (`library-remeshed`) it was not, even with 22.
DEFAULT_COUNT = 8
#: Mesh preset of the shipped library.
DEFAULT_PRESET = "library"
#: Minimum number of converged points for a curve to enter the library.
MIN_VALID_POINTS = 3


class BuildError(ValueError):
    """A build parameter is invalid; the message names it."""


# --------------------------------------------------------------------------- plan --
def default_thicknesses(count: int = DEFAULT_COUNT) -> np.ndarray:
    """``count`` thicknesses evenly spaced over [1.5, 4.0] mm [m]."""
    if int(count) != count or count < 2:
        raise BuildError(f"count must be an integer >= 2 (got {count!r})")
    return np.linspace(THICKNESS_MIN_M, THICKNESS_MAX_M, int(count))


def check_thicknesses(thicknesses_m: Sequence[float]) -> tuple[float, ...]:
    """Sorted, de-duplicated thicknesses in [1.5, 4.0] mm [m].

    Raises
    ------
    BuildError
        If the list is empty, or a value is outside the range or not finite.
    """
    t = np.asarray(thicknesses_m, dtype=float).ravel()
    if t.size == 0:
        raise BuildError("thickness list is empty")
    bad = t[~np.isfinite(t) | (t < THICKNESS_MIN_M - 1e-12) | (t > THICKNESS_MAX_M + 1e-12)]
    if bad.size:
        raise BuildError(f"thickness {bad[0] * 1e3:g} mm is outside [1.5, 4.0] mm")
    t = np.clip(t, THICKNESS_MIN_M, THICKNESS_MAX_M)
    # the same thickness given twice (to the nanometre) is one task
    _, first = np.unique(np.round(t * 1e9).astype(np.int64), return_index=True)
    return tuple(float(x) for x in np.sort(t[first]))


@dataclass(frozen=True, kw_only=True)
class ThicknessTask:
    """One unit of work: the curve of one thickness under one configuration.

    Attributes
    ----------
    thickness_m : float
        Top-layer thickness t [m].
    key : str
        Fingerprint of ``config`` (names the part file).
    config : dict
        Everything that determines the curve (task kind, mesh preset and parameters,
        solver settings, materials); JSON-serialisable.
    threads : int
        BLAS / PARDISO threads to use in the worker; 0 leaves the worker's setting.
    options : dict
        Run options that do not change the result (e.g. a stand-in's delay).
    """

    thickness_m: float
    key: str
    config: dict[str, Any]
    threads: int = 0
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class TaskOutcome:
    """The result of one task: a curve, or the reason there is none.

    Attributes
    ----------
    thickness_m : float
    curve : RawCurve or None
        None when the task failed before producing a usable curve.
    error : str
        Why it failed ("" on success).
    from_part : bool
        True when the curve was read from a kept part file instead of computed.
    """

    thickness_m: float
    curve: RawCurve | None
    error: str = ""
    from_part: bool = False

    @property
    def ok(self) -> bool:
        return self.curve is not None and not self.error


@dataclass(frozen=True, kw_only=True)
class BuildPlan:
    """What to build and where.

    Attributes
    ----------
    thicknesses_m : tuple of float
        Sorted thicknesses [m].
    config : dict
        The task configuration shared by all thicknesses (fingerprinted).
    task_fn : callable
        Module-level ``task_fn(ThicknessTask) -> TaskOutcome``.
    out : Path
        The library file to write.
    parts_dir : Path
        Folder of the part files.
    provenance : dict
        Written into the library (geometry, materials, mesh, solver, command, ...).
    n_grid : int
        Nodes of the library's regular dV grid.
    options : dict
        Non-fingerprinted run options handed to every task.
    expected_s : tuple of float, optional
        Expected wall time of each thickness's task [s], in the order of
        ``thicknesses_m`` (which must then be given sorted and distinct); the tasks
        then start longest first (`tasks`).
    expected_from : str
        Where ``expected_s`` came from (for the build's log).
    """

    thicknesses_m: tuple[float, ...]
    config: dict[str, Any]
    task_fn: Callable[[ThicknessTask], TaskOutcome]
    out: Path
    parts_dir: Path
    provenance: dict[str, Any] = field(default_factory=dict)
    n_grid: int = DEFAULT_GRID_POINTS
    options: dict[str, Any] = field(default_factory=dict)
    expected_s: tuple[float, ...] | None = None
    expected_from: str = ""

    def __post_init__(self):
        given = tuple(float(x) for x in self.thicknesses_m)
        object.__setattr__(self, "thicknesses_m", check_thicknesses(self.thicknesses_m))
        if self.expected_s is not None:
            e = tuple(float(x) for x in self.expected_s)
            if given != self.thicknesses_m:
                raise BuildError("expected_s needs the thicknesses sorted and distinct (its order is theirs)")
            if len(e) != len(self.thicknesses_m) or not all(np.isfinite(e)):
                raise BuildError("expected_s must give one finite time per thickness")
            object.__setattr__(self, "expected_s", e)
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "parts_dir", Path(self.parts_dir))
        if int(self.n_grid) != self.n_grid or self.n_grid < 3:
            raise BuildError(f"n_grid must be an integer >= 3 (got {self.n_grid!r})")

    @property
    def key(self) -> str:
        return fingerprint(self.config)

    def start_order(self) -> list[int]:
        """Indices into ``thicknesses_m`` in the order the tasks start: longest expected
        first when ``expected_s`` is known, else `refinement_order` (coarse to fine)."""
        if self.expected_s is not None:
            return longest_first(self.expected_s)
        return refinement_order(len(self.thicknesses_m))

    def tasks(self, threads: int = 0) -> list[ThicknessTask]:
        """The tasks, in `start_order`."""
        t = self.thicknesses_m
        return [ThicknessTask(thickness_m=t[i], key=self.key, config=self.config, threads=threads,
                              options=dict(self.options)) for i in self.start_order()]

    def schedule_line(self, todo: Sequence[ThicknessTask], workers: int | None) -> str:
        """One log line: the start order of ``todo`` and, when the task times and the
        number of workers are known, the expected wall time."""
        if self.expected_s is None:
            return (f"schedule: {len(todo)} task(s) coarse to fine in t (no task times of an earlier build "
                    f"of this source and preset)")
        cost = dict(zip(self.thicknesses_m, self.expected_s))
        costs = [cost[task.thickness_m] for task in todo]
        line = (f"schedule: {len(todo)} task(s) longest first by the task times in {self.expected_from}; "
                f"expected {sum(costs):.0f} s of task time")
        if workers:
            line += f", {expected_makespan(costs, workers) / 60:.1f} min wall on {workers} worker(s)"
        return line


def default_parts_dir(out) -> Path:
    """Where the part files of a build writing ``out`` live: ``<out folder>/.parts``."""
    return Path(out).resolve().parent / ".parts"


# ----------------------------------------------------------- configurations --------
def _material_config(material) -> dict[str, Any]:
    return {"model": type(material).__name__, **dataclasses.asdict(material)}


def _material_from_config(cfg: dict[str, Any]):
    from . import materials as m

    cfg = dict(cfg)
    model = getattr(m, cfg.pop("model"))
    return model(**cfg)


def geometry_config() -> dict[str, Any]:
    """The actuator's fixed dimensions (all but t) and the rules deriving the rest [m]."""
    from .geometry import ActuatorGeometry

    defaults = {f.name: f.default for f in dataclasses.fields(ActuatorGeometry) if f.name != "thickness_m"}
    if defaults["ceiling_fillet_m"] == 0.0:  # sharp edges: the key of libraries built before the option
        del defaults["ceiling_fillet_m"]
    return {"class": "actuator_fe.geometry.ActuatorGeometry", **defaults,
            "derived": "t_w = t_b = 2t, w = w_c + 4t, height = h + 3t, "
                       "l_c = (l - 2 t_w - (n + 1) d_c) / n, channel h/4 high (SPEC.md section 2)",
            "model": "half model (symmetry plane y = 0), volume change of the full actuator"}


def library_settings(**overrides):
    """The solver settings of a library build (and of ``actuator_fe inflate``): the
    solver's defaults (each curve goes on to K = 2, the Gent limit or a failure), with
    volumes normalised by the library's v0 so that every thickness steps through the same
    dV. A curve to the Gent limit costs 1.7-3.0 times one to dV = 20 (coarse t = 1.5 /
    2.9 / 4 mm, 4-point quadrature: 155 / 253 / 252 s against 94 / 89 / 85 s);
    ``max_volume_change`` (``--max-dv``) caps it. ``gent_stop_fraction = 1.0``
    (``--gent-stop 1.0``) ends the curves at the lock itself instead of at 0.98 at one
    quadrature point: what `library/actuators-edges.h5` was built with (docs/fe-convergence.md,
    "Twelfth session" and "Twenty-fourth session")."""
    from .constants import V0_M3
    from .solver import InflationSettings

    return InflationSettings(**{"volume_scale_m3": V0_M3, **overrides})


def fe_config(preset: str = DEFAULT_PRESET, settings=None) -> dict[str, Any]:
    """The configuration of an FE build (fingerprinted; stored as provenance).

    Parameters
    ----------
    preset : str
        Mesh preset of `actuator_fe.meshing` (``coarse``, ``library``, ``fine``).
    settings : InflationSettings, optional
        Solver settings; `library_settings()` when None.

    Raises
    ------
    BuildError
        If the preset is unknown.
    """
    from . import materials
    from .mesh_presets import PRESETS as presets

    if preset not in presets:
        raise BuildError(f"unknown mesh preset {preset!r} (known: {', '.join(sorted(presets))})")
    settings = library_settings() if settings is None else settings
    mesh = plain(presets[preset].parameters())
    return {"kind": "fe", "preset": preset, "mesh": mesh,
            "solver": plain(settings.parameters()),
            "materials": {"ecoflex": _material_config(materials.ecoflex()),
                          "elite": _material_config(materials.elite_double())},
            "geometry": plain(geometry_config())}


def synthetic_config(n_points: int = 200, preset: str = "none") -> dict[str, Any]:
    """The configuration of a stand-in build with `synthetic_task`."""
    return {"kind": "synthetic", "preset": preset, "n_points": int(n_points)}


# ------------------------------------------------------------------ workers -------
def limit_threads(n: int) -> None:
    """Use ``n`` BLAS / OpenMP / MKL (PARDISO) / numba threads in this process (0: unchanged).

    The environment variables take effect for libraries loaded afterwards; MKL, if
    already loaded, is also told directly through ``mkl_set_num_threads``, and numba's
    parallel kernels (the FE assembly) through ``numba.set_num_threads``
    (``NUMBA_NUM_THREADS`` is set only while numba is not imported yet).
    """
    if not n:
        return
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(int(n))
    if "numba" not in sys.modules:  # read when numba is imported: its pool then has n threads
        os.environ["NUMBA_NUM_THREADS"] = str(int(n))
    # else numba has read it: numba re-reads its environment before every compilation
    # and, once its threads run, refuses a NUMBA_NUM_THREADS other than the one it read
    # (a RuntimeError on the first run with a cold cache), so only set_num_threads below
    try:
        import numba

        numba.set_num_threads(min(int(n), numba.config.NUMBA_NUM_THREADS))
    except ImportError:
        pass
    import ctypes
    import glob

    # MKL's pip wheel puts the library in <prefix>/lib: look there before a recursive
    # search of the whole environment (0.29 s on this project's virtualenv)
    found = sorted(glob.glob(f"{sys.prefix}/lib/libmkl_rt.so*"), key=len)
    for path in found or sorted(glob.glob(f"{sys.prefix}/lib*/**/libmkl_rt.so*", recursive=True), key=len):
        try:
            ctypes.CDLL(path).MKL_Set_Num_Threads(ctypes.c_int(int(n)))
            break
        except (OSError, AttributeError):
            continue


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _run_meta(task: ThicknessTask, t0: float) -> dict[str, Any]:
    return {"wall_time_s": round(time.perf_counter() - t0, 3), "peak_rss_MiB": round(_peak_rss_mib(), 1),
            "host": socket.gethostname(), "pid": os.getpid(), "threads": task.threads}


def _usable(curve: RawCurve) -> str:
    """Why a curve cannot enter the library ("" if it can)."""
    dv, _, _ = curve.valid_points()
    if dv.size < MIN_VALID_POINTS or dv[0] != 0.0:
        return (f"only {dv.size} converged points from dv = 0 "
                f"(stop: {curve.stop_reason or 'unknown'})")
    return ""


def _curve_from_result(task: ThicknessTask, mesh, result, t0: float, t_mesh: float) -> RawCurve:
    """The `RawCurve` of an `InflationResult` (SI), with the run's meta."""
    dv = np.asarray(result.volume_change_m3, dtype=float)
    p = np.asarray(result.pressure_Pa, dtype=float)
    k = np.asarray(result.curvature_per_m, dtype=float)
    conv = np.asarray(result.converged, dtype=bool)
    if dv.size == 0 or dv[0] != 0.0:  # the library wants the undeformed state first
        dv, p, k, conv = np.r_[0.0, dv], np.r_[0.0, p], np.r_[0.0, k], np.r_[True, conv]
    mesh_meta = {key: value for key, value in dict(getattr(mesh, "meta", {}) or {}).items()
                 if key in ("n_nodes", "n_elements", "n_elements_ecoflex", "n_elements_elite",
                            "size_m", "preset", "sizes", "n_tets")}
    meta = {"n_dofs": int(getattr(result, "n_dofs", 0) or 0),
            "n_points": int(dv.size),
            "newton_iterations": int(np.sum(np.asarray(result.newton_iterations))),
            "solver_success": bool(getattr(result, "success", False)),
            "solver_message": str(getattr(result, "message", "")),
            "solver_timings": plain(dict(getattr(result, "timings", {}) or {})),
            "solver_wall_time_s": round(float(getattr(result, "wall_time_s", float("nan"))), 3),
            "mesh_time_s": round(t_mesh, 3),
            "mesh": plain(mesh_meta),
            "n_nodes": int(mesh.mesh.p.shape[1]), "n_elements": int(mesh.mesh.t.shape[1]),
            **_run_meta(task, t0)}
    return RawCurve(thickness_m=task.thickness_m, volume_change_m3=dv, pressure_Pa=p,
                    curvature_per_m=k, converged=conv, stop_reason=str(result.stop_reason), meta=meta)


def fe_task(task: ThicknessTask) -> TaskOutcome:
    """Mesh and inflate one thickness with the FE solver (runs in a worker).

    Numerical failures (the solver's unconverged steps, a mesher error, an exception
    in the solver) come back as a `TaskOutcome` with ``error`` set; only a curve with
    at least `MIN_VALID_POINTS` converged points from dv = 0 is usable.
    """
    limit_threads(task.threads)
    t0 = time.perf_counter()
    cfg = task.config
    try:
        from .meshing import build_actuator_mesh
        from .solver import InflationSettings, inflate

        mesh = build_actuator_mesh(task.thickness_m, preset=cfg["preset"], half=True)
        t_mesh = time.perf_counter() - t0
        mats = {name: _material_from_config(m) for name, m in cfg["materials"].items()}
        result = inflate(mesh, materials=mats, settings=InflationSettings(**cfg["solver"]),
                         # in this process (--workers 0) an interrupt a compiled kernel swallowed is
                         # raised at the next step; spawned workers install no handler (no-op there)
                         progress=lambda info: check_interrupt())
    except Exception as exc:  # a failure of this thickness, not of the build
        if interrupted(exc):  # Ctrl-C inside a compiled kernel: the build stops, nothing failed
            raise KeyboardInterrupt from exc
        return TaskOutcome(thickness_m=task.thickness_m, curve=None,
                           error=f"{type(exc).__name__}: {exc}")
    try:
        curve = _curve_from_result(task, mesh, result, t0, t_mesh)
    except Exception as exc:  # a result the library cannot take is a failure of this thickness
        return TaskOutcome(thickness_m=task.thickness_m, curve=None,
                           error=f"unusable solver result: {type(exc).__name__}: {exc}")
    return TaskOutcome(thickness_m=task.thickness_m, curve=curve, error=_usable(curve))


def synthetic_task(task: ThicknessTask) -> TaskOutcome:
    """Stand-in task: `actuator_fe.library.synthetic_curves` (no FE), for tests.

    ``task.options`` may hold ``delay_s`` (sleep, to simulate work) and
    ``fail_mm`` (thicknesses in mm that fail, to simulate numerical failures).
    """
    from .library import synthetic_curves

    limit_threads(task.threads)
    t0 = time.perf_counter()
    time.sleep(float(task.options.get("delay_s", 0.0)))
    if any(abs(task.thickness_m * 1e3 - f) < 1e-6 for f in task.options.get("fail_mm", ())):
        return TaskOutcome(thickness_m=task.thickness_m, curve=None, error="RuntimeError: simulated failure")
    (c,) = synthetic_curves([task.thickness_m], n_points=int(task.config.get("n_points", 200)))
    meta = {**c.meta, "n_points": int(c.volume_change_m3.size), **_run_meta(task, t0)}
    return TaskOutcome(thickness_m=task.thickness_m, curve=dataclasses.replace(c, meta=meta))


# ---------------------------------------------------------------- execution -------
@dataclass(frozen=True, kw_only=True)
class BuildReport:
    """What a build did.

    Attributes
    ----------
    path : Path or None
        The written library, None if no usable curve came out.
    outcomes : tuple of TaskOutcome
        One per planned thickness, sorted by thickness.
    wall_time_s : float
        Wall time of the whole build [s].
    peak_rss_MiB : float
        Largest resident memory of any worker process or the coordinator [MiB].
    workers, threads : int
        Worker processes (0: in-process; -1: Dask cluster) and threads per task.
    """

    path: Path | None
    outcomes: tuple[TaskOutcome, ...]
    wall_time_s: float
    peak_rss_MiB: float
    workers: int
    threads: int

    @property
    def failed(self) -> tuple[TaskOutcome, ...]:
        return tuple(o for o in self.outcomes if not o.ok)

    @property
    def n_reused(self) -> int:
        return sum(o.from_part for o in self.outcomes)

    @property
    def ok(self) -> bool:
        return self.path is not None and not self.failed


def describe_outcome(o: TaskOutcome) -> str:
    """One log line for a finished thickness."""
    t = f"t = {o.thickness_m * 1e3:.4f} mm"
    if o.curve is None:
        return f"{t}: FAILED: {o.error}"
    dv, _, _ = o.curve.valid_points()
    n, n_conv = o.curve.volume_change_m3.size, int(o.curve.converged.sum())
    from .constants import V0_M3

    rng = f"dV 0 .. {dv[-1] / V0_M3:.4f} ({dv[-1] * 1e9:.0f} mm^3)" if dv.size else "no valid points"
    wall = o.curve.meta.get("wall_time_s", float("nan"))
    src = "kept part" if o.from_part else f"{wall:.1f} s"
    line = f"{t}: {n} points ({n_conv} converged), {rng}, stop: {o.curve.stop_reason or '-'}, {src}"
    return line + (f"; NOT USED: {o.error}" if o.error else "")


def _default_threads(workers: int) -> int:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, cores // max(1, workers))


class _Progress:
    """One tqdm bar per build on stderr plus log lines printed above it; where stderr is
    not a terminal (a log file), a plain line per finished thickness instead of the bar's
    carriage-return redraws."""

    def __init__(self, total: int, initial: int, enabled: bool, log: Callable[[str], None] | None):
        self._bar = None
        self._log = log
        self._plain = enabled and not is_terminal(sys.stderr)
        self._done, self._initial, self._total, self._t0 = initial, initial, total, time.perf_counter()
        if enabled and not self._plain:
            from tqdm import tqdm

            self._bar = tqdm(total=total, initial=initial, desc="library", unit="thickness",
                             file=sys.stderr, dynamic_ncols=True, smoothing=0.0)

    def line(self, text: str) -> None:
        if self._log is not None:
            self._log(text)
        elif self._bar is not None:
            self._bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr)

    def step(self) -> None:
        self._done += 1
        if self._bar is not None:
            self._bar.update(1)
        elif self._plain:
            elapsed = time.perf_counter() - self._t0
            left = elapsed / (self._done - self._initial) * (self._total - self._done)  # tqdm's mean rate
            print(f"library: {self._done}/{self._total} thicknesses done, {elapsed / 60:.1f} min, "
                  f"about {left / 60:.1f} min left", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _exit_with_parent(parent_pid: int, poll_s: float = 2.0) -> None:
    """Worker initializer: end this worker when the coordinating process is gone
    (killed builds must not leave orphan workers computing for nobody)."""
    import threading

    def watch():
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def _iterate_local(task_fn, tasks, workers: int):
    """Yield (task, outcome) as tasks finish, in spawned worker processes."""
    import concurrent.futures as cf
    import multiprocessing as mp

    if workers == 0:
        for task in tasks:
            yield task, task_fn(task)
        return
    # spawn, not fork: a clean interpreter per worker (gmsh and MKL keep global state)
    # whose thread settings are applied before the solver's libraries load.
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                  initializer=_exit_with_parent, initargs=(os.getpid(),))
    futures = {}
    try:
        futures = {pool.submit(task_fn, task): task for task in tasks}
        for fut in cf.as_completed(futures):
            task = futures[fut]
            try:
                outcome = fut.result()
            except Exception as exc:  # the worker died (killed, out of memory) or a bug
                outcome = TaskOutcome(thickness_m=task.thickness_m, curve=None,
                                      error=f"worker failed: {type(exc).__name__}: {exc}")
            yield task, outcome
    except BaseException:  # interrupted (a SIGTERM may reach this process alone): stop the
        _terminate_workers(pool)  # workers now rather than wait for their thicknesses
        raise
    finally:
        for fut in futures:
            fut.cancel()
        pool.shutdown(wait=True, cancel_futures=True)


def _terminate_workers(pool) -> None:
    """Terminate a process pool's workers (their part files are written atomically, so
    nothing half-written is left; finished thicknesses are kept)."""
    processes = getattr(pool, "_processes", None) or {}  # CPython's pid -> Process table
    for proc in list(processes.values()):
        if proc.is_alive():
            proc.terminate()


def _distributed():
    """The dask.distributed module; BuildError when it is not installed."""
    try:
        import distributed
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise BuildError("--scheduler needs dask.distributed: pip install 'viscous-sequencing[dist]'") from exc
    return distributed


def connect_scheduler(address: str):
    """A Dask client of the scheduler at ``address`` (``tcp://host:port``); BuildError
    when dask.distributed is missing or the scheduler cannot be reached (30 s)."""
    Client = _distributed().Client
    try:
        return Client(address, timeout="30s")
    except (OSError, ValueError, TypeError) as exc:  # unreachable, or not an address Dask can parse
        raise BuildError(f"cannot reach the Dask scheduler {address!r}: {exc}") from None


def _iterate_dask(task_fn, tasks, scheduler):
    """Yield (task, outcome) as tasks finish on a Dask distributed cluster."""
    as_completed = _distributed().as_completed
    own = not hasattr(scheduler, "submit")
    client = connect_scheduler(scheduler) if own else scheduler
    try:
        futures = {}
        for rank, task in enumerate(tasks):  # the plan's start order, as priorities
            fut = client.submit(task_fn, task, pure=False, priority=len(tasks) - rank,
                                key=f"library-t{round(task.thickness_m * 1e9)}nm-{task.key}-{os.getpid()}")
            futures[fut.key] = (fut, task)
        for fut in as_completed([f for f, _ in futures.values()]):
            task = futures[fut.key][1]
            try:
                outcome = fut.result()
            except Exception as exc:
                outcome = TaskOutcome(thickness_m=task.thickness_m, curve=None,
                                      error=f"dask task failed: {type(exc).__name__}: {exc}")
            yield task, outcome
    finally:
        if own:
            for fut, _ in futures.values():
                fut.cancel()
            client.close()


def run_build(plan: BuildPlan, *, workers: int = 2, threads: int | None = None, scheduler=None,
              progress: bool = True, log: Callable[[str], None] | None = None) -> BuildReport:
    """Run (or resume) a build and write the library.

    Parameters
    ----------
    plan : BuildPlan
    workers : int
        Local worker processes (0: run in this process). Ignored with ``scheduler``.
    threads : int, optional
        BLAS / PARDISO threads per task; default: the cores divided among the local
        workers (with a scheduler: left to the cluster's workers).
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``tcp://host:port``) or client; the tasks then run
        on that cluster and the part files are written here, by this process.
    progress : bool
        Show the tqdm bar on stderr.
    log : callable, optional
        Receives the schedule line (`BuildPlan.schedule_line`, when there is anything
        to compute) and one line per thickness (default: printed to stderr).

    Returns
    -------
    BuildReport
        The library is written (atomically) if at least one thickness has a usable
        curve; failed thicknesses are listed in its ``build`` attribute and in the
        report, and a rerun retries only them.
    """
    if int(workers) != workers or workers < 0:
        raise BuildError(f"workers must be an integer >= 0 (got {workers!r})")
    if threads is not None and (int(threads) != threads or threads < 0):
        raise BuildError(f"threads must be an integer >= 0 (got {threads!r})")
    if threads is None:
        threads = 0 if scheduler is not None else _default_threads(workers)
    t_start = time.perf_counter()
    prepare_parts_dir(plan.parts_dir)
    outcomes: dict[float, TaskOutcome] = {}
    todo = []
    for task in plan.tasks(threads):
        kept = find_part(plan.parts_dir, task.thickness_m, task.key)
        if kept is None:
            todo.append(task)
        else:
            outcomes[task.thickness_m] = TaskOutcome(thickness_m=task.thickness_m, curve=kept,
                                                     error=_usable(kept), from_part=True)
    bar = _Progress(len(plan.thicknesses_m), len(outcomes), progress, log)
    try:
        for t in sorted(outcomes):
            bar.line(describe_outcome(outcomes[t]))
        if todo:
            bar.line(plan.schedule_line(todo, None if scheduler is not None else max(1, min(workers, len(todo)))))
            it = (_iterate_dask(plan.task_fn, todo, scheduler) if scheduler is not None
                  else _iterate_local(plan.task_fn, todo, min(workers, len(todo))))
            for task, outcome in it:
                if outcome.curve is not None:
                    # keep every curve that came out (also unusable ones: they are
                    # results); exceptions and dead workers are retried on a rerun
                    write_part(plan.parts_dir, outcome.curve, key=task.key, config=plan.config)
                outcomes[task.thickness_m] = outcome
                bar.line(describe_outcome(outcome))
                bar.step()
    finally:
        bar.close()
    ordered = tuple(outcomes[t] for t in plan.thicknesses_m)  # by thickness
    usable = [o.curve for o in ordered if o.ok]
    path = None
    if usable:
        failed = [{"thickness_m": o.thickness_m, "error": o.error} for o in ordered if not o.ok]
        prov = dict(plan.provenance)
        sizes = [{"thickness_m": c.thickness_m, **{k: c.meta[k] for k in ("n_nodes", "n_elements", "n_dofs")
                                                   if k in c.meta}} for c in usable]
        if isinstance(prov.get("mesh"), dict) and any(len(s) > 1 for s in sizes):
            prov["mesh"] = {**prov["mesh"], "sizes": sizes}
        prov["build"] = {"config_key": plan.key, "thicknesses_requested_m": list(plan.thicknesses_m),
                         "failed": failed, "n_grid": plan.n_grid}
        path = write_library(plan.out, usable, provenance=prov, n_grid=plan.n_grid)
    peaks = [_peak_rss_mib()] + [float(o.curve.meta.get("peak_rss_MiB", 0.0)) for o in ordered
                                 if o.curve is not None and not o.from_part]
    return BuildReport(path=path, outcomes=ordered, wall_time_s=time.perf_counter() - t_start,
                       peak_rss_MiB=max(peaks), workers=-1 if scheduler is not None else workers,
                       threads=threads)


def summary_table(report: BuildReport) -> str:
    """Per-thickness wall time and memory, and the build totals, as text."""
    from .constants import V0_M3
    from .features import curve_plateau

    lines = [f"{'t [mm]':>8} {'points':>6} {'dV_max':>7} {'p_plat [kPa]':>12} {'wall [s]':>8} "
             f"{'RSS [MiB]':>9}  stop reason"]
    for o in report.outcomes:
        if o.curve is None:
            lines.append(f"{o.thickness_m * 1e3:8.4f} {'-':>6} {'-':>7} {'-':>12} {'-':>8} {'-':>9}  FAILED: {o.error}")
            continue
        dv, _, _ = o.curve.valid_points()
        m = o.curve.meta
        wall = "kept" if o.from_part else f"{m.get('wall_time_s', float('nan')):.1f}"
        plat = curve_plateau(o.curve).pressure_Pa / 1e3
        lines.append(f"{o.thickness_m * 1e3:8.4f} {o.curve.volume_change_m3.size:6d} "
                     f"{(dv[-1] / V0_M3 if dv.size else float('nan')):7.4f} {plat:12.3f} {wall:>8} "
                     f"{m.get('peak_rss_MiB', float('nan')):9.0f}  {o.curve.stop_reason}")
    computed = [o for o in report.outcomes if o.curve is not None and not o.from_part]
    total_task = sum(float(o.curve.meta.get("wall_time_s", 0.0)) for o in computed)
    lines.append(f"build: {len(report.outcomes)} thickness{'es' if len(report.outcomes) != 1 else ''} ({report.n_reused} kept, {len(computed)} computed, "
                 f"{len(report.failed)} failed), wall {report.wall_time_s:.1f} s, "
                 f"sum of task times {total_task:.1f} s, peak RSS {report.peak_rss_MiB:.0f} MiB, "
                 f"workers {report.workers if report.workers >= 0 else 'dask'}, threads/task {report.threads}")
    return "\n".join(lines)


def timing_free_meta(meta: dict[str, Any]) -> dict[str, Any]:
    """A curve's meta without the run measurements (`actuator_fe.parts.TIMING_META_KEYS`)."""
    return {k: v for k, v in meta.items() if k not in TIMING_META_KEYS}


def provenance_for(config: dict[str, Any], *, command: str = "") -> dict[str, Any]:
    """The library's provenance attributes for a build configuration."""
    prov: dict[str, Any] = {"source": config.get("kind", "unknown"), "command": command}
    if config.get("kind") == "fe":
        prov.update(geometry=config["geometry"], materials=config["materials"],
                    mesh={"preset": config["preset"], "parameters": config["mesh"]},
                    solver=config["solver"])
    else:
        prov.update(mesh={"preset": "none"},  # no mesh: the preset name only keys the stand-in build
                    generator={k: v for k, v in config.items() if k != "kind"})
    return prov


TASK_FUNCTIONS: dict[str, Callable[[ThicknessTask], TaskOutcome]] = {
    "fe": fe_task, "synthetic": synthetic_task}


def plan_build(*, out, thicknesses_m=None, count: int | None = None, preset: str = DEFAULT_PRESET,
               source: str = "fe", settings=None, parts_dir=None, n_grid: int = DEFAULT_GRID_POINTS,
               command: str = "", options: dict[str, Any] | None = None, schedule_from="auto") -> BuildPlan:
    """Make the plan of a build from its knobs.

    Parameters
    ----------
    out : path-like
        Library file to write.
    thicknesses_m : sequence of float, optional
        Explicit thicknesses [m]; else ``count`` evenly spaced over [1.5, 4.0] mm
        (default `DEFAULT_COUNT`).
    preset : str
        Mesh preset (FE builds).
    source : {"fe", "synthetic"}
        The task function: the FE solver, or the analytic stand-in.
    settings : InflationSettings, optional
        Solver settings (FE builds); `library_settings()` when None.
    parts_dir : path-like, optional
        Part files; default `default_parts_dir(out)`.
    schedule_from : path-like or "auto" or None
        A library file of an earlier build of the same source and preset whose task
        times order the tasks longest first (`actuator_fe.schedule`); "auto": ``out``
        itself when it exists; None, or a file without usable times: coarse to fine in t.
    """
    if thicknesses_m is not None and count is not None:
        raise BuildError("give either a thickness list or a count, not both")
    if thicknesses_m is None:
        thicknesses_m = default_thicknesses(DEFAULT_COUNT if count is None else count)
    if source not in TASK_FUNCTIONS:
        raise BuildError(f"source must be one of {', '.join(TASK_FUNCTIONS)} (got {source!r})")
    config = fe_config(preset, settings) if source == "fe" else synthetic_config(preset=preset)
    thicknesses_m = check_thicknesses(thicknesses_m)
    source_file = Path(out) if schedule_from == "auto" else schedule_from
    expected = None
    if source_file is not None:
        expected = expected_task_times(source_file, thicknesses_m, preset, source)
    return BuildPlan(thicknesses_m=thicknesses_m, config=config, task_fn=TASK_FUNCTIONS[source],
                     out=Path(out), parts_dir=Path(parts_dir) if parts_dir else default_parts_dir(out),
                     provenance=provenance_for(config, command=command), n_grid=n_grid,
                     options=dict(options or {}),
                     expected_s=None if expected is None else tuple(expected),
                     expected_from="" if expected is None else str(source_file))


def _never_compute(task: ThicknessTask) -> TaskOutcome:
    return TaskOutcome(thickness_m=task.thickness_m, curve=None,
                       error="no part file for this thickness (library written from parts only)")


def plan_from_parts(*, out, parts_dir, key: str | None = None, thicknesses_m=None, n_grid: int = DEFAULT_GRID_POINTS,
                    command: str = "") -> BuildPlan:
    """A plan that only collects kept part files (computes nothing).

    The configuration is the one stored in the parts themselves (so the library's
    provenance is what those curves were computed with, even if the code's defaults
    have changed since). ``key`` picks a configuration when the folder holds several
    (default: the one with the most parts); ``thicknesses_m`` defaults to all of its
    parts.
    """
    import json
    from collections import Counter

    from .parts import read_part

    parts_dir = Path(parts_dir)
    files = sorted(parts_dir.glob("t*nm-*.npz"))
    keys = Counter(f.stem.split("-", 1)[1] for f in files)
    if not keys:
        raise BuildError(f"no part files in {parts_dir}")
    key = key or keys.most_common(1)[0][0]
    mine = [f for f in files if f.stem.endswith(key)]
    if not mine:
        raise BuildError(f"no part files with configuration {key} in {parts_dir} (present: {', '.join(keys)})")
    with np.load(mine[0], allow_pickle=False) as z:
        config = json.loads(str(z["header"]))["config"]
    if fingerprint(config) != key:
        raise BuildError(f"part configuration does not match its key {key}")
    if thicknesses_m is None:
        thicknesses_m = [read_part(f, key=key).thickness_m for f in mine]
    return BuildPlan(thicknesses_m=tuple(thicknesses_m), config=config, task_fn=_never_compute, out=Path(out),
                     parts_dir=parts_dir, provenance=provenance_for(config, command=command), n_grid=n_grid)
