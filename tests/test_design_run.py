"""End-to-end design runs on a synthetic library: reproducibility, recovery, round trip."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("network.batch")

from actuator_fe.library import read_library, write_synthetic_library  # noqa: E402
from design.evaluate import build_problem, evaluate  # noqa: E402
from design.optimiser import OptimiserSettings  # noqa: E402
from design.results_io import design_warnings  # noqa: E402
from design.solve import analyse, solve  # noqa: E402
from design.targets import ResponseTarget, Target, load_target  # noqa: E402


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    return write_synthetic_library(tmp_path_factory.mktemp("lib") / "synthetic.h5")


@pytest.fixture(scope="module")
def interp(library):
    return read_library(library).interpolator()


def _two_actuators(**kw):
    return Target(name="pair", responses=(ResponseTarget(K_max=np.array([1.0, 1.0]),
                                                         T_max=np.array([0.2, 0.4])),),
                  thickness_mm=np.array([4.0, 3.0]),
                  bounds={"xi": (20.0, 1000.0), "P_input": (0.0, 4.0)}, **kw)


@pytest.fixture(scope="module")
def recovery(interp):
    """A design drawn at random (then fixed) and the target made of its simulated peaks."""
    base = _two_actuators()
    problem = build_problem(base, interp)
    x_true = problem.space.to_unit({"xi": [[50.0, 33.0]], "P_input": [[2.2]], "T_input": [[0.12]]})[0]
    truth = analyse(problem, x_true)
    assert truth.evaluation.feasible[0]
    t = truth.evaluation.terms[0]
    target = base.replace(responses=(ResponseTarget(K_max=t.K_max[0], T_max=t.T_at_max[0]),))
    problem2 = build_problem(target, interp)
    return problem2, x_true, analyse(problem2, x_true).evaluation.Z[0]


def test_same_seed_same_design_different_seed_converges(recovery):
    problem, _, Z_true = recovery
    s = OptimiserSettings(seed=11, population=12, max_generations=50)
    a = solve(problem, s)
    b = solve(problem, s)
    assert np.array_equal(a.x, b.x) and a.optimisation.Z == b.optimisation.Z
    assert np.array_equal(a.optimisation.history.best_Z, b.optimisation.history.best_Z)
    c = solve(problem, OptimiserSettings(seed=12, population=12, max_generations=50))
    assert not np.array_equal(a.x, c.x)
    for d in (a, c):  # both seeds approach the known optimum
        assert d.evaluation.feasible[0]
        assert d.evaluation.Z[0] <= Z_true + 0.03


def test_infeasible_candidates_get_ordered_finite_penalties(interp):
    problem = build_problem(load_target("fig5a"), interp)
    U = np.random.default_rng(0).uniform(size=(40, problem.space.n_var))
    U[:, -2] = np.linspace(0.3, 1.0, 40)          # strong pulses leave the library's range
    ev = evaluate(problem, U)
    assert np.all(np.isfinite(ev.Z))
    bad = ~ev.feasible
    assert bad.any()
    assert ev.Z[bad].min() > problem.Z_bound          # every infeasible ranks below feasible
    assert all(m for m, f in zip(ev.messages, ev.feasible) if not f)


def test_reynolds_limit_makes_fast_tubes_infeasible(interp):
    """The optional constraint: with reynolds_limit, a candidate whose tubes' peak Re exceed
    it is infeasible (penalised above every feasible Z, with a message naming the tube);
    the others keep their Z exactly."""
    from network.tube_laws import reynolds_number

    free = build_problem(load_target("fig5a").replace(mode="physical"), interp)
    U = np.random.default_rng(1).uniform(size=(60, free.space.n_var))
    U[:, -2] = np.linspace(0.05, 0.4, 60)  # pulses mostly inside the library's range
    ev0 = evaluate(free, U)
    re0 = reynolds_number(ev0.peak_flow_m3_s, 0.381e-3).max(axis=1)
    limit = float(np.median(re0[ev0.feasible]))
    ev = evaluate(build_problem(free.target.replace(reynolds_limit=limit), interp), U)
    fast = ev0.feasible & (re0 > limit)
    assert fast.any() and (ev0.feasible & ~fast).any()
    assert not ev.feasible[fast].any() and ev.feasible[ev0.feasible & ~fast].all()
    assert np.array_equal(ev.Z[ev.feasible], ev0.Z[ev.feasible])
    assert ev.Z[fast].min() > free.Z_bound
    assert all(f"> reynolds_limit = {limit:g}" in ev.messages[j] for j in np.nonzero(fast)[0])
    # further above the limit (summed over the tubes) ranks worse
    over = np.maximum(reynolds_number(ev0.peak_flow_m3_s, 0.381e-3) / limit - 1.0, 0.0).sum(axis=1)[fast]
    assert np.all(np.diff(ev.Z[fast][np.argsort(over)]) > 0)


def test_tau_weight_sets_w_in_the_objective(interp):
    """Z = sum(d_i + w tau_i) with the target's tau_weight (default the paper's 1/4), for
    the same simulated candidates; infeasible ones stay above every feasible Z."""
    base = build_problem(load_target("fig5a").replace(mode="physical"), interp)
    assert base.target.tau_weight == 0.25
    U = np.random.default_rng(2).uniform(size=(30, base.space.n_var))
    U[:, -2] = np.linspace(0.05, 0.4, 30)
    ev = {w: evaluate(build_problem(base.target.replace(tau_weight=w), interp), U) for w in (0.0, 0.25, 2.0)}
    ok = ev[0.25].feasible
    assert ok.any() and (~ok).any()
    t = ev[0.25].terms[0]
    for w, e in ev.items():
        assert np.array_equal(e.feasible, ok)
        assert np.allclose(e.Z[ok], (t.d.sum(axis=1) + w * t.tau.sum(axis=1))[ok], rtol=1e-12, atol=0)
        assert e.Z[~ok].min() > e.Z[ok].max()
    # the penalty bound has w's share too: Z_bound = sum_i (|dK, dT|_max + w), tau_i <= 1
    bounds = {w: build_problem(base.target.replace(tau_weight=w), interp).Z_bound for w in (0.0, 2.0)}
    assert bounds[2.0] - bounds[0.0] == pytest.approx(2.0 * base.target.n_act, rel=1e-12)


def test_recovery_of_a_random_design(recovery):
    # The designer must find a design at least as good as the one that made the target
    # (within the objective's grid accuracy, 1e-3).
    problem, x_true, Z_true = recovery
    found = solve(problem, OptimiserSettings(seed=1, population=16, max_generations=120))
    assert found.evaluation.Z[0] <= Z_true + 1e-3


def test_design_json_system_toml_simulate_round_trip(tmp_path, library, interp):
    from design.cli_run import write_outputs
    from network.__main__ import main as network_main

    problem = build_problem(_two_actuators(), interp)
    x = problem.space.to_unit({"xi": [[50.0, 33.0]], "P_input": [[2.2]], "T_input": [[0.12]]})[0]
    design = analyse(problem, x)
    rec = write_outputs(design, tmp_path, library, "sha")
    for name in ("design.json", "system.toml", "response.png"):
        assert (tmp_path / name).is_file()
    on_disk = json.loads((tmp_path / "design.json").read_text())
    assert on_disk["Z"] == pytest.approx(rec["Z"])
    assert network_main(["simulate", str(tmp_path / "system.toml"), "--out", str(tmp_path / "net")]) == 0
    net = json.loads((tmp_path / "net" / "response.json").read_text())
    for a, b in zip(on_disk["actuators"], net["actuators"]):
        assert b["K_max"] == pytest.approx(a["K_max"], abs=1e-3)
        assert b["T_at_max"] == pytest.approx(a["T_at_max"], abs=1e-3)
    # The paper-mode design re-simulated with the recovered lengths (minor-loss law).
    assert on_disk["physical_check"]["possible"]
    phys = tmp_path / "system-physical.toml"
    assert network_main(["simulate", str(phys), "--out", str(tmp_path / "net2")]) == 0
    net2 = json.loads((tmp_path / "net2" / "response.json").read_text())
    assert (net["name"], net2["name"]) == ("pair", "pair-physical")  # default folders out/pair, out/pair-physical
    for a, b in zip(on_disk["physical_check"]["actuators"], net2["actuators"]):
        assert b["K_max"] == pytest.approx(a["K_max"], abs=1e-3)


def test_an_interrupt_while_the_results_are_written_leaves_the_previous_set(tmp_path, library, interp,
                                                                           monkeypatch):
    """The run's files are renamed together once all are written: a Ctrl-C while a figure
    is drawn leaves the previous run's design.json and system.toml (or, in a new folder,
    nothing), never this run's first files beside the old design.json, nor a temporary."""
    from design import plots
    from design.cli_run import write_outputs

    problem = build_problem(_two_actuators(), interp)
    designs = [analyse(problem, problem.space.to_unit({"xi": [[50.0, 33.0]], "P_input": [[2.2]],
                                                       "T_input": [[p]]})[0]) for p in (0.12, 0.16)]
    write_outputs(designs[0], tmp_path / "old", library, "sha")
    before = {f.name: f.read_bytes() for f in (tmp_path / "old").iterdir()}
    assert {"design.json", "system.toml", "response.png"} <= set(before)

    def interrupted(path, panels):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "save_response", interrupted)
    for folder in ("old", "new"):
        with pytest.raises(KeyboardInterrupt):
            write_outputs(designs[1], tmp_path / folder, library, "sha")
    assert {f.name: f.read_bytes() for f in (tmp_path / "old").iterdir()} == before
    assert list((tmp_path / "new").iterdir()) == []


