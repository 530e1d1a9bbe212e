"""Interruptions (actuator_fe.interrupts): Ctrl-C and SIGTERM end a command as an
interruption even when a callee swallowed the KeyboardInterrupt."""

import os
import signal

import pytest

from actuator_fe.interrupts import check_interrupt, interruptible, interrupted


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
