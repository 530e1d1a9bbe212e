"""Interruptions: Ctrl-C, SIGTERM, and a KeyboardInterrupt wrapped on its way out.

A long run (an inflation, a library build, a design) must stop on Ctrl-C or SIGTERM
as an interruption: exit status 130, checkpoints kept, nothing counted as a numerical
failure. numba's compiled kernels hand a KeyboardInterrupt raised inside them on as a
SystemError whose cause is the interrupt, so code that treats an exception as a
failed attempt asks `interrupted` first.
"""

from __future__ import annotations

import contextlib
import signal


def interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` is, or was caused by, an interruption: numba's compiled kernels
    hand a Ctrl-C on as a SystemError whose cause is the KeyboardInterrupt."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


#: Set by the handlers of `interruptible`: an interruption that some callee swallowed
#: (a KeyboardInterrupt raised inside a ctypes callback, as numba's compiler runs one,
#: is printed as "Exception ignored" and dropped) is raised again by `check_interrupt`.
_pending = False


def _handler(signum, frame):
    global _pending
    _pending = True
    raise KeyboardInterrupt


@contextlib.contextmanager
def _swapped(handler, *, leave):
    """SIGINT's and SIGTERM's Python handlers replaced by ``handler`` while the block
    runs, except where the present one is ``leave``; yields the signals swapped (none
    outside the main thread, where handlers cannot be set)."""
    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(sig) is not leave:
                previous[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread
        pass
    try:
        yield tuple(previous)
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@contextlib.contextmanager
def interruptible():
    """Ctrl-C and SIGTERM (``timeout``, a batch scheduler) raise KeyboardInterrupt while
    the block runs, so a command ends as an interruption (checkpoints saved, exit
    status 130), and are remembered for `check_interrupt`. An ignored signal (a command
    started as `cmd &`) stays ignored."""
    global _pending
    with _swapped(_handler, leave=signal.SIG_IGN) as swapped:
        if swapped:
            _pending = False
        try:
            yield
        finally:
            if swapped:
                _pending = False


@contextlib.contextmanager
def held_signals():
    """SIGINT and SIGTERM held back while the block runs: one that arrives meanwhile is
    raised again, to the handler it would have met, when the block ends. Python's own
    handlers are swapped (they run in the main thread whichever thread the signal hits;
    a thread's signal mask would not hold back one that MKL's or numba's threads take).
    Outside the main thread nothing is held; a handler installed outside Python is left."""
    caught = []
    try:
        with _swapped(lambda signum, frame: caught.append(signum), leave=None):
            yield
    finally:
        if caught:  # also when the block failed: the interruption is not lost
            signal.raise_signal(caught[0])


def reinstall_handlers() -> None:
    """Install Python's SIGINT and SIGTERM handlers again at the C level, after a
    library that reset them behind Python's back (gmsh's initialisation sets SIGTERM to
    its default, so a SIGTERM would kill the process without the interruption's
    clean-up). Python still reports its own handler then, so the same one is set."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(sig)
        if handler is None:  # installed outside Python: leave it
            continue
        try:
            signal.signal(sig, handler)
        except ValueError:  # not the main thread
            return


def check_interrupt() -> None:
    """Raise KeyboardInterrupt if an interruption arrived inside `interruptible` (call it
    where a long loop may go on: once per step or generation)."""
    if _pending:
        raise KeyboardInterrupt
