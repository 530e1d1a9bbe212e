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
def interruptible():
    """Ctrl-C and SIGTERM (``timeout``, a batch scheduler) raise KeyboardInterrupt while
    the block runs, so a command ends as an interruption (checkpoints saved, exit
    status 130), and are remembered for `check_interrupt`."""
    global _pending
    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(sig) is not signal.SIG_IGN:  # started as `cmd &`: stay deaf to it
                previous[sig] = signal.signal(sig, _handler)
    except ValueError:  # not the main thread: leave the signals (and the flag) alone
        pass
    if previous:
        _pending = False
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if previous:
            _pending = False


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
