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

from actuator_fe.interrupts import interruptible, interrupted


class UsageError(ValueError):
    """Bad user input; the message names the parameter and the constraint."""


def writable_folder(folder, what: str = "--out"):
    """Create ``folder`` if needed and return it as a Path; UsageError naming ``what``
    when it is a file, cannot be created or is not writable (checked before the work
    that will write there, not when the first file is due)."""
    import os
    from pathlib import Path

    if isinstance(folder, str) and not folder.strip():  # Path("") would be the current folder
        raise UsageError(f"{what} must not be empty")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{what} {folder} exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{what} {folder} cannot be created ({exc.strerror})") from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UsageError(f"{what} {folder} is not writable")
    import tempfile

    try:  # os.access says yes to root everywhere (/proc): try a file
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise UsageError(f"{what} {folder} is not writable ({exc.strerror})") from None
    return folder


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage too)
        self.exit(2, f"{self.prog}: error: {message}\n")


def run_cli(prog: str, commands: dict[str, str], argv: Sequence[str] | None = None,
            description: str = "") -> int:
    """Dispatch ``argv`` to the command modules named in ``commands``.

    Parameters
    ----------
    prog : str
        Program name shown in messages (``python -m network``).
    commands : dict[str, str]
        Command name -> importable module path.
    """
    parser = _Parser(prog=prog, description=description)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    modules = {}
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
    args = parser.parse_args(argv)
    # Warnings of the packages are one line on stderr, like errors.
    warnings.formatwarning = lambda message, category, *a, **k: f"{prog}: warning: {message}\n"
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        with interruptible():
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
        raise
    except KeyboardInterrupt:
        print(f"{prog} {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if interrupted(exc):  # a Ctrl-C inside a compiled kernel
            print(f"{prog} {args.command}: interrupted", file=sys.stderr)
            return 130
        raise
