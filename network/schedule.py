"""Piecewise-constant input pressure schedules, batched over systems.

A schedule for ``n_sys`` systems has ``n_pieces`` pieces: piece k holds the normalised
input pressure ``levels[:, k]`` from ``switch_times[:, k]`` up to the next switch time
(the last piece to the end of the horizon). ``switch_times[:, 0] == 0``. The paper's
rectangular pulse (Eq. S27) is two pieces: ``P_input`` from 0, then 0 from ``T_input``
(the inlet becomes the outlet). Integrators restart at every switch time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class ScheduleError(ValueError):
    """An input schedule is invalid."""


@dataclass(frozen=True, kw_only=True)
class PulseSchedule:
    """Piecewise-constant normalised input pressure for a batch of systems.

    Parameters
    ----------
    levels : array_like, shape (n_sys, n_pieces)
        Input pressure P_in = p_in / G of each piece [-].
    switch_times : array_like, shape (n_sys, n_pieces)
        Normalised start time T = t / t_max of each piece [-]; non-decreasing along a row,
        first column 0. Pieces of zero length are allowed (and skipped).
    """

    levels: np.ndarray
    switch_times: np.ndarray

    def __post_init__(self):
        levels = np.array(self.levels, dtype=float, ndmin=2)
        times = np.array(self.switch_times, dtype=float, ndmin=2)
        if levels.ndim != 2 or levels.shape != times.shape:
            raise ScheduleError("`levels` and `switch_times` must both have shape "
                                f"(n_sys, n_pieces), got {levels.shape} and {times.shape}.")
        if levels.shape[1] == 0:
            raise ScheduleError("a schedule needs at least one piece.")
        if not (np.all(np.isfinite(levels)) and np.all(np.isfinite(times))):
            raise ScheduleError("`levels` and `switch_times` must be finite.")
        if np.any(times[:, 0] != 0.0):
            raise ScheduleError("`switch_times[:, 0]` must be 0 (the first piece starts at T = 0).")
        if np.any(np.diff(times, axis=1) < 0):
            raise ScheduleError("`switch_times` must be non-decreasing along each system's row.")
        levels.setflags(write=False)
        times.setflags(write=False)
        object.__setattr__(self, "levels", levels)
        object.__setattr__(self, "switch_times", times)

    @property
    def n_sys(self) -> int:
        """Number of systems."""
        return self.levels.shape[0]

    @property
    def n_pieces(self) -> int:
        """Number of pieces per system."""
        return self.levels.shape[1]

    @classmethod
    def rectangular(cls, P_input, T_input) -> "PulseSchedule":
        """The rectangular pulse of Eq. S27, vectorised over systems.

        Parameters
        ----------
        P_input : float or array_like, shape (n_sys,)
            Normalised pulse pressure p_input / G [-].
        T_input : float or array_like, shape (n_sys,)
            Normalised pulse duration t_input / t_max [-], >= 0.

        Returns
        -------
        PulseSchedule
            Two pieces per system: P_input on [0, T_input], then 0.
        """
        p, t = np.broadcast_arrays(np.atleast_1d(np.asarray(P_input, float)),
                                   np.atleast_1d(np.asarray(T_input, float)))
        if p.ndim != 1:
            raise ScheduleError("`P_input` and `T_input` must be scalars or 1-D arrays.")
        if np.any(~np.isfinite(t)) or np.any(t < 0):
            raise ScheduleError("`T_input` (pulse duration) must be finite and >= 0.")
        return cls(levels=np.stack([p, np.zeros_like(p)], axis=1),
                   switch_times=np.stack([np.zeros_like(t), t], axis=1))

    @classmethod
    def pulses(cls, starts, durations, pressures, *, t_max_s: float | None = None) -> "PulseSchedule":
        """One system's train of rectangular pulses, zero pressure in between.

        Parameters
        ----------
        starts, durations, pressures : sequence of float, length n
            Normalised start time, duration (> 0) and pressure of each pulse; pulses must
            not overlap. A pulse that starts where the one before ends, up to rounding
            (0.1 s + 0.9 s against 1.0 s, in units of t_max), starts exactly there.
        t_max_s : float, optional
            The unit of time [s]: an overlap is then reported in seconds, as a system file
            gives the pulses, instead of in normalised time.

        Returns
        -------
        PulseSchedule
            n_sys = 1.
        """
        starts, durations, pressures = (np.array(a, float).ravel()  # copies: touching starts are set below
                                        for a in (starts, durations, pressures))
        if not (starts.size == durations.size == pressures.size) or starts.size == 0:
            raise ScheduleError("`starts`, `durations` and `pressures` need one entry per pulse.")
        if np.any(starts < 0) or np.any(durations <= 0):
            raise ScheduleError("pulse starts must be >= 0 and durations > 0.")
        order = np.argsort(starts, kind="stable")
        times, levels = [0.0], [0.0]
        end = 0.0
        before = None
        for k in order:
            if abs(starts[k] - end) <= 1e-12 * max(1.0, abs(end)):
                starts[k] = end  # touching pulses
            elif starts[k] < end:
                at = (lambda T: f"{T * t_max_s:g} s") if t_max_s else (lambda T: f"T = {T:g}")
                raise ScheduleError(f"pulse {k + 1} starts at {at(starts[k])}, before pulse {before + 1} "
                                    f"ends at {at(end)}: a pulse must not start before the previous pulse ends.")
            times += [starts[k], starts[k] + durations[k]]
            before = k
            levels += [pressures[k], 0.0]
            end = starts[k] + durations[k]
        return cls(levels=np.array([levels]), switch_times=np.array([times]))

    def system(self, index: int) -> "PulseSchedule":
        """The schedule of one system (n_sys = 1)."""
        return PulseSchedule(levels=self.levels[index:index + 1],
                             switch_times=self.switch_times[index:index + 1])

    def broadcast(self, n_sys: int) -> "PulseSchedule":
        """This schedule for ``n_sys`` systems (it must have 1 or ``n_sys`` rows)."""
        if self.n_sys == n_sys:
            return self
        if self.n_sys != 1:
            raise ScheduleError(f"schedule has {self.n_sys} systems, expected 1 or {n_sys}.")
        return PulseSchedule(levels=np.repeat(self.levels, n_sys, axis=0),
                             switch_times=np.repeat(self.switch_times, n_sys, axis=0))

    def pressure(self, T):
        """Input pressure at normalised times T (right-continuous at switches).

        Parameters
        ----------
        T : array_like, shape (n_T,)
            Normalised time [-].

        Returns
        -------
        ndarray, shape (n_sys, n_T)
            P_in [-].
        """
        T = np.atleast_1d(np.asarray(T, float))
        out = np.empty((self.n_sys, T.size))
        for s in range(self.n_sys):
            k = np.searchsorted(self.switch_times[s], T, side="right") - 1
            out[s] = self.levels[s, np.clip(k, 0, self.n_pieces - 1)]
        return out

    def intervals(self, index: int, t_end: float):
        """The non-empty pieces of one system within [0, t_end].

        Returns
        -------
        list of (float, float, float)
            ``(T_start, T_stop, level)`` per piece, covering [0, t_end] in order.
        """
        times = np.append(self.switch_times[index], np.inf)
        out = []
        for k in range(self.n_pieces):
            a, b = times[k], min(times[k + 1], t_end)
            if b > a:
                out.append((float(a), float(b), float(self.levels[index, k])))
        return out


def output_times(t_end: float, n_out: int = 1001, T_out=None) -> np.ndarray:
    """The output grid of an integration: ``n_out`` uniform times in [0, t_end], or the
    explicit increasing ``T_out`` (first 0, last t_end); shape (n_T,)."""
    if not (np.isfinite(t_end) and t_end > 0):
        raise ScheduleError(f"`t_end` must be positive, got {t_end!r}.")
    if T_out is None:
        if int(n_out) < 2:
            raise ScheduleError(f"`n_out` must be >= 2, got {n_out!r}.")
        return np.linspace(0.0, float(t_end), int(n_out))
    T = np.ascontiguousarray(T_out, dtype=float)
    if (T.ndim != 1 or T.size < 2 or T[0] != 0.0 or not np.isclose(T[-1], t_end)
            or np.any(np.diff(T) <= 0)):
        raise ScheduleError("`T_out` must increase from 0 to `t_end`.")
    return T
