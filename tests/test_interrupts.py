"""Interruptions (actuator_fe.interrupts): Ctrl-C and SIGTERM end a command as an
interruption even when a callee swallowed the KeyboardInterrupt."""

import os
import signal

import pytest

from actuator_fe.interrupts import check_interrupt, interruptible, interrupted


@pytest.fixture(autouse=True)
def python_default_handlers():
    """Each test starts from Python's own handlers, whatever the suite inherited: a suite
    started in the background (`make test &`, nohup) inherits an ignored SIGINT, which
    `interruptible` rightly leaves ignored."""
    inherited = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    yield
    signal.signal(signal.SIGINT, inherited[0])
    signal.signal(signal.SIGTERM, inherited[1])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_swallowed_interrupt_is_raised_again_at_the_next_check(sig):
    before = signal.getsignal(signal.SIGTERM)
    with interruptible():
        check_interrupt()  # nothing pending
        try:
            os.kill(os.getpid(), sig)
        except KeyboardInterrupt:
            pass  # as a ctypes callback inside numba's compiler drops it
        with pytest.raises(KeyboardInterrupt):
            check_interrupt()
    check_interrupt()  # cleared when the block ends
    assert signal.getsignal(signal.SIGTERM) is before


def test_interrupted_follows_the_cause():
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("CPUDispatcher(...) returned a result with an exception set") from exc
    except SystemError as wrapped:
        assert interrupted(wrapped)
    assert not interrupted(ValueError("a numerical failure"))


def _wrapped_interrupt(*args, **kwargs):
    """What numba raises when a Ctrl-C comes inside a compiled kernel."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as exc:
        raise SystemError("CPUDispatcher(...) returned a result with an exception set") from exc


def test_the_solver_does_not_take_a_wrapped_interrupt_for_a_failed_factorisation(monkeypatch):
    from actuator_fe.linsolve import SymmetricSolver
    from actuator_fe.materials import ecoflex, elite_double
    from actuator_fe.mesh_io import load_committed_mesh
    from actuator_fe.solver import InflationSettings, inflate

    monkeypatch.setattr(SymmetricSolver, "factor", _wrapped_interrupt)
    mesh = load_committed_mesh("actuator_t4.0_half_coarse")
    with pytest.raises(KeyboardInterrupt):  # not a curve that stops on "factorisation failed"
        inflate(mesh, {"ecoflex": ecoflex(), "elite": elite_double()},
                InflationSettings(max_volume_change=0.1))


def test_a_library_task_does_not_count_an_interrupt_as_a_failed_thickness(monkeypatch):
    from actuator_fe import build, solver

    monkeypatch.setattr(solver, "inflate", _wrapped_interrupt)
    plan = build.plan_build(out="unused.h5", thicknesses_m=[4e-3], preset="coarse", schedule_from=None)
    with pytest.raises(KeyboardInterrupt):
        build.fe_task(plan.tasks()[0])


def test_both_handlers_are_restored_and_an_ignored_signal_stays_ignored():
    before = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # as for a command started with `cmd &`
    try:
        with interruptible():
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGINT) is not before
            os.kill(os.getpid(), signal.SIGTERM)  # ignored: nothing raised, nothing pending
            check_interrupt()
        assert signal.getsignal(signal.SIGINT) is before
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def test_sigterm_still_interrupts_after_a_gmsh_session():
    """gmsh's initialisation sets SIGTERM back to its default at the C level (Python
    still reports its own handler), so without `reinstall_handlers` a SIGTERM after
    meshing killed `inflate --mesh coarse` without its clean-up (exit -15, a partial
    folder left behind)."""
    pytest.importorskip("gmsh")
    from actuator_fe import meshing

    with interruptible():
        with meshing._gmsh_session("probe") as gmsh:
            assert gmsh.isInitialized()
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
            check_interrupt()  # the handler raises at once; this only catches a dropped one


def test_a_set_of_outputs_is_replaced_whole_even_when_a_signal_comes_between_renames(tmp_path, monkeypatch):
    """`network simulate` and `design sensitivity` renamed their files one by one, so a
    Ctrl-C between two renames left a new response.json beside the old run's figure
    (the thirtieth session's review)."""
    from actuator_fe import atomic

    a, b = tmp_path / "response.json", tmp_path / "response.png"
    a.write_text("old"), b.write_text("old")
    real_replace = atomic.os.replace
    calls = []

    def replace_then_signal(src, dst):
        real_replace(src, dst)
        calls.append(dst)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGTERM)  # held back until the set is in place

    monkeypatch.setattr(atomic.os, "replace", replace_then_signal)
    with interruptible():
        with pytest.raises(KeyboardInterrupt):
            with atomic.atomic_outputs(a, b) as (ta, tb):
                assert ta.name.endswith(".json.tmp") and tb.name.endswith(".png.tmp")
                ta.write_text("new"), tb.write_text("new")
    assert len(calls) == 2 and a.read_text() == "new" and b.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["response.json", "response.png"]


def test_a_set_of_outputs_that_fails_leaves_the_previous_set(tmp_path):
    from actuator_fe.atomic import atomic_outputs

    a, b = tmp_path / "x.json", tmp_path / "x.png"
    a.write_text("old"), b.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_outputs(a, b) as (ta, tb):
            ta.write_text("new")
            raise RuntimeError("the figure failed")
    assert a.read_text() == "old" and b.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json", "x.png"]


def test_an_interrupt_while_the_commands_load_is_exit_130(monkeypatch, capsys):
    """A Ctrl-C during the command modules' imports was a KeyboardInterrupt traceback,
    a SIGTERM there a silent kill (status 143)."""
    from actuator_fe import cli_base

    def interrupted_import(name):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_base.importlib, "import_module", interrupted_import)
    assert cli_base.run_cli("python -m x", {"run": "x.cli_run"}, ["run"]) == 130
    assert capsys.readouterr().err.strip() == "python -m x: interrupted"


def test_a_sigterm_during_the_teardown_keeps_the_commands_status():
    """After a command has written its files, the interpreter's teardown takes about
    0.5 s; a SIGTERM there made the status a kill's (-15) instead of the command's."""
    import subprocess
    import sys

    code = ("import atexit, os, signal, time\n"
            "from actuator_fe.cli_base import exit_process\n"
            "atexit.register(lambda: (os.kill(os.getpid(), signal.SIGTERM), time.sleep(0.2)))\n"
            "exit_process(0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, (r.returncode, r.stderr)
