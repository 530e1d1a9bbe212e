"""One design command at a time in a results folder.

A design run clears what an earlier run left in its folder and keeps its checkpoint
there; a second run into the same folder at the same time would delete the first's
files. `folder_lock` holds an exclusive, non-blocking ``flock`` on
``FOLDER/.design-run.lock`` while `design run` or `design sensitivity` writes there,
so the second command stops at once with one line. The lock is the kernel's: it goes
with the process, so a killed run never leaves a stale lock, and the file itself is
removed when the block ends. A file system without ``flock`` (some NFS or FUSE
mounts) gets a warning and no lock.
"""

from __future__ import annotations

import contextlib
import os
import stat
import warnings
from pathlib import Path

from actuator_fe.cli_base import UsageError

#: The lock file's name inside the folder.
LOCK_NAME = ".design-run.lock"


def _holder(path: Path) -> str:
    try:
        pid = path.read_text().strip()
    except OSError:
        return "another process"
    return f"process {pid}" if pid.isdigit() else "another process"


@contextlib.contextmanager
def folder_lock(folder, what: str = "--out"):
    """Hold ``folder``'s lock while the block runs; yields the folder as a Path.

    Raises UsageError naming ``what`` when another process holds it. Where ``fcntl``
    is missing (Windows) the block runs without a lock.
    """
    folder = Path(folder)
    try:
        import fcntl
    except ImportError:  # no flock here: run unguarded
        yield folder
        return
    path = folder / LOCK_NAME
    while True:
        try:  # never through a link: the lock file is ours or nothing
            fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
        except OSError as exc:
            raise UsageError(f"{what} {folder}: cannot create its lock file {LOCK_NAME} "
                             f"({exc.strerror})") from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise UsageError(f"{what} {folder}: {LOCK_NAME} is not a regular file")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise UsageError(f"{what} {folder} is in use by {_holder(path)}; "
                             "wait for it to end or choose another folder") from None
        except OSError as exc:  # ENOLCK, EOPNOTSUPP: no locks on this file system
            os.close(fd)
            warnings.warn(f"{what} {folder}: no lock on this file system ({exc.strerror}); "
                          "do not run two design commands into it at once", stacklevel=3)
            with contextlib.suppress(OSError):
                os.unlink(path)
            yield folder
            return
        try:  # the holder before us may have removed the file after we opened it
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield folder
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)  # still locked: a waiting opener sees the inode change
        os.close(fd)
