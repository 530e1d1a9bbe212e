"""Atomic file output: write to a temporary file in the destination's folder, then
rename, so a reader never sees a half-written file and an interrupted write leaves
nothing behind. Shared by the library, the build's part files and the design results.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_output(path, *, mode: int | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it replaces ``path``.

    Parameters
    ----------
    path : path-like
        Destination; its folder is created if missing.
    mode : int, optional
        Permissions of the result; by default those of a new file under the process's
        umask, as ``open`` would give (``mkstemp`` would leave it private).
    """
    if mode is None:
        mode = 0o666 & ~_umask()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, mode)
        with open(tmp, "rb+") as fh:  # flush to disk before the rename makes it visible
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_bytes_atomic(path, data: bytes) -> Path:
    with atomic_output(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text_atomic(path, text: str) -> Path:
    with atomic_output(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def save_figure_atomic(fig, path, **savefig_kw) -> Path:
    """``fig.savefig`` through `atomic_output` (the format from ``path``'s suffix), so an
    interrupted save leaves the previous figure, or none, never a truncated one."""
    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", **savefig_kw)
    return path
