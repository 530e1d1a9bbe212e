"""Target files: the shipped ones load; bad ones give one line and exit status 2."""

import numpy as np
import pytest

from design.__main__ import main
from design.targets import ResponseTarget, TargetError, load_target, shipped_names


@pytest.fixture(scope="module")
def synthetic_library(tmp_path_factory):
    from actuator_fe.library import write_synthetic_library
    return write_synthetic_library(tmp_path_factory.mktemp("lib") / "synthetic.h5")


def test_shipped_targets_load():
    names = shipped_names()
    assert {"fig5a", "fig5e", "s14", "s14-free", "fig6", "forty"} <= set(names)
    forty = load_target("forty")
    assert forty.n_act == 40 and forty.network_topology().tubes[10] == ("source", "a11")
    t = load_target("fig5a")
    assert t.n_act == 4 and np.allclose(t.responses[0].T_max, [0.1, 0.3, 0.5, 0.7])
    assert load_target("s14-free").free_thickness
    six = load_target("fig6")
    assert six.multi and len(six.alpha) >= 11


def test_any_number_of_actuators(tmp_path):
    p = tmp_path / "two.toml"
    p.write_text('name = "two"\nthickness_mm = [4.0, 2.0]\nK_max = [0.5, 0.7]\nT_max = [0.2, 0.4]\n')
    t = load_target(str(p))
    assert t.n_act == 2 and t.tube_radius_mm.shape == (2,)


def test_tree_topology_from_toml(tmp_path):
    p = tmp_path / "tree.toml"
    p.write_text('name = "tree"\nthickness_mm = [4.0, 3.0, 2.0]\nK_max = [0.5, 0.5, 0.5]\n'
                 'T_max = [0.1, 0.2, 0.3]\ntopology = ["source", "source", "a2"]\n')
    top = load_target(str(p)).network_topology()
    assert top.tubes == (("source", "a1"), ("source", "a2"), ("a2", "a3"))
    # Spelling the chain out is the chain: the same (empty) record, the same network.
    chain = load_target(str(p)).replace(topology=["source", "a1", "a2"])
    assert chain.topology == () and chain.network_topology() == load_target(str(p)).replace(
        topology="chain").network_topology()


