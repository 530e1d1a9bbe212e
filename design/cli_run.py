"""`python -m design run TARGET`: CMA-ES inverse design into results/<name>/.

Writes ``design.json``, ``system.toml`` (the network's format: ``python -m network
simulate system.toml`` reproduces the response; ``system-1.toml`` and ``system-2.toml``,
one per input, for two targets; in the paper's mode also ``system*-physical.toml``, the
design re-simulated with the minor-loss law), ``response.png`` and ``convergence.png``
(single target) or ``pareto.png`` (two targets), and pycma's data files under
``cma/``. One progress line per generation goes to stderr.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from actuator_fe.cli_base import UsageError, writable_folder
from actuator_fe.constants import G_PA
from actuator_fe.interrupts import check_interrupt

HELP = "inverse design of tubes and input pulse for a target (a shipped name or a TOML file)"


def add_arguments(parser):
    from design.targets import shipped_names

    parser.add_argument("target", help=f"shipped target name ({', '.join(shipped_names())}) "
                                       "or a path to a target TOML file (format: docs/target-format.md)")
    parser.add_argument("--out", help="output folder (default: results/<name>)")
    parser.add_argument("--library", help="actuator library .h5 (default: the shipped library/actuators.h5)")
    parser.add_argument("--seed", type=int, help="override the target's seed")
    parser.add_argument("--population", type=int, help="override the population size (default 50)")
    parser.add_argument("--max-generations", type=int, help="override the generation limit")
    parser.add_argument("--restarts", type=int, help="fresh CMA-ES starts after an early stop (same budget)")
    parser.add_argument("--xi-map", choices=("log", "linear"), help="map of xi (or tube length) onto [0, 1]")
    parser.add_argument("--mode", choices=("paper", "physical"),
                        help="paper: optimise constant xi; physical: optimise tube lengths (minor-loss law)")
    parser.add_argument("--reynolds-limit", type=float,
                        help="a constraint: designs whose tubes' peak Reynolds number exceeds this are "
                             "infeasible (2300: laminar flow, the range of the tube laws)")
    parser.add_argument("--tau-weight", type=float,
                        help="w in Z = sum(d_i + w tau_i), >= 0 (default: the target's, else the paper's 0.25)")
    parser.add_argument("--quiet", action="store_true", help="no per-generation progress lines")


def resolve_library(arg):
    """--library or the shipped default; UsageError if missing."""
    from actuator_fe.library import default_library_path

    path = Path(arg) if arg else default_library_path()
    if not path.exists():  # a folder: read_library says so
        hint = "" if arg else " (build it with `make library`, or pass --library PATH)"
        raise UsageError(f"library file {path} does not exist{hint}")
    return path


def load_problem(args):
    """Target (with the command-line overrides), library and problem."""
    from actuator_fe.library import file_sha256, read_library
    from design.evaluate import build_problem
    from design.targets import load_target

    changes = {}
    for key, attr in (("seed", "seed"), ("population", "population"),
                      ("max_generations", "max_generations"), ("restarts", "restarts"),
                      ("xi_map", "xi_map"), ("mode", "mode"), ("reynolds_limit", "reynolds_limit"),
                      ("tau_weight", "tau_weight")):
        v = getattr(args, attr, None)
        if v is not None:
            changes[key] = v
    from design.targets import TargetError

    try:  # the overrides before the checks: a linear --xi-map admits a zero lower bound
        target = load_target(args.target, overrides=changes)
    except TargetError as exc:
        if not changes:
            raise
        flags = ", ".join(f"--{k.replace('_', '-')} {v}" for k, v in changes.items())
        raise TargetError(f"{exc} (with {flags})") from None
    library_path = resolve_library(args.library)
    library = read_library(library_path)
    problem = build_problem(target, library.interpolator())
    return problem, library_path, file_sha256(library_path)


def _progress(quiet, prefix=""):
    """The per-generation callback: a progress line (unless ``quiet``), and the place
    where an interruption that a compiled kernel swallowed is raised again."""
    def show(gen, best, sigma, max_std):
        check_interrupt()
        if not quiet:
            print(f"{prefix}generation {gen:4d}  best Z = {best:.6f}  sigma = {sigma:.4g}  max std = {max_std:.3g}",
                  file=sys.stderr, flush=True)
    return show


def _panels(design, physical=True):
    p = design.problem
    panels = []
    T = np.asarray(design.response.T)
    for k, r in enumerate(p.target.responses):
        dashed = None
        if physical and design.physical is not None and design.physical.possible:
            dashed = np.asarray(design.physical.response.K)[k]
        title = f"{p.target.name}" + (f" - {r.label}" if p.n_resp > 1 else "") + \
            f": Z = {design.evaluation.Z_resp[0, k]:.4f}" + \
            ("  (dashed: lengths re-simulated with the minor-loss law)" if dashed is not None else "")
        pulse = (float(design.candidate.T_input[0, k]),
                 float(design.candidate.P_input[0, k] * G_PA / 1e3))
        panels.append({"T": T, "K": np.asarray(design.response.K)[k], "K_target": r.K_max,
                       "T_target": r.T_max, "title": title, "dashed": dashed, "pulse": pulse})
    return panels


def write_outputs(design, out: Path, library_path, library_sha, *, extra=None, more=None):
    """design.json, system.toml (and system-physical.toml), response.png, convergence.png,
    and the files of ``more`` ({name: writer(path)}, e.g. the sweep's pareto.png).

    The set is written to temporary files and renamed together (`atomic_outputs`), so an
    interruption leaves the folder as it was or with the whole set, never design.json
    missing beside this run's other files."""
    from actuator_fe.atomic import atomic_outputs
    from actuator_fe.library import default_library_path
    from design import plots
    from design.results_io import design_record, json_text, system_toml

    rec = design_record(design, library_path=library_path, library_sha256=library_sha)
    if extra:
        rec.update(extra)
    lib_for_toml = None if Path(library_path).resolve() == default_library_path().resolve() else library_path
    p = design.problem
    files, writers = {}, dict(more or {})

    def toml_writer(k, physical=False):
        text = system_toml(design, library_path=lib_for_toml, k=k, physical=physical)
        return lambda path: path.write_text(text)

    for k in range(p.n_resp):
        suffix = "" if p.n_resp == 1 else f"-{k + 1}"
        writers[f"system{suffix}.toml"] = toml_writer(k)
        files[f"system{suffix}"] = f"system{suffix}.toml"
        if p.mode == "paper" and design.physical is not None and design.physical.possible:
            writers[f"system{suffix}-physical.toml"] = toml_writer(k, physical=True)
            files[f"system{suffix}_physical"] = f"system{suffix}-physical.toml"
    writers["response.png"] = lambda path: plots.save_response(path, _panels(design))
    files["response_png"] = "response.png"
    if design.optimisation is not None:
        h = rec["history"]
        writers["convergence.png"] = lambda path: plots.save_convergence(
            path, h, p.space.labels,
            values_of=lambda U: np.concatenate([v for v in p.space.from_unit(U).values()], axis=1),
            design_x=design.x,
            title=(f"the compromise's run: alpha = {design.weights[0]:g} "
                   "(Z = alpha Z1 + (1 - alpha) Z2)" if p.n_resp > 1 else None))
        files["convergence_png"] = "convergence.png"
    rec["files"] = {**rec.get("files", {}), **files}
    writers["design.json"] = lambda path: path.write_text(json_text(rec))  # last: it lists the others
    with atomic_outputs(*(out / name for name in writers)) as temps:
        for write, tmp in zip(writers.values(), temps):
            write(tmp)
    return rec


def run(args) -> int:
    from design.folder_lock import folder_lock

    t0 = time.perf_counter()
    problem, library_path, library_sha = load_problem(args)
    target = problem.target
    out = writable_folder(Path("results") / target.name if args.out is None else args.out, "--out")
    with folder_lock(out, "--out"):  # one run at a time: a second would delete this one's files
        return _run_in(prepare_out(out), problem, library_path, library_sha, args, t0)


def _run_in(out, problem, library_path, library_sha, args, t0) -> int:
    target = problem.target
    from design.solve import settings_for

    settings = settings_for(problem, log_dir=out / "cma")
    if target.multi:
        return _run_multi(problem, settings, out, library_path, library_sha, args, t0)
    from design.checkpoint import FOLDER, EvaluationLog, clear_folder, run_key
    from design.solve import solve

    # the objective values are saved as the run goes: run again after an interruption,
    # the run replays them up to where it stopped (the same design), then goes on
    log = EvaluationLog(out / FOLDER / "run.npz", run_key(problem, settings, library_sha))
    if log.saved_generations:
        print(f"resuming: replaying {log.saved_generations} generations saved in {log.path}", file=sys.stderr)
    try:
        design = solve(problem, settings, progress=_progress(args.quiet), objective_wrapper=log.wrap)
        extra = {"total_wall_time_s": time.perf_counter() - t0}
        if log.replayed:
            extra["resumed"] = {"replayed_generations": log.replayed,
                                "note": "resumed from a checkpoint: wall and CPU times are this run's only"}
        rec = write_outputs(design, out, library_path, library_sha, extra=extra)
    except BaseException:
        log.flush()  # best effort: never hides why the run stopped
        raise
    clear_folder(out / FOLDER)  # written: nothing left to resume
    _print_summary(rec, out)
    if not rec["feasible"]:
        print(f"no feasible design found: the best candidate {rec['message'] or 'is penalised'} "
              f"(Z = {rec['Z']:.4g} is a penalty); its files are in {out} for inspection", file=sys.stderr)
        return 1
    return 0


#: What the sensitivity command adds to a run folder (removed with the run's own files).
SENSITIVITY_OUTPUTS = tuple(f"{stem}.{ext}" for stem in ("sensitivity", "sensitivity-1", "sensitivity-2")
                            for ext in ("json", "png"))


def prepare_out(out) -> Path:
    """Remove from the run folder ``out`` (made and checked by `writable_folder`) what an
    earlier design run left there: the files its design.json lists, that design.json, its
    sensitivity maps (by their exact names) and its pycma logs. Nothing is removed from a
    folder without a design run's design.json, so a folder never mixes two runs' files and
    no other file is touched. Returns the folder."""
    import json

    from design.checkpoint import remove_path

    out = Path(out)
    try:
        old = json.loads((out / "design.json").read_text())
        listed = [v for v in old["files"].values() if isinstance(v, str)]
        if "optimiser" not in old and "multi_objective" not in old:
            return out  # a design.json, but not one a design run wrote
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return out  # not a design run's folder, or one we cannot read: leave it alone
    names = {Path(v).name for v in listed if Path(v).name == v} | {"design.json", *SENSITIVITY_OUTPUTS}
    try:
        for f in (out / n for n in names):
            if f.is_file() or f.is_symlink():  # a folder of that name is not ours
                f.unlink()
        remove_path(out / "cma")
    except OSError as exc:
        raise UsageError(f"--out {out}: the previous run's files cannot be removed ({exc})") from None
    return out


def _weight_note(rec) -> str:
    """' (tau_weight w = W)' when the run's w is not the paper's 1/4, else ''."""
    from design.objective import TAU_WEIGHT

    w = rec.get("tau_weight", TAU_WEIGHT)
    return "" if w == TAU_WEIGHT else f" (tau_weight w = {w:g})"


def _print_summary(rec, out):
    o = rec.get("optimiser", {})
    so_far = rec.get("history", {}).get("best_so_far")
    fine = (f" (re-simulated on the report's grid; the optimiser's own grid and tolerances gave "
            f"{so_far[-1]:.6g})" if so_far is not None and len(so_far) else "")
    print(f"{rec['name']}: Z = {rec['Z']:.5f}{_weight_note(rec)}{fine} after {o.get('generations')} generations "
          f"({o.get('evaluations')} evaluations, {o.get('wall_time_s', float('nan')):.1f} s)")
    if o.get("still_improving"):
        advice = ("see the variables on a bound (warning below), or raise max_generations"
                  if o.get("at_bounds") else "raise max_generations in the target")
        print(f"note: still improving when the budget ran out (best Z fell by {o['recent_gain']:.3g} in the "
              f"last generations); {advice}", file=sys.stderr)
    for a in rec.get("actuators", []):
        print(f"  actuator {a['index']} (t = {a['thickness_mm']:.3g} mm): K_max = {a['K_max']:.4f} "
              f"(target {a['target_K']:g}) at T = {a['T_at_max']:.4f} (target {a['target_T']:g}); "
              f"d = {a['d']:.4f}, tau = {a['tau']:.4f}")
    for t in rec["tubes"]:
        print(f"  tube {t['index']} ({t['from']} -> {t['to']}): xi = {t['xi']:.4g}, "
              f"L = {t['length_cm']:.3g} cm, R = {t['radius_mm']:.4g} mm, peak Re = {t['peak_reynolds']:.4g}")
    if "p_input_kPa" in rec:
        print(f"  input: {rec['p_input_kPa']:.4g} kPa for {rec['t_input_s']:.4g} s")
    for key, what in (("physical_check", "lengths at peak flow"),
                      ("physical_check_mean_flow", "lengths at mean flow")):
        ph = rec.get(key)
        if ph:
            print(f"  physical check ({ph['tube_law']}, {what}): "
                  + (f"Z = {ph['Z']:.5f}" if ph.get("possible") else ph["message"]))
    _print_warnings(rec)
    print(f"wrote {out}/design.json")


def _print_warnings(rec):
    for w in rec.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)


