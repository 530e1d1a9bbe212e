"""Shared command-line plumbing for the three packages.

Each package has ``python -m <package> <command>``; a command is a module exposing
``add_arguments(parser)`` and ``run(args) -> int`` and a one-line ``HELP``. Input errors
(``UsageError`` and ``ValueError`` subclasses raised while validating input) become one
line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence
from typing import TextIO

from actuator_fe.interrupts import interruptible, interrupted


def is_terminal(stream: TextIO) -> bool:
    """Whether a stream is a terminal (progress bars there; plain lines into a log)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or replaced stream
        return False


class UsageError(ValueError):
    """Bad user input; the message names the parameter and the constraint."""


def writable_folder(folder, what: str = "--out"):
    """Create ``folder`` if needed and return it as a Path; UsageError naming ``what``
    when it is a file, cannot be created or is not writable (checked before the work
    that will write there, not when the first file is due)."""
    folder = check_creatable(folder, what)  # an existing folder is probed there
    if not folder.is_dir():
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UsageError(f"{what} {folder} cannot be created ({exc.strerror})") from None
        _probe(folder, f"{what} {folder}")
    return folder


def check_creatable(folder, what: str = "--out"):
    """UsageError naming ``what`` unless ``folder`` is a writable folder or could be made
    as one (its nearest existing ancestor is a writable folder); creates nothing.
    Returns it as a Path. For commands that check their output before slow work
    (meshing) but make the folder only after all other input checks."""
    from pathlib import Path

    if isinstance(folder, str) and not folder.strip():  # Path("") would be the current folder
        raise UsageError(f"{what} must not be empty")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{what} {folder} exists and is not a folder")
    base = folder
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise UsageError(f"{what} {folder} cannot be created ({base} is not a folder)")
    _probe(base, f"{what} {folder}" if base == folder else f"{what} {folder} cannot be created: {base}")
    return folder


def _probe(folder, subject: str) -> None:
    """Create and remove a file in ``folder``: os.access says yes to root everywhere
    (/proc), a file says whether one can be written. ``subject`` starts the message
    ("SUBJECT is not writable")."""
    import os
    import tempfile

    if not os.access(folder, os.W_OK | os.X_OK):
        raise UsageError(f"{subject} is not writable")
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise UsageError(f"{subject} is not writable (creating a file there failed: {exc.strerror})") from None


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line and exit status 2."""

    def error(self, message: str):  # one line, exit 2 (argparse prints usage too)
        self.exit(2, f"{self.prog}: error: {message}\n")


def run_cli(prog: str, commands: dict[str, str], argv: Sequence[str] | None = None,
            description: str = "") -> int:
    """Dispatch ``argv`` to the command modules named in ``commands``.

    Ctrl-C and SIGTERM end it as an interruption (status 130) from the first import of
    a command module on, not only while the command runs (a Ctrl-C during the imports
    was a KeyboardInterrupt traceback, a SIGTERM a silent kill).

    Parameters
    ----------
    prog : str
        Program name shown in messages (``python -m network``).
    commands : dict[str, str]
        Command name -> importable module path.
    """
    try:
        with interruptible():
            return _dispatch(prog, commands, argv, description)
    except KeyboardInterrupt:  # before the command started (its own interruptions are its)
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def _dispatch(prog: str, commands: dict[str, str], argv, description: str) -> int:
    parser = OneLineParser(prog=prog, description=description)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    modules, parsers = {}, {}
    for name, modpath in commands.items():
        try:
            mod = importlib.import_module(modpath)
        except ModuleNotFoundError as exc:  # a command whose module is not written yet
            if exc.name and modpath.startswith(exc.name):
                continue
            raise
        modules[name] = mod
        p = sub.add_parser(name, help=getattr(mod, "HELP", ""), description=getattr(mod, "HELP", ""))
        mod.add_arguments(p)
        parsers[name] = p
    args, extra = parser.parse_known_args(argv)
    if extra:  # named by the command they were given to, not by the program
        (parsers.get(args.command) or parser).error(f"unrecognized arguments: {' '.join(extra)}")
    # Warnings of the packages are one line on stderr, like errors.
    warnings.formatwarning = lambda message, category, *a, **k: f"{prog}: warning: {message}\n"
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(modules[args.command].run(args) or 0)
    except (UsageError, FileNotFoundError) as exc:
        print(f"{prog} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        # Validation errors of the packages are ValueError subclasses with a one-line
        # message naming the parameter; anything else is a bug and keeps its traceback.
        if type(exc).__module__.split(".")[0] in {"actuator_fe", "network", "design"}:
            print(f"{prog} {args.command}: error: {exc}", file=sys.stderr)
            return 2
        return _internal_error(prog, args.command, exc)
    except KeyboardInterrupt:
        print(f"{prog} {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if interrupted(exc):  # a Ctrl-C inside a compiled kernel
            print(f"{prog} {args.command}: interrupted", file=sys.stderr)
            return 130
        return _internal_error(prog, args.command, exc)


#: Exit status of an unexpected exception: a bug, not bad input (2) or a numerical stop (1).
INTERNAL_ERROR = 3


def _internal_error(prog: str, command: str, exc: BaseException) -> int:
    """The traceback (for a bug report), then one line saying what it is."""
    import traceback

    traceback.print_exception(exc, file=sys.stderr)
    print(f"{prog} {command}: internal error ({type(exc).__name__}: {exc}); this is a bug: "
          "please report it with the traceback above", file=sys.stderr)
    return INTERNAL_ERROR


def exit_process(rc: int):
    """End a ``python -m`` process with status ``rc``. After an interruption (130) the
    interpreter's teardown is skipped: an interrupt that cut a destructor short (llvmlite's,
    while numba compiled) made one of 22 SIGTERM-interrupted inflations in a test end in a
    segfault after the "interrupted" line. Everything a command keeps is written before
    it returns."""
    import os
    import signal

    if rc == 130:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(130)
    # the command is done and its files are written: a Ctrl-C or SIGTERM during the
    # interpreter's teardown (about 0.5 s after a design run) must not turn its status
    # into a kill's (143)
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except (ValueError, OSError):
            pass
    sys.exit(rc)
