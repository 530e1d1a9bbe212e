"""Checkpoints of design runs, so that an interrupted ``design run`` resumes where it
stopped: `EvaluationLog` replays the objective values of a CMA-ES run's generations, and
`SweepCheckpoints` keeps each finished alpha of a multi-objective sweep.

A checkpoint holds one alpha's `OptimisationResult` (the best point and the whole
history), under a key of everything that decides it: the target, the optimiser settings
(seed and budget included), the alpha and its index, and the library's checksum. Each
alpha's run has its own seed (`design.multi.sweep`), and the analysis of its best point
is deterministic, so a resumed sweep gives the uninterrupted one's designs. Files are
written atomically; one whose key differs (another target, setting or library) is
ignored and recomputed, never trusted.
"""

from __future__ import annotations

import hashlib
import json
import time
import warnings
import zipfile
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np

from actuator_fe.atomic import atomic_output
from actuator_fe.plain import plain
from design.optimiser import History, OptimisationResult

#: The folder of a run's checkpoints, inside its results folder.
FOLDER = ".resume"
#: Version of the checkpoint files (part of every key).
FORMAT_VERSION = 1
_SCALARS = ("Z", "generations", "evaluations", "converged_generation", "converged_wall_s",
            "converged_cpu_s", "stop_reason", "wall_s", "cpu_s", "seed", "recent_gain", "still_improving")


