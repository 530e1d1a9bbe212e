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

from actuator_fe.interrupts import held_signals


@contextmanager
def atomic_output(path, *, mode: int | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it replaces ``path``
    (`atomic_outputs` of one file).

    Parameters
    ----------
    path : path-like
        Destination; its folder is created if missing.
    mode : int, optional
        Permissions of the result; by default those of a new file under the process's
        umask, as ``open`` would give (``mkstemp`` would leave it private).
    """
    with atomic_outputs(path, mode=mode) as (tmp,):
        yield tmp


@contextmanager
def atomic_outputs(*paths, mode: int | None = None) -> Iterator[tuple[Path, ...]]:
    """Temporary paths next to each of ``paths``; on success they replace them together.

    For a command's set of result files: the renames run with SIGINT and SIGTERM held
    back, so an interruption during them takes effect once the whole set is in place,
    and one before them leaves the previous set (or none). Never a mix of two runs, nor
    a part of one. Each temporary name ends in its destination's suffix and ``.tmp``
    (``.response.x8k2.png.tmp``), so writers that pick the format from the suffix
    (`save_figure_atomic`) can be handed it.
    """
    if mode is None:
        mode = 0o666 & ~_umask()
    paths = tuple(Path(p) for p in paths)
    temps = []
    try:
        for path in paths:
            path.parent.mkdir(parents=True, exist_ok=True)
            with held_signals():  # a Ctrl-C between creating a file and naming it would orphan it
                fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f"{path.suffix}.tmp",
                                           dir=path.parent)
                os.close(fd)
                temps.append(Path(tmp))
        yield tuple(temps)
        for tmp in temps:
            os.chmod(tmp, mode)
            with open(tmp, "rb+") as fh:  # on disk before a rename makes it visible
                os.fsync(fh.fileno())
        with held_signals():
            for tmp, path in zip(temps, paths):
                os.replace(tmp, path)
    except BaseException:
        for tmp in temps:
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
    name = path.stem if path.suffix == ".tmp" else path.name  # an `atomic_outputs` name
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format=Path(name).suffix.lstrip(".") or "png", **savefig_kw)
    return path