def test_cli_run_writes_everything(tmp_path, library, capsys):
    from design.__main__ import main

    target = tmp_path / "pair.toml"
    target.write_text('name = "pair"\nthickness_mm = [4.0, 3.0]\nK_max = [0.6, 1.1]\n'
                      'T_max = [0.12, 0.14]\npopulation = 8\nmax_generations = 4\nseed = 3\n')
    out = tmp_path / "res"
    rc = main(["run", str(target), "--library", str(library), "--out", str(out)])
    err = capsys.readouterr().err
    assert sum(line.startswith("generation ") for line in err.splitlines()) == 4
    assert "best Z" in err and "sigma" in err and "max std" in err
    rec = json.loads((out / "design.json").read_text())
    assert rc == (0 if rec["feasible"] else 1)  # 1 with a line on stderr: no feasible design
    for key in ("name", "Z", "actuators", "tubes", "thickness_mm", "p_input_kPa", "t_input_s",
                "optimiser", "library"):
        assert key in rec
    assert rec["optimiser"]["generations"] == 4 and rec["optimiser"]["evaluations"] == 32
    # Four generations are not enough here, and the run says so.
    assert rec["optimiser"]["still_improving"] and "raise max_generations" in err
    assert {"d", "tau", "K_max", "T_at_max", "target_K", "target_T"} <= set(rec["actuators"][0])
    assert {"xi", "length_cm", "radius_mm"} <= set(rec["tubes"][0])
    assert len(rec["library"]["sha256"]) == 64
    for name in ("system.toml", "response.png", "convergence.png"):
        assert (out / name).is_file()
    assert any((out / "cma").iterdir())          # pycma's files in the run folder
    assert main(["sensitivity", str(out), "--n-pressure", "4", "--n-duration", "3"]) == 0
    assert (out / "sensitivity.png").is_file()
    # the library is recorded absolute, so the design maps from any working directory
    assert rec["library"]["path"] == str(Path(library).resolve())
    # tubes beyond the tube laws' laminar range and variables on a bound are flagged
    for t in rec["tubes"]:
        assert t["laminar"] == (t["peak_reynolds"] <= 2300)
    assert rec["warnings"] == design_warnings(rec)
    assert all(f"warning: {w}" in err for w in rec["warnings"])