_THREE = 'thickness_mm = [4.0, 3.0, 2.0]\nK_max = [0.5, 0.5, 0.5]\nT_max = [0.1, 0.2, 0.3]\n'
BAD = {
    "topology_name": _THREE + 'topology = "star"\n',
    "topology_length": _THREE + 'topology = ["source", "a1"]\n',
    "topology_node": _THREE + 'topology = ["source", "a1", "a7"]\n',
    "topology_self": _THREE + 'topology = ["source", "a2", "a2"]\n',
    "topology_loop": _THREE + 'topology = ["source", "a3", "a2"]\n',
    "topology_type": _THREE + 'topology = 3\n',
    "topology_empty": _THREE + 'topology = []\n',
    "diagonal_one": _THREE + 'diagonal_generations = 1\n',
    "diagonal_negative": _THREE + 'diagonal_generations = -5\n',
    "lengths": 'thickness_mm = [4.0, 2.9]\nK_max = [1.0, 1.0, 1.0]\nT_max = [0.1, 0.3, 0.5]\n',
    "K_range": 'thickness_mm = [4.0]\nK_max = [-0.5]\nT_max = [0.1]\n',
    "T_range": 'thickness_mm = [4.0]\nK_max = [0.5]\nT_max = [1.5]\n',
    "unknown_key": 'thickness_mm = [4.0]\nK_max = [0.5]\nT_max = [0.1]\ncolour = "red"\n',
    "thickness_design_range": 'thickness_mm = [5.0]\nK_max = [0.5]\nT_max = [0.1]\n',
    "not_toml": 'thickness_mm = [4.0\n',
    "bad_mode": 'thickness_mm = [4.0]\nK_max = [0.5]\nT_max = [0.1]\nmode = "magic"\n',
    "missing_T": 'thickness_mm = [4.0]\nK_max = [0.5]\n',
    "bad_bounds": 'thickness_mm = [4.0]\nK_max = [0.5]\nT_max = [0.1]\n[bounds]\nxi = [100, 10]\n',
    "tau_weight_negative": 'thickness_mm = [4.0]\nK_max = [0.5]\nT_max = [0.1]\ntau_weight = -0.1\n',
    "tau_weight_bool": 'thickness_mm = [4.0]\nK_max = [0.5]\nT_max = [0.1]\ntau_weight = true\n',
    "tau_weight_nan": 'thickness_mm = [4.0]\nK_max = [0.5]\nT_max = [0.1]\ntau_weight = nan\n',
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_target_raises(tmp_path, case):
    p = tmp_path / f"{case}.toml"
    p.write_text(BAD[case])
    with pytest.raises(TargetError):
        load_target(str(p))


@pytest.mark.parametrize("case", ["lengths", "unknown_key", "T_range", "topology_loop", "tau_weight_negative"])
def test_bad_target_cli_exit_2(tmp_path, capsys, case, synthetic_library):
    p = tmp_path / f"{case}.toml"
    p.write_text(BAD[case])
    rc = main(["run", str(p), "--library", str(synthetic_library), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and "error" in err and "Traceback" not in err


@pytest.mark.parametrize("text, message", [
    ('thickness_mm = [4.0]\nT_max = [0.1]\n[bounds]\nP_input = [0, 3]\nK_max = [0.5]\n',
     "missing K_max (K_max is a top-level key: in TOML every key after a [bounds] header belongs to that table"),
    ('thickness_mm = [4.0]\nK_max = [0.5]\nT_max = [0.1]\n[bounds]\nP_input = [0, 3]\nseed = 3\n',
     "unknown bounds key 'seed'; known: ['P_input', 'T_input', 'length_cm', 'thickness_mm', 'xi'] (seed is a "
     "top-level key"),
    ('[bounds]\nthickness_mm = [4.0, 3.0]\nK_max = [0.5, 0.5]\nT_max = [0.1, 0.2]\n', "[bounds] header"),
    ('thickness_mm = [4.0]\n[[responses]]\nK_max = [0.5]\nT_max = [0.1]\naardvark = 1\npopulation = 8\n',
     "responses[0]: unknown key(s) ['aardvark', 'population']; known: ['K_max', 'T_max', 'name'] "
     "(population is a top-level "
     "key: in TOML every key after a [[responses]] header belongs to that table; top-level keys go above it)"),
    ('K_max = [0.5]\nT_max = [0.1]\n[bounds]\nthickness_mm = [2.0, 3.0]\nthickness = "free"\n',
     'missing thickness_mm (or thickness = "free") (thickness is a top-level key: in TOML every key after a '
     '[bounds] header'),
    ('K_max = [0.5]\nT_max = [0.1]\n[bounds]\nthickness_mm = [4.0]\n',
     "(thickness_mm under [bounds] bounds free thicknesses; the actuators' thickness_mm, or thickness = "
     '"free", is a top-level key and goes above [bounds])'),
    ('thickness_mm = [4.0]\nT_max = [0.1]\n', "missing K_max"),
])
def test_a_setting_written_below_a_table_header_is_named_as_such(tmp_path, text, message):
    """TOML puts every key after [bounds] into that table: the error says so, rather than
    "missing K_max" alone (a review's finding); without a table there is no hint."""
    p = tmp_path / "t.toml"
    p.write_text(text)
    with pytest.raises(TargetError) as err:
        load_target(str(p))
    assert message in str(err.value)
    assert ("top-level" in str(err.value)) == ("[" in text.replace("= [", ""))


def test_thickness_outside_library_exit_2(tmp_path, capsys):
    from actuator_fe.library import write_synthetic_library
    lib = write_synthetic_library(tmp_path / "narrow.h5", thicknesses_m=[2.5e-3, 3.0e-3, 4.0e-3])
    p = tmp_path / "t.toml"
    p.write_text('thickness_mm = [4.0, 1.5]\nK_max = [0.5, 0.5]\nT_max = [0.1, 0.3]\n')
    rc = main(["run", str(p), "--library", str(lib), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "outside the library" in err and len(err.splitlines()) == 1
    assert str(p) in err and "actuator a2" in err  # the file named, the actuator counted from 1
    p.write_text('thickness = "free"\nK_max = [0.5, 0.5]\nT_max = [0.1, 0.3]\n[bounds]\nthickness_mm = [2.0, 4.0]\n')
    rc = main(["run", str(p), "--library", str(lib), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and str(p) in err and "bounds.thickness_mm" in err and len(err.splitlines()) == 1


def test_unknown_name_and_missing_library_exit_2(tmp_path, capsys):
    assert main(["run", "no-such-target", "--out", str(tmp_path)]) == 2
    assert main(["run", "fig5a", "--library", str(tmp_path / "none.h5"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all("error" in e for e in err)


def test_design_never_imports_the_fe_stack():
    import subprocess
    import sys
    code = ("import sys, design.cli_run, design.cli_sensitivity, design.evaluate, design.multi, "
            "design.plots, design.sensitivity, design.solve, design.results_io; "
            "print(any(m.split('.')[0] in ('gmsh', 'skfem') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_unreachable_curvature_warns_and_still_designs(tmp_path):
    """A K* above the library's reach is a one-line warning, not an error."""
    import subprocess
    import sys

    from actuator_fe.library import write_synthetic_library

    lib = write_synthetic_library(tmp_path / "lib.h5")
    target = tmp_path / "far.toml"
    target.write_text('name = "far"\nthickness_mm = [4.0]\nK_max = [2.5]\nT_max = [0.3]\n'
                      'population = 8\nmax_generations = 3\nrestarts = 0\n')
    r = subprocess.run([sys.executable, "-m", "design", "run", str(target), "--library", str(lib),
                        "--out", str(tmp_path / "out")], capture_output=True, text=True)
    warning = [line for line in r.stderr.splitlines() if "warning" in line and "K_max" in line]
    assert len(warning) == 1 and "K_max of actuator a1 = 2.5 exceeds" in warning[0]
    import json
    rec = json.loads((tmp_path / "out" / "design.json").read_text())
    assert r.returncode == (0 if rec["feasible"] else 1), r.stderr  # 1: no feasible design


def test_generation_budget_scales_with_the_variables(synthetic_library):
    from actuator_fe.library import read_library
    from design.evaluate import build_problem

    interp = read_library(synthetic_library).interpolator()
    for name in shipped_names():
        t = load_target(name)
        assert t.n_var == build_problem(t, interp).space.n_var
        if name in ("fig5a", "fig5e", "s14", "s14-free", "fig6"):  # the paper's: at most 10 variables
            assert t.n_var <= 10 and t.generation_budget == (t.max_generations or 200)
            assert t.diagonal_phase == 0                            # the paper's CMA-ES
    base = load_target("fig5a").replace(max_generations=None, mode="physical")
    forty = base.replace(responses=(ResponseTarget(K_max=np.full(40, 0.5), T_max=np.linspace(0.1, 0.8, 40)),),
                         thickness_mm=np.full(40, 3.0), tube_radius_mm=0.381)
    assert forty.n_var == build_problem(forty, interp).space.n_var == 42
    assert forty.generation_budget == 420
    assert forty.diagonal_phase == 100 and forty.replace(diagonal_generations=0).diagonal_phase == 0
    assert forty.replace(max_generations=50).generation_budget == 50


def test_command_line_map_counts_before_the_bounds_are_checked(tmp_path, capsys, synthetic_library):
    """A zero lower bound needs a linear map; --xi-map linear on the command line admits it,
    as the key in the file would, and the error of another map names the flag."""
    p = tmp_path / "zero.toml"
    p.write_text('thickness_mm = [4.0, 3.0]\nK_max = [0.5, 0.5]\nT_max = [0.1, 0.3]\n'
                 'mode = "physical"\n[bounds]\nlength_cm = [0, 100]\n')
    common = ["--library", str(synthetic_library), "--quiet", "--population", "4", "--max-generations", "1"]
    rc = main(["run", str(p), "--out", str(tmp_path / "lin"), "--xi-map", "linear", *common])
    assert rc in (0, 1), capsys.readouterr().err  # 1: a run whose best design is infeasible
    capsys.readouterr()
    rc = main(["run", str(p), "--out", str(tmp_path / "log"), "--xi-map", "log", *common])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert str(p) in err and "bounds.length_cm" in err and "--xi-map log)" in err
    assert not (tmp_path / "log").exists()
