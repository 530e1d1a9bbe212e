"""The solver options shared by ``actuator_fe inflate`` and ``actuator_fe library``:
their arguments, their checks and the `InflationSettings` overrides they give."""

from __future__ import annotations

from .cli_base import UsageError

#: Most threads a command accepts (MKL crashed at 100000 and took ten times as long at 20000).
MAX_THREADS = 1024


def add_solver_arguments(parser) -> None:
    """``--max-dv``, ``--max-increment``, ``--gent-stop``, ``--rescue-gent-limit``, ``--inertia-correction``,
    ``--snap-search``, ``--retry-exhausted``, ``--factor-precision`` and ``--reproducible``."""
    parser.add_argument("--max-dv", type=float, default=None, metavar="DV",
                        help="largest normalised volume change dv/v0 of a curve (default: none, a curve goes "
                             "on to K = 2 or the Gent limit; the solver guards at 60)")
    parser.add_argument("--max-increment", type=float, default=None, metavar="DV",
                        help="largest step of the volume continuation in dv/v0 (default 0.4, the solver's; "
                             "0.5: the solver before the twenty-sixth session, as library/actuators-edges.h5 "
                             "was built)")
    parser.add_argument("--gent-stop", type=float, default=None, metavar="F",
                        help="end a curve where (I1bar-3)/Jm reaches F at a quadrature point (default 0.98, the "
                             "solver's; 1.0: at the lock itself, as for library/actuators-edges.h5)")
    parser.add_argument("--rescue-gent-limit", default=None, metavar="F",
                        help="no rescue attempts where Newton fails at a state whose largest (I1bar-3)/Jm is F "
                             "or more: the curve ends there (default 0.97, the solver's; 'none': rescue "
                             "everywhere, the solver before the nineteenth session)")
    parser.add_argument("--inertia-correction", type=float, default=None, metavar="D",
                        help="where PARDISO finds the tangent unstable, shift its displacement diagonal by D "
                             "times itself (raised tenfold until stable), so that Newton stays on stable states "
                             "through the skin's local snaps (default 1e-4, the solver's; 0: off, the solver "
                             "before the thirteenth session; docs/fe-convergence.md)")
    parser.add_argument("--snap-search", default=None, metavar="S",
                        help="line search of the corrected iterations: 'merit' (default, the solver's: "
                             "backtracking on the energy, so that they head for a stable state) or 'residual' "
                             "(the solver of the thirteenth and fourteenth sessions)")
    parser.add_argument("--retry-exhausted", default=None, metavar="Y",
                        help="'no' (default, the solver's): an attempt that ran out of Newton iterations is cut "
                             "back at once; 'yes': retried first from the last converged state (the solver "
                             "before the sixteenth session)")
    parser.add_argument("--factor-precision", default=None, metavar="P",
                        help="'single' (default, the solver's): PARDISO factors in single precision, every "
                             "solve refined once in double; 'double': the solver before the seventeenth session")
    parser.add_argument("--reproducible", default=None, metavar="Y",
                        help="'yes' (default, the solver's): PARDISO in MKL's reproducible mode, so a run repeats "
                             "bit for bit on one thread or two; 'no': MKL's default, faster on two threads, but "
                             "their rounding varies from run to run")


def solver_overrides(args) -> dict:
    """The `InflationSettings` fields the options set (none for options not given);
    raises `UsageError` naming a bad one."""
    if args.max_dv is not None and not (0 < args.max_dv < float("inf")):
        raise UsageError(f"--max-dv must be finite and > 0 (got {args.max_dv:g})")
    if args.max_increment is not None:
        from .solver import InflationSettings

        first = InflationSettings.initial_increment  # the settings need max_increment >= it
        if not first <= args.max_increment < float("inf"):
            raise UsageError(f"--max-increment must be finite and >= {first:g}, the first step "
                             f"(got {args.max_increment:g})")
    if args.gent_stop is not None and not (0 < args.gent_stop <= 1):
        raise UsageError(f"--gent-stop must lie in (0, 1] (got {args.gent_stop:g})")
    rescue_limit = _rescue_gent_limit(args.rescue_gent_limit)
    if args.inertia_correction is not None and not (0 <= args.inertia_correction < 1):
        raise UsageError(f"--inertia-correction must lie in [0, 1) (got {args.inertia_correction:g})")
    if args.snap_search is not None and args.snap_search not in ("merit", "residual"):
        raise UsageError(f"--snap-search must be 'merit' or 'residual' (got {args.snap_search!r})")
    if args.retry_exhausted is not None and args.retry_exhausted not in ("yes", "no"):
        raise UsageError(f"--retry-exhausted must be 'yes' or 'no' (got {args.retry_exhausted!r})")
    if args.factor_precision is not None and args.factor_precision not in ("single", "double"):
        raise UsageError(f"--factor-precision must be 'single' or 'double' (got {args.factor_precision!r})")
    if args.reproducible is not None and args.reproducible not in ("yes", "no"):
        raise UsageError(f"--reproducible must be 'yes' or 'no' (got {args.reproducible!r})")
    out = {}
    if args.max_dv is not None:
        out["max_volume_change"] = args.max_dv
    if args.max_increment is not None:
        out["max_increment"] = args.max_increment
    if args.gent_stop is not None:
        out["gent_stop_fraction"] = args.gent_stop
    if args.rescue_gent_limit is not None:
        out["rescue_gent_limit"] = rescue_limit
    if args.inertia_correction is not None:
        out["inertia_correction"] = args.inertia_correction or None  # 0: off
    if args.snap_search is not None:
        out["snap_line_search"] = args.snap_search
    if args.retry_exhausted is not None:
        out["retry_after_exhausted"] = args.retry_exhausted == "yes"
    if args.factor_precision is not None:
        out["factor_precision"] = args.factor_precision
    if args.reproducible is not None:
        out["reproducible"] = args.reproducible == "yes"
    return out


def _rescue_gent_limit(text):
    """``--rescue-gent-limit``'s value: None for 'none' (or when not given), else a
    number in [0, 1]."""
    if text is None or text == "none":
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 <= value <= 1.0:
        raise UsageError(f"--rescue-gent-limit must be 'none' or a number in [0, 1] (got {text!r})")
    return value


def check_threads(n, what: str = "--threads") -> None:
    """UsageError unless ``n`` is None or an integer in [0, `MAX_THREADS`]."""
    if n is not None and not 0 <= n <= MAX_THREADS:
        raise UsageError(f"{what} must be in [0, {MAX_THREADS}] (got {n})")