def test_sensitivity_refuses_a_library_that_is_not_the_designs(tmp_path, library, capsys):
    """A design whose recorded library is gone is not mapped on the shipped one without
    --library: a wrong map with a warning was the old behaviour."""
    from design.__main__ import main

    target = tmp_path / "pair.toml"
    target.write_text('name = "pair"\nthickness_mm = [4.0, 3.0]\nK_max = [0.6, 1.1]\n'
                      'T_max = [0.12, 0.14]\npopulation = 8\nmax_generations = 2\nseed = 3\n')
    out = tmp_path / "res"
    main(["run", str(target), "--library", str(library), "--out", str(out), "--quiet"])
    rec = json.loads((out / "design.json").read_text())
    rec["library"]["path"] = str(tmp_path / "moved.h5")
    (out / "design.json").write_text(json.dumps(rec))
    capsys.readouterr()
    grid = ["--n-pressure", "3", "--n-duration", "2"]
    assert main(["sensitivity", str(out), *grid]) == 2
    err = capsys.readouterr().err
    assert "is not the design's" in err and "--library" in err and len(err.strip().splitlines()) == 1
    assert not (out / "sensitivity.png").exists()
    assert main(["sensitivity", str(out), "--library", str(library), *grid]) == 0


def test_tau_weight_from_the_command_line_to_design_json_and_the_sensitivity_map(tmp_path, library, capsys):
    from design.__main__ import main
    from design.sensitivity import design_from_record

    target = tmp_path / "pair.toml"
    target.write_text('name = "pair"\nthickness_mm = [4.0, 3.0]\nK_max = [0.6, 1.1]\n'
                      'T_max = [0.12, 0.14]\npopulation = 8\nmax_generations = 2\nseed = 3\n'
                      'mode = "physical"\n[bounds]\nP_input = [0.0, 2.0]\n')
    out = tmp_path / "res"
    assert main(["run", str(target), "--library", str(library), "--out", str(out), "--quiet",
                 "--tau-weight", "0"]) == 0
    assert "(tau_weight w = 0)" in capsys.readouterr().out
    rec = json.loads((out / "design.json").read_text())
    assert rec["tau_weight"] == 0.0
    assert rec["Z"] == pytest.approx(sum(a["d"] for a in rec["actuators"]), rel=1e-9)
    problem, cand = design_from_record(rec, read_library(library).interpolator())
    assert problem.target.tau_weight == 0.0
    # the map scores with the design's w: at the design's own pulse it gives its Z (sum d),
    # and the paper's w adds the times above threshold
    from design.sensitivity import sensitivity_map

    point = ([rec["p_input_kPa"]], [rec["t_input_s"]])
    z0 = sensitivity_map(problem, cand, *point).Z[0, 0]
    rec_paper = {**rec, "tau_weight": 0.25}
    z25 = sensitivity_map(*design_from_record(rec_paper, read_library(library).interpolator()), *point).Z[0, 0]
    assert z0 == pytest.approx(rec["Z"], abs=2e-3)
    assert z25 - z0 == pytest.approx(0.25 * sum(a["tau"] for a in rec["actuators"]), abs=2e-3)
    assert z25 - z0 > 0.01
    assert main(["run", str(target), "--library", str(library), "--out", str(out), "--quiet",
                 "--tau-weight", "-1"]) == 2
    assert "tau_weight must be a number >= 0" in capsys.readouterr().err