def code_digest() -> str:
    """SHA-256 of the sources that compute a design's objective values (the designer,
    the network model and the library's interpolation): a checkpoint of other code is
    not replayed."""
    import actuator_fe
    import design
    import network

    h = hashlib.sha256()
    files = sorted(Path(design.__file__).parent.glob("*.py")) + sorted(Path(network.__file__).parent.glob("*.py"))
    files += [Path(actuator_fe.__file__).parent / name for name in ("interpolation.py", "library.py", "constants.py")]
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def run_key(problem, settings, library_sha256: str) -> str:
    """SHA-256 of what decides a run's (or a sweep's) optimisations, not where its logs go:
    the target, the optimiser settings, the library, the code and the checkpoint format."""
    target = {f.name: plain(getattr(problem.target, f.name)) for f in fields(problem.target)
              if f.name not in ("source", "description")}
    opt = {k: plain(v) for k, v in asdict(settings).items() if k != "log_dir"}
    text = json.dumps({"format": FORMAT_VERSION, "target": target, "optimiser": opt,
                       "library_sha256": library_sha256, "code": code_digest()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def remove_path(path) -> None:
    """Remove a file, a link (not what it points to) or a folder with everything in it;
    nothing when there is nothing. OSError when it cannot."""
    import shutil

    path = Path(path)
    if path.is_symlink() or path.is_file():
        path.unlink()
    elif path.is_dir():
        shutil.rmtree(path)


def clear_folder(folder) -> None:
    """Remove a run's checkpoint folder (or one checkpoint file), best effort: what cannot
    be removed is left, with a warning, and never fails a finished run."""
    try:
        remove_path(folder)
    except OSError as exc:
        warnings.warn(f"cannot remove the checkpoints in {folder} ({exc.strerror or exc})", stacklevel=2)


class SweepCheckpoints:
    """Load and save the alphas' results of one sweep in ``folder`` under ``key``."""

    def __init__(self, folder, key: str):
        self.folder = Path(folder)
        self.key = key

    def path(self, k: int) -> Path:
        """The checkpoint file of alpha number ``k``."""
        return self.folder / f"alpha_{k:02d}.npz"

    def _meta(self, k: int, alpha: float) -> str:
        return json.dumps({"key": self.key, "k": int(k), "alpha": float(alpha)}, sort_keys=True)

    def save(self, k: int, alpha: float, result: OptimisationResult) -> Path | None:
        """Save alpha number ``k``'s result; best effort (None, with a warning, when the
        file cannot be written: the sweep goes on without it)."""
        path = self.path(k)
        arrays = {f"history_{f.name}": np.asarray(getattr(result.history, f.name)) for f in fields(History)}
        scalars = json.dumps({name: plain(getattr(result, name)) for name in _SCALARS})
        try:
            with atomic_output(path) as tmp:
                with open(tmp, "wb") as fh:
                    np.savez(fh, meta=np.array(self._meta(k, alpha)), scalars=np.array(scalars),
                             x=np.asarray(result.x), **arrays)
        except OSError as exc:
            warnings.warn(f"cannot write the checkpoint {path} ({exc.strerror or exc})", stacklevel=2)
            return None
        return path

    def load(self, k: int, alpha: float) -> OptimisationResult | None:
        """The saved result of alpha number ``k``, or None when there is none for this key
        (missing, another sweep's, or unreadable)."""
        path = self.path(k)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                if str(data["meta"]) != self._meta(k, alpha):
                    return None
                history = History(**{f.name: data[f"history_{f.name}"] for f in fields(History)})
                scalars = json.loads(str(data["scalars"]))
                return OptimisationResult(x=data["x"], history=history, **scalars)
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile):
            return None

    def evaluation_log(self, k: int, alpha: float) -> "EvaluationLog":
        """The replay log of alpha number ``k``'s CMA-ES run (while it is unfinished)."""
        key = hashlib.sha256(self._meta(k, alpha).encode()).hexdigest()
        return EvaluationLog(self.folder / f"alpha_{k:02d}.evaluations.npz", key)


class EvaluationLog:
    """The objective values of one CMA-ES run, saved as the run goes, so that the run,
    interrupted and started again, replays them instead of simulating again.

    The optimiser is deterministic given its seed and the values it is told, so feeding
    it the saved values of its first generations brings it to the state it was in when
    it stopped; from there it evaluates for real. Each generation is checked against the
    saved one (a digest of its candidates): from the first one that differs, nothing
    saved is used. The file (``path``, under ``key``) is written atomically at most
    every ``save_every_s`` seconds and when the run stops (`flush`).
    """

    def __init__(self, path, key: str, *, save_every_s: float = 5.0):
        self.path = Path(path)
        self.key = key
        self.save_every_s = save_every_s
        self.digests, self.values = self._read()
        self.replayed = 0
        self._calls = 0
        self._saved = len(self.values)
        self._last_save = time.monotonic()

    def _read(self):
        if not self.path.is_file():
            return [], []
        try:
            with np.load(self.path, allow_pickle=False) as data:
                if str(data["key"]) != self.key:
                    return [], []
                return [str(d) for d in data["digests"]], [np.array(v) for v in data["values"]]
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile):
            return [], []

    @staticmethod
    def _digest(U) -> str:
        return hashlib.sha256(np.ascontiguousarray(U, dtype=float).tobytes()).hexdigest()

    @property
    def saved_generations(self) -> int:
        return len(self.values)

    def wrap(self, fun):
        """``fun`` (candidates -> Z) with the saved values replayed first."""
        def logged(U):
            k, d = self._calls, self._digest(U)
            self._calls += 1
            if (k < len(self.values) and self.digests[k] == d and self.values[k].shape == (len(U),)
                    and np.all(np.isfinite(self.values[k]))):
                self.replayed += 1
                return self.values[k].copy()
            del self.digests[k:], self.values[k:]  # another path from here: forget the rest
            self._saved = min(self._saved, k)
            Z = np.asarray(fun(U), dtype=float)
            self.digests.append(d)
            self.values.append(Z.copy())
            if self.save_every_s is not None and time.monotonic() - self._last_save >= self.save_every_s:
                self.flush()
            return Z
        return logged

    def flush(self) -> None:
        """Write what is new since the last write. Best effort: a checkpoint that cannot
        be written (a full disk, a read-only folder) says so once and is given up,
        never stopping the run."""
        if len(self.values) == self._saved or self.save_every_s is None:
            return
        try:
            with atomic_output(self.path) as tmp:
                with open(tmp, "wb") as fh:
                    np.savez(fh, key=np.array(self.key), digests=np.array(self.digests),
                             values=np.array(self.values))
        except OSError as exc:
            warnings.warn(f"cannot write the checkpoint {self.path} ({exc.strerror or exc}); "
                          "this run goes on without one", stacklevel=2)
            self.save_every_s = None
            return
        self._saved = len(self.values)
        self._last_save = time.monotonic()

    def clear(self) -> None:
        """Remove the file (once its run's result is saved elsewhere); best effort."""
        clear_folder(self.path)
