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