def test_sensitivity_keeps_to_the_designs_reynolds_limit(tmp_path, library, capsys):
    """Grid points whose peak Re exceed the design's reynolds_limit are marked, and the
    smallest Z is taken over the others."""
    from design.__main__ import main

    target = tmp_path / "pair.toml"
    target.write_text('name = "pair"\nthickness_mm = [4.0, 3.0]\nK_max = [0.6, 1.1]\n'
                      'T_max = [0.12, 0.14]\npopulation = 8\nmax_generations = 2\nseed = 3\n')
    out = tmp_path / "res"
    main(["run", str(target), "--library", str(library), "--out", str(out), "--quiet"])
    grid = ["--n-pressure", "6", "--n-duration", "4", "--p-max-kPa", "8", "--t-max-s", "1.5"]
    assert main(["sensitivity", str(out), *grid]) == 0
    free = json.loads((out / "sensitivity.json").read_text())
    assert free["reynolds_limit"] is None
    re = np.array(free["peak_reynolds"], dtype=float)
    limit = float(np.nanmedian(re))
    rec = json.loads((out / "design.json").read_text())
    rec["reynolds_limit"] = limit  # as if the run had been constrained so
    (out / "design.json").write_text(json.dumps(rec))
    capsys.readouterr()
    assert main(["sensitivity", str(out), *grid]) == 0
    printed = capsys.readouterr().out
    smap = json.loads((out / "sensitivity.json").read_text())
    Z = np.array(smap["Z"], dtype=float)
    over = re > limit
    assert smap["reynolds_limit"] == limit and over.any() and (re <= limit).any()
    assert np.array_equal(np.array(smap["peak_reynolds"], dtype=float), re, equal_nan=True)
    assert f"{np.count_nonzero(over)} exceeded the design's reynolds_limit = {limit:g}" in printed
    assert f"smallest Z = {np.nanmin(np.where(over, np.nan, Z)):.4f}" in printed
    assert np.nanmin(np.where(over, np.nan, Z)) >= np.nanmin(Z)


def test_warnings_name_fast_tubes_and_variables_on_a_bound():
    from design.results_io import at_bounds

    got = at_bounds([0.0002, 0.5, 0.9995, 0.002], ["a", "b", "c", "d"])
    assert [(b["label"], b["side"]) for b in got] == [("a", "lower"), ("c", "upper")]
    rec = {"tubes": [{"index": 1, "peak_reynolds": 4186.0, "laminar": False},
                     {"index": 2, "peak_reynolds": 1292.0, "laminar": True}],
           "optimiser": {"at_bounds": got}}
    rec["actuators"] = [{"index": 1, "thickness_mm": 4.0, "dV_max_reached": 26.0, "dV_library_range": 26.7},
                        {"index": 2, "thickness_mm": 2.9, "dV_max_reached": 20.0, "dV_library_range": 31.8}]
    w = design_warnings(rec)
    assert len(w) == 3 and w[0].startswith("tube 1: peak Re = 4186 > 2300")
    assert w[1].startswith("actuator 1 fills to dV = 26, 97% of the library's range at t = 4 mm")
    assert w[2].startswith("on a bound: a (lower), c (upper); the optimum may lie beyond it: widen")
    assert design_warnings({"tubes": rec["tubes"][1:], "actuators": rec["actuators"][1:],
                            "optimiser": {"at_bounds": []}}) == []
    two = {"tubes": [], "responses": [{"label": "target 2", "actuators": rec["actuators"]}]}
    assert design_warnings(two) == [w[1].replace("actuator 1 fills", "actuator 1 (target 2) fills")]