def _run_multi(problem, settings, out, library_path, library_sha, args, t0):
    from design import plots
    from design.multi import sweep
    from design.results_io import design_record

    quiet = args.quiet

    def progress(k, a, gen, best, sigma, max_std):  # the single run's line, each alpha's
        _progress(quiet, prefix=f"alpha {a:.2f}  ")(gen, best, sigma, max_std)

    from design.checkpoint import FOLDER, SweepCheckpoints, clear_folder, run_key

    # each alpha is saved as it ends: an interrupted sweep, run again, resumes there
    checkpoints = SweepCheckpoints(out / FOLDER, run_key(problem, settings, library_sha))

    def resumed(k, a):
        print(f"alpha {a:.2f}: resumed from {checkpoints.path(k)}", file=sys.stderr)

    sw = sweep(problem, settings, problem.target.alpha, progress=progress, log_dir=out / "cma",
               checkpoints=checkpoints, resumed=resumed)
    entries = []
    for k, d in enumerate(sw.designs):
        r = design_record(d, library_path=library_path, library_sha256=library_sha)
        entries.append({"alpha": float(sw.alpha[k]), "Z": r["Z"], "Z1": float(sw.Z1[k]),
                        "Z2": float(sw.Z2[k]), "pareto": bool(sw.pareto[k]), "feasible": r["feasible"],
                        "tubes": r["tubes"], "thickness_mm": r["thickness_mm"],
                        "pulses": [{key: resp[key] for key in ("P_input", "T_input", "p_input_kPa", "t_input_s")}
                                   for resp in r["responses"]],
                        "generations": r["optimiser"]["generations"],
                        "evaluations": r["optimiser"]["evaluations"], "seed": r["optimiser"]["seed"],
                        "wall_time_s": r["optimiser"]["wall_time_s"]})
    # Every alpha's weighted objective at every design of the sweep (no simulation): a
    # run stuck in a local optimum shows up as a design beaten by a neighbour's.
    feas = np.array([e["feasible"] for e in entries])
    for k, e in enumerate(entries):
        w = np.where(feas, e["alpha"] * sw.Z1 + (1 - e["alpha"]) * sw.Z2, np.inf)
        j = int(np.argmin(w))
        e["best_design_of_sweep"] = {"alpha_index": j, "alpha": float(sw.alpha[j]), "Z": float(w[j])}
    c = sw.compromise
    extra = {"multi_objective": {"alpha_sweep": entries, "compromise_index": c,
                                 "compromise_alpha": float(sw.alpha[c]),
                                 "compromise_rule": "smallest Z1 + Z2 among the sweep's feasible optima"},
             "total_wall_time_s": time.perf_counter() - t0,
             "files": {"pareto_png": "pareto.png"}}
    rec = write_outputs(sw.designs[c], out, library_path, library_sha, extra=extra,
                        more={"pareto.png": lambda path: plots.save_pareto(path, sw.Z1, sw.Z2, sw.alpha,
                                                                           sw.pareto, c)})
    if any(e["feasible"] for e in entries):
        print(f"{rec['name']}: compromise alpha = {sw.alpha[c]:g}: Z1 = {sw.Z1[c]:.5f}, Z2 = {sw.Z2[c]:.5f}"
              f"{_weight_note(rec)}")
    else:
        print(f"{rec['name']}: no alpha found a feasible design (all penalised); "
              "raise population or max_generations", file=sys.stderr)
    for e in entries:
        b = e["best_design_of_sweep"]
        beaten = (f"  (alpha {b['alpha']:g}'s design does better: {b['Z']:.4f} < {e['Z']:.4f})"
                  if e["feasible"] and b["Z"] < e["Z"] - 1e-9 else "")
        print(f"  alpha {e['alpha']:.2f}: Z1 = {e['Z1']:.4f}  Z2 = {e['Z2']:.4f}"
              f"{'  (pareto)' if e['pareto'] else ''}{'' if e['feasible'] else '  (infeasible)'}{beaten}")
    _print_warnings(rec)
    print(f"wrote {', '.join(str(out / f) for f in ['design.json', *sorted(rec['files'].values())])}")
    clear_folder(out / FOLDER)  # the sweep is written: nothing left to resume
    return 0 if any(e["feasible"] for e in entries) else 1