def test_multi_objective_sweep_small(tmp_path, library, capsys):
    from design.__main__ import main

    target = tmp_path / "two.toml"
    target.write_text('name = "two"\nthickness_mm = [4.0, 3.0]\nalpha = [0.0, 0.5, 1.0]\n'
                      'population = 8\nmax_generations = 4\n'
                      '[bounds]\nxi = [20.0, 500.0]\nP_input = [0.0, 3.0]\n'
                      '[[responses]]\nK_max = [0.6, 1.1]\nT_max = [0.12, 0.14]\n'
                      '[[responses]]\nK_max = [0.3, 0.5]\nT_max = [0.1, 0.2]\n')
    out = tmp_path / "m"
    assert main(["run", str(target), "--library", str(library), "--out", str(out), "--quiet"]) == 0
    rec = json.loads((out / "design.json").read_text())
    sweep = rec["multi_objective"]["alpha_sweep"]
    assert [e["alpha"] for e in sweep] == [0.0, 0.5, 1.0]
    assert any(e["pareto"] for e in sweep)
    assert len(rec["responses"]) == 2 and len(rec["responses"][0]["actuators"]) == 2
    assert (out / "pareto.png").is_file() and (out / "system-1.toml").is_file()
    wrote = capsys.readouterr().out.strip().splitlines()[-1]  # every file, as design.json lists them
    for f in ("design.json", "pareto.png", "response.png", "convergence.png", "system-1.toml", "system-2.toml"):
        assert str(out / f) in wrote and f in {"design.json", *rec["files"].values()}


def _dies_at(monkeypatch, n):
    """design.solve.evaluate patched to raise KeyboardInterrupt at its n-th call (a run
    interrupted in its n-th generation); returns what puts the real one back."""
    import design.solve

    plain, calls = design.solve.evaluate, []

    def dying(*a, **k):
        calls.append(1)
        if len(calls) == n:
            raise KeyboardInterrupt
        return plain(*a, **k)
    monkeypatch.setattr(design.solve, "evaluate", dying)
    return lambda: monkeypatch.setattr(design.solve, "evaluate", plain)


def _without_times(rec):
    """A design record without what differs between two runs of the same design."""
    if isinstance(rec, dict):
        return {k: _without_times(v) for k, v in rec.items()
                if "wall" not in k and "cpu" not in k and k != "resumed"}
    return [_without_times(v) for v in rec] if isinstance(rec, list) else rec


def test_interrupted_sweep_resumes_to_the_same_designs(tmp_path, library, monkeypatch, capsys):
    """Killed in the third of four alphas, a sweep run again takes the first two from
    their checkpoints, replays the third's saved generation and gives the uninterrupted
    sweep's design.json (times aside)."""
    from design.__main__ import main

    target = tmp_path / "two.toml"
    target.write_text('name = "two"\nthickness_mm = [4.0, 3.0]\nalpha = [0.0, 0.3, 0.7, 1.0]\n'
                      'population = 8\nmax_generations = 4\nmode = "physical"\n'
                      '[[responses]]\nK_max = [0.6, 1.1]\nT_max = [0.12, 0.14]\n'
                      '[[responses]]\nK_max = [0.3, 0.5]\nT_max = [0.1, 0.2]\n')
    args = ["run", str(target), "--library", str(library), "--quiet", "--out"]
    assert main(args + [str(tmp_path / "whole")]) in (0, 1)

    restore = _dies_at(monkeypatch, 10)  # four generations per alpha: in alpha 3's second
    out = tmp_path / "cut"
    assert main(args + [str(out)]) == 130
    saved = sorted(p.name for p in (out / ".resume").iterdir())
    assert saved == ["alpha_00.npz", "alpha_01.npz", "alpha_02.evaluations.npz"]
    assert not (out / "design.json").exists()
    restore()
    capsys.readouterr()
    assert main(args + [str(out)]) in (0, 1)
    assert capsys.readouterr().err.count("resumed from") == 2
    assert not (out / ".resume").exists()  # written: nothing left to resume

    whole = json.loads((tmp_path / "whole" / "design.json").read_text())
    resumed = json.loads((out / "design.json").read_text())
    assert _without_times(resumed) == _without_times(whole)


def test_interrupted_run_resumes_to_the_same_design(tmp_path, library, monkeypatch, capsys):
    """Interrupted in its fourth generation, a run started again replays the three saved
    generations and ends with the uninterrupted run's design.json (times aside)."""
    from design.__main__ import main

    target = tmp_path / "pair.toml"
    target.write_text('name = "pair"\nthickness_mm = [4.0, 3.0]\nK_max = [0.6, 1.1]\nT_max = [0.12, 0.3]\n'
                      'population = 8\nmax_generations = 7\nrestarts = 0\nmode = "physical"\n')
    args = ["run", str(target), "--library", str(library), "--quiet", "--out"]
    assert main(args + [str(tmp_path / "whole")]) in (0, 1)

    restore = _dies_at(monkeypatch, 4)
    out = tmp_path / "cut"
    assert main(args + [str(out)]) == 130
    assert (out / ".resume" / "run.npz").is_file() and not (out / "design.json").exists()
    restore()
    capsys.readouterr()
    assert main(args + [str(out)]) in (0, 1)
    assert "replaying 3 generations" in capsys.readouterr().err
    assert not (out / ".resume").exists()
    assert json.loads((out / "design.json").read_text())["resumed"]["replayed_generations"] == 3
    whole = json.loads((tmp_path / "whole" / "design.json").read_text())
    assert _without_times(json.loads((out / "design.json").read_text())) == _without_times(whole)
    # another seed is another run: its saved values are not replayed
    restore = _dies_at(monkeypatch, 4)
    assert main(args + [str(out), "--seed", "5"]) == 130
    restore()
    capsys.readouterr()
    assert main(args + [str(out)]) in (0, 1)
    assert "replaying" not in capsys.readouterr().err


def test_sweep_checkpoints_are_keyed(tmp_path, interp):
    from dataclasses import replace

    from design.checkpoint import SweepCheckpoints, clear_folder, run_key
    from design.optimiser import minimise

    problem = build_problem(_two_actuators(), interp)
    settings = OptimiserSettings(seed=2, population=6, max_generations=2, restarts=0)
    result = minimise(lambda U: evaluate(problem, U).Z, problem.space.n_var, settings)
    key = run_key(problem, settings, "abc")
    assert key != run_key(problem, replace(settings, seed=3), "abc")
    assert key != run_key(problem, settings, "abd")
    assert key == run_key(problem, replace(settings, log_dir=tmp_path), "abc")  # logs do not count
    store = SweepCheckpoints(tmp_path / ".resume", key)
    store.save(0, 0.5, result)
    back = store.load(0, 0.5)
    assert np.array_equal(back.x, result.x) and back.Z == result.Z
    assert np.array_equal(back.history.best_Z, result.history.best_Z)
    assert store.load(0, 0.4) is None and store.load(1, 0.5) is None
    assert SweepCheckpoints(tmp_path / ".resume", "other").load(0, 0.5) is None
    (tmp_path / ".resume" / "alpha_00.npz").write_bytes(b"truncated")
    assert store.load(0, 0.5) is None  # unreadable: recomputed, not trusted
    clear_folder(store.folder)
    assert not (tmp_path / ".resume").exists()


def test_design_grid_resolves_peaks_to_1e3(recovery):
    # Candidates around a design: the loop's grid (with the peak refinement) against a
    # uniform 40001-point reference of the same integration.
    from design.evaluate import decode, score, simulate

    problem, x_true, _ = recovery
    rng = np.random.default_rng(3)
    U = np.clip(x_true + 0.03 * rng.standard_normal((24, x_true.size)), 0, 1)
    cand = decode(problem, U)
    loop = score(problem, cand, simulate(problem, cand))
    ref = score(problem, cand, simulate(problem, cand, n_out=40001))
    ok = loop.feasible & ref.feasible
    assert ok.sum() >= 12
    a, b = loop.terms[0], ref.terms[0]
    assert np.max(np.abs(a.K_max - b.K_max)[ok]) < 1e-3
    assert np.max(np.abs(a.T_at_max - b.T_at_max)[ok]) < 1e-3


@pytest.mark.parametrize("extra, toml", [
    (["--mode", "physical"], 'thickness_mm = [4.0, 3.0]\n'),
    ([], 'thickness = "free"\n'),
])
def test_physical_mode_and_free_thickness_run(tmp_path, library, extra, toml):
    from design.__main__ import main

    target = tmp_path / "t.toml"
    target.write_text('name = "t"\n' + toml + 'K_max = [0.6, 1.1]\nT_max = [0.12, 0.14]\n'
                      'population = 8\nmax_generations = 3\n[bounds]\nP_input = [0.0, 3.0]\n')
    out = tmp_path / "o"
    rc = main(["run", str(target), "--library", str(library), "--out", str(out), "--quiet", *extra])
    rec = json.loads((out / "design.json").read_text())
    assert rc == (0 if rec["feasible"] else 1)
    if extra:
        assert rec["mode"] == "physical" and rec["tube_law_optimised"] == "minor-loss"
        assert "physical_check" not in rec
        assert all(0.1 <= t["length_cm"] <= 200.0 for t in rec["tubes"])
    else:
        assert all(1.5 <= t <= 4.0 for t in rec["thickness_mm"])
        assert rec["optimiser"]["labels"][2:4] == ["thickness_mm_1", "thickness_mm_2"]


def test_printed_minor_loss_law_designs_and_round_trips(tmp_path, library):
    """tube_law = "minor-loss-printed" (the paper's Eq. S20 as printed) is optimised,
    recorded, and reproduced by the network from system.toml."""
    from design.__main__ import main
    from network.__main__ import main as network_main

    target = tmp_path / "t.toml"
    target.write_text('name = "t"\nthickness_mm = [4.0, 3.0]\nK_max = [0.6, 1.1]\nT_max = [0.12, 0.14]\n'
                      'mode = "physical"\ntube_law = "minor-loss-printed"\npopulation = 8\nmax_generations = 3\n'
                      '[bounds]\nP_input = [0.0, 3.0]\n')
    out = tmp_path / "o"
    assert main(["run", str(target), "--library", str(library), "--out", str(out), "--quiet"]) == 0
    rec = json.loads((out / "design.json").read_text())
    assert rec["tube_law_optimised"] == "minor-loss-printed"
    assert 'tube_law = "minor-loss-printed"' in (out / "system.toml").read_text()
    assert network_main(["simulate", str(out / "system.toml"), "--out", str(tmp_path / "net")]) == 0
    net = json.loads((tmp_path / "net" / "response.json").read_text())
    for a, b in zip(rec["actuators"], net["actuators"]):
        assert b["K_max"] == pytest.approx(a["K_max"], abs=1e-3)
        assert b["T_at_max"] == pytest.approx(a["T_at_max"], abs=1e-3)


def test_branched_network_designs_and_round_trips(tmp_path, library, interp):
    """A tree (two branches from the source) is designed, recorded with its tubes'
    ends, reproduced by the network from system.toml, and mapped by the sensitivity."""
    from design.__main__ import main
    from design.cli_run import write_outputs
    from design.sensitivity import design_from_record
    from network.__main__ import main as network_main

    toml = ('name = "tree"\nthickness_mm = [2.0, 1.5, 1.5]\nK_max = [0.6, 0.8, 0.7]\n'
            'T_max = [0.12, 0.14, 0.3]\ntopology = ["source", "source", "a2"]\n'
            'mode = "physical"\npopulation = 8\nmax_generations = 3\n[bounds]\nP_input = [0.0, 3.0]\n')
    (tmp_path / "tree.toml").write_text(toml)
    ends = [("source", "a1"), ("source", "a2"), ("a2", "a3")]
    assert main(["run", str(tmp_path / "tree.toml"), "--library", str(library), "--out", str(tmp_path / "o"),
                 "--quiet"]) == 0
    rec = json.loads((tmp_path / "o" / "design.json").read_text())
    assert [(t["from"], t["to"]) for t in rec["tubes"]] == ends
    assert design_from_record(rec, interp)[0].topology.tubes == tuple(ends)
    # The round trip on a fixed design whose three peaks are well defined.
    problem = build_problem(load_target(str(tmp_path / "tree.toml")), interp)
    x = problem.space.to_unit({"length_cm": [[40.0, 5.0, 100.0]], "P_input": [[1.0]], "T_input": [[0.06]]})[0]
    rec = write_outputs(analyse(problem, x), tmp_path / "fixed", library, "sha")
    assert rec["feasible"] and min(a["K_max"] for a in rec["actuators"]) > 0.5
    assert rec["actuators"][2]["T_at_max"] > 0.065  # a3 peaks after the pulse, through a2
    system = (tmp_path / "fixed" / "system.toml").read_text()
    assert system.count('from = "source"') == 2 and 'from = "a2"' in system
    assert network_main(["simulate", str(tmp_path / "fixed" / "system.toml"), "--out", str(tmp_path / "net")]) == 0
    net = json.loads((tmp_path / "net" / "response.json").read_text())
    for a, b in zip(rec["actuators"], net["actuators"]):
        assert b["K_max"] == pytest.approx(a["K_max"], abs=1e-3)
        assert b["T_at_max"] == pytest.approx(a["T_at_max"], abs=1e-3)


@pytest.mark.parametrize("n_var", [6, 42])
def test_convergence_plot_of_few_and_many_variables(tmp_path, n_var):
    """One panel per variable up to PANELS_MAX_VARIABLES, two shared panels beyond."""
    from design.plots import PANELS_MAX_VARIABLES, save_convergence

    rng = np.random.default_rng(0)
    n_gen = 12
    best = np.sort(rng.uniform(1, 2, n_gen))[::-1]
    history = {"best_Z": best, "median_Z": best + 0.5, "best_so_far": np.minimum.accumulate(best),
               "mean": rng.uniform(size=(n_gen, n_var)), "std": rng.uniform(0.01, 0.4, (n_gen, n_var)),
               "run": np.r_[np.zeros(6, int), np.ones(6, int)]}
    path = save_convergence(tmp_path / "c.png", history, [f"v{j}" for j in range(n_var)],
                            design_x=np.full(n_var, 0.5))
    import matplotlib.image as mpimg
    height = mpimg.imread(path).shape[0]
    # 2.6 in per row of panels at 120 dpi: a poster of 12 rows for 42 panels, two rows instead
    assert (height < 800) == (n_var > PANELS_MAX_VARIABLES)


def test_no_feasible_design_exits_1_and_says_so(tmp_path, library, capsys):
    from design.__main__ import main

    target = tmp_path / "t.toml"  # pulses that always overinflate: nothing is feasible
    target.write_text('name = "t"\nthickness_mm = [4.0, 3.0]\nK_max = [0.6, 1.1]\nT_max = [0.12, 0.14]\n'
                      'population = 8\nmax_generations = 2\n[bounds]\nP_input = [20.0, 25.0]\n'
                      'T_input = [0.2, 0.25]\n')
    out = tmp_path / "o"
    assert main(["run", str(target), "--library", str(library), "--out", str(out), "--quiet"]) == 1
    assert "no feasible design found" in capsys.readouterr().err
    rec = json.loads((out / "design.json").read_text())
    assert not rec["feasible"] and rec["message"]


def test_checkpoints_never_stop_a_run(tmp_path, library, monkeypatch):
    """A checkpoint that cannot be written (here `.resume` is a file) is a warning; the
    run finishes and the clean-up removes the blocker. Other code gives another key."""
    import design.checkpoint
    from design.__main__ import main
    from design.checkpoint import run_key

    target = tmp_path / "pair.toml"
    target.write_text('name = "pair"\nthickness_mm = [4.0, 3.0]\nK_max = [0.6, 1.1]\nT_max = [0.12, 0.3]\n'
                      'population = 6\nmax_generations = 3\nrestarts = 0\nmode = "physical"\n')
    out = tmp_path / "o"
    out.mkdir()
    (out / ".resume").write_text("in the way")
    restore = _dies_at(monkeypatch, 2)
    with pytest.warns(UserWarning, match="cannot write the checkpoint"):
        assert main(["run", str(target), "--library", str(library), "--quiet", "--out", str(out)]) == 130
    restore()
    assert main(["run", str(target), "--library", str(library), "--quiet", "--out", str(out)]) in (0, 1)
    assert (out / "design.json").is_file() and not (out / ".resume").exists()

    problem = build_problem(load_target(str(target)), read_library(library).interpolator())
    settings = OptimiserSettings()
    key = run_key(problem, settings, "abc")
    monkeypatch.setattr(design.checkpoint, "code_digest", lambda: "other code")
    assert run_key(problem, settings, "abc") != key


def test_sigterm_saves_the_checkpoint(tmp_path, library):
    import subprocess
    import sys

    target = tmp_path / "long.toml"
    target.write_text('name = "long"\nthickness_mm = [4.0, 3.0]\nK_max = [0.6, 1.1]\nT_max = [0.12, 0.3]\n'
                      'population = 6\nmax_generations = 100000\nrestarts = 0\nmode = "physical"\n')
    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "design", "run", str(target), "--library", str(library),
                             "--out", str(out)], stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stderr:
            if line.startswith("generation    3"):
                break
        proc.terminate()
        rc = proc.wait(timeout=120)
    finally:
        proc.kill()
    assert rc == 130
    assert (out / ".resume" / "run.npz").is_file() and not (out / "design.json").exists()
