"""Newton iterations of one volume step of an inflation (`_Newton`): full Newton with
chord steps, modified Newton, the line searches, the inertia correction of unstable
tangents, the anchored retries, and the relaxation of the pseudo-transient rescue.
`actuator_fe.solver` drives them step by step.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from actuator_fe.assembly import MixedProblem
from actuator_fe.inflation_settings import InflationSettings
from actuator_fe.linsolve import SymmetricSolver

#: First word of the message of an attempt abandoned for stalling (`retry_after_stall`).
_STALLED = "stalled"
#: Message of an attempt that ran out of iterations (`retry_after_exhausted`).
_EXHAUSTED = "no convergence in max_newton_iterations"
_MERIT_ABOVE = 1e-4  # the merit search works above this scaled residual, the residual search below


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a . b without BLAS: OpenBLAS runs a dot product of this length on its own
    threads, which then spin beside numba's in the next evaluation (measured: 10 ms
    residual evaluations took up to 100 ms after one)."""
    return float(np.sum(a * b))


def _reraise_interrupt(exc: Exception) -> None:
    """A Ctrl-C or SIGTERM that a compiled kernel wrapped is not a failed attempt."""
    from .interrupts import interrupted

    if interrupted(exc):
        raise KeyboardInterrupt from exc


class _Newton:
    """Newton iterations of one volume step, with timing counters."""

    def __init__(self, problem: MixedProblem, settings: InflationSettings, solver: SymmetricSolver):
        self.pb = problem
        self.s = settings
        self.solver = solver
        self.assembly_time_s = 0.0
        self.n_assembly = 0
        self.tangent_time_s = 0.0
        self.n_tangent = 0
        self.have_factors = False
        self.n_iterations = 0
        self.n_relaxed = 0
        self.n_pseudo_transient = 0
        pb = problem
        self.is_u = pb.free < pb.n_u
        self.is_p = (pb.free >= pb.n_u) & (pb.free < pb.pc_index)
        self.is_c = pb.free == pb.pc_index
        g_min = min(part.material.shear_modulus_Pa for part in pb.parts)
        self.force_scale = g_min * float(np.sum(pb.cav_dA))
        self.solid_volume = float(sum(np.sum(part.dx) for part in pb.parts))
        self.k_pc = int(np.flatnonzero(self.is_c)[0])
        # the last converged state, with its evaluation and factors once an attempt has
        # started from it (`anchor_at`)
        self._anchor_z = None
        self._anchor_ev = None
        self.n_anchor_reuses = 0
        self.n_chord = 0  # full-Newton iterations on the attempt's earlier factors
        # a stable state's tangent has one negative eigenvalue per constraint row
        self.n_negative_stable = int(np.sum(self.is_p) + np.sum(self.is_c))
        self.n_inertia_corrections = 0
        self.n_merit_searches = 0  # fresh iterations judged by the merit function
        self._shift = 0.0  # the last inertia correction's relative shift
        self._diagonal = None  # positions of the displacement block's diagonal in the pattern

    def anchor_at(self, z) -> None:
        """Declare ``z`` the state that retries and rescues start from (the last converged
        state).

        The tangent does not depend on the target volume, and the residual depends on it
        only in the volume equation. So the first attempt that starts from ``z`` keeps its
        evaluation and factors it, and every later attempt from the
        same object reuses both: the same iterates, without a tangent and a
        factorisation. The factors are the solver's second set (``slot=1``), of the
        same analysis, so they equal those the attempt would have computed. Full Newton
        only."""
        if z is not self._anchor_z:
            self._anchor_z, self._anchor_ev = z, None

    def release(self) -> None:
        """Free the solver's factors."""
        self.solver.release()
        self._anchor_z = self._anchor_ev = None

    def _anchored_start(self, vt, v0, s: InflationSettings):
        """`_start` at the anchor state: its kept evaluation (made the first time) with
        the volume equation of the target ``vt``, and its factors in the solver's second
        set; returns (evaluation, scaled residual, None) or, when the attempt ends at
        its start, (evaluation, residual, attempt result) as `run` would."""
        z, kept = self._anchor_z, self._anchor_ev
        ev = None
        if kept is not None:
            residual = kept.residual.copy()
            residual[self.k_pc] = -(kept.volume - vt)  # as `MixedProblem.evaluate` forms it
            pc = float(z[self.pb.pc_index])  # the Lagrangian's -p_c (V - V_t) = p_c * residual[k_pc]
            energy = kept.energy + pc * (residual[self.k_pc] - kept.residual[self.k_pc])
            ev = replace(kept, residual=residual, energy=energy)
        ev, rn, done = self._start(z, vt, v0, s, tangent=True, ev=ev)
        if done is not None:
            return ev, rn, done
        if kept is not None and self.solver.has_factors(slot=1):
            self.n_anchor_reuses += 1
            return ev, rn, None
        try:
            self.solver.factor(ev.matrix, slot=1)
        except Exception as exc:  # PARDISO errors, singular factors
            _reraise_interrupt(exc)
            self._anchor_ev = None
            return ev, rn, (False, z, ev, 1, [rn], f"factorisation failed: {exc}")
        self._anchor_ev = ev
        return ev, rn, None

    def _u_diagonal(self, K) -> np.ndarray:
        """Positions in ``K.data`` of the displacement block's diagonal (kept while the
        pattern is the same)."""
        if self._diagonal is None or self._diagonal[0] is not K.indptr:
            diag = K.indptr[:-1][self.is_u]  # every diagonal entry is stored, first in its row
            if not np.array_equal(K.indices[diag], np.flatnonzero(self.is_u)):
                raise ValueError("the tangent's diagonal is not stored first in every row")
            self._diagonal = (K.indptr, diag)
        return self._diagonal[1]

    def _factor(self, K, s: InflationSettings, probe: bool = True) -> bool:
        """Factor ``K`` (slot 0), with the inertia correction of ``s`` (see
        `InflationSettings`); returns whether the factors are of a shifted matrix.
        Without ``probe`` the unshifted ``K`` is not factored first: the first
        factorisation is the shifted one."""
        if s.inertia_correction is None:
            self.solver.factor(K)
            return False
        if probe:
            self.solver.factor(K)
            inertia = self.solver.inertia()
            if inertia is None or inertia[1] <= self.n_negative_stable:  # None: SuperLU, no inertia
                return False
        diag = self._u_diagonal(K)
        d_u = np.abs(K.data[diag])
        delta = max(s.inertia_correction, self._shift / 3.0)
        for _ in range(12):
            self.solver.factor(_diagonal_added(K, diag, delta * d_u))
            self.n_inertia_corrections += 1
            if self.solver.inertia()[1] <= self.n_negative_stable:
                break
            delta *= 10.0
        self._shift = delta
        return True

    def evaluate(self, z, vt, tangent=True):
        t0 = time.perf_counter()
        ev = self.pb.evaluate(z, vt, tangent=tangent)
        self._count(time.perf_counter() - t0, tangent)
        return ev

    def with_tangent(self, ev, z, vt):
        """``ev`` at ``z`` with its matrix (from the point data it kept, when it did)."""
        if ev.matrix is not None:
            return ev
        t0 = time.perf_counter()
        ev = self.pb.with_tangent(ev, z, vt)
        self._count(time.perf_counter() - t0, True)
        return ev

    def _count(self, dt, tangent):
        self.assembly_time_s += dt
        self.n_assembly += 1
        if tangent:
            self.tangent_time_s += dt
            self.n_tangent += 1

    def _scaled_squares(self, ev, v0) -> tuple:
        """Sums of the squared scaled residual rows: forces over ``force_scale``,
        pressure equations over the solid volume, the volume equation over ``v0``."""
        r = ev.residual
        return (float(np.sum((r[self.is_u] / self.force_scale) ** 2)),
                float(np.sum((r[self.is_p] / self.solid_volume) ** 2)),
                float(np.sum((r[self.is_c] / v0) ** 2)))

    def norm(self, ev, v0) -> float:
        """The scaled residual norm (`InflationSettings.residual_tol`)."""
        forces, pressures, volume = self._scaled_squares(ev, v0)
        return math.sqrt(forces + pressures + volume)

    def _start(self, z, vt, v0, s: InflationSettings, tangent: bool, ev=None):
        """Evaluate an attempt's start (unless its evaluation ``ev`` is given):
        (evaluation, scaled residual, None), or with the attempt's result in place of
        None when the start is inadmissible or converged."""
        if ev is None:
            ev = self.evaluate(z, vt, tangent=tangent)
        if not ev.admissible:
            return ev, math.inf, (False, z, ev, 0, [], "inadmissible start")
        rn = self.norm(ev, v0)
        if rn < s.residual_tol:
            return ev, rn, (True, z, ev, 0, [rn], "")
        return ev, rn, None

    def run(self, z, vt, v0, settings: InflationSettings | None = None):
        """Iterate from ``z`` to the target volume ``vt``; returns (ok, z, ev, its, history, msg).

        Full Newton assembles and factors the tangent at every iteration, except the
        first of an attempt from the anchor state (`anchor_at`), whose kept factors are
        that state's, and the chord steps below ``chord_below``, which solve with the
        attempt's latest factors (either set). Modified Newton keeps the last factors
        (also across steps) while the scaled residual contracts by at least
        ``refresh_ratio`` per iteration, and refreshes them otherwise (a re-solve costs
        a few percent of a factorisation, FE-NOTES.md). Trial states of the line search
        need only the residual. ``settings``
        overrides the solver's own for this attempt (the rescue's persistent ones).
        """
        s = settings or self.s
        modified = s.newton == "modified"
        refresh = not (modified and self.have_factors)
        anchored = not modified and z is self._anchor_z
        if anchored:
            ev, rn, done = self._anchored_start(vt, v0, s)
        else:
            # the first iteration's tangent comes with the start's residual (the same
            # residual either way); it is wasted only when the start has already converged
            ev, rn, done = self._start(z, vt, v0, s, tangent=refresh)
        if done is not None:
            return done
        history = [rn]
        max_its = s.max_newton_iterations * (3 if modified else 1)  # modified iterations are cheap
        best = (rn, z, ev)

        def relaxed(it, msg):
            # a stalled attempt that came close enough is accepted at its best state
            if s.stall_accept_tol is not None and best[0] < s.stall_accept_tol:
                self.n_relaxed += 1
                return True, best[1], best[2], it, history + [best[0]], ""
            return False, z, ev, it, history, msg
        slot = 0  # the factor set of this attempt's latest factorisation
        snapping = False  # an inertia correction has been needed (no stall test, more iterations)
        shifted_run = 0  # consecutive factorisations of a shifted tangent
        rho = 0.0  # the merit search's penalty on the constraints (grows only)
        it = 0
        while it < (max(max_its, s.rescue_iterations) if snapping else max_its):
            it += 1
            fresh = False
            if anchored and it == 1:  # the anchor's factors are this state's
                fresh, slot = True, 1
            elif refresh:
                evk = self.with_tangent(ev, z, vt)
                probe = (shifted_run == 0 or (s.inertia_probe_every > 0
                                              and shifted_run % s.inertia_probe_every == 0))
                try:
                    shifted = self._factor(evk.matrix, s, probe)
                except Exception as exc:  # PARDISO errors, singular factors
                    _reraise_interrupt(exc)
                    self.have_factors = False
                    return False, z, ev, it, history, f"factorisation failed: {exc}"
                self.have_factors, fresh, slot = True, True, 0
                snapping |= shifted
                shifted_run = shifted_run + 1 if shifted else 0
            elif not modified:  # a chord step
                self.n_chord += 1
            # a step on stale factors (chord, modified Newton) is as far from the Newton
            # step as the tangent has moved: refining it towards the stale matrix's
            # solution buys nothing (unless `refine_stale_solves`)
            dz = self.solver.solve(-ev.residual, slot=slot, refine=fresh or s.refine_stale_solves)
            self.n_iterations += 1
            alpha, accepted, evt, rnt, why = 1.0, False, None, np.inf, ""
            search = s.snap_line_search if snapping and s.snap_line_search != "residual" else s.line_search
            if search == "merit" and rn < _MERIT_ABOVE:
                search = "residual"  # the Lagrangian's decrease is lost in rounding there
            finite = bool(np.all(np.isfinite(dz)))
            if fresh and search == "projected" and finite:
                found = self._projected_search(z, dz, ev, vt, s)
                if found is not None:
                    alpha, zt, evt = found
                    rnt, accepted = self.norm(evt, v0), True
            elif fresh and search == "merit" and finite:
                found, why = self._merit_search(z, dz, ev, vt, v0, s, rho)
                if found is not None:
                    (alpha, zt, evt, rho, rnt), accepted = found, True
            elif finite:
                for _ in range(s.max_backtracks + 1 if fresh else 1):
                    zt, evt = self._trial(z, dz, alpha, vt)
                    if evt.admissible:
                        rnt = self.norm(evt, v0)
                        # a fresh Newton step may raise the mixed-unit residual for a
                        # while; only stale factors must show a decrease
                        bound = rn * (s.residual_growth if fresh else 1.0)
                        if rnt < bound or rnt < s.residual_tol:
                            accepted = True
                            break
                    alpha *= 0.5
            if not accepted:
                if not fresh:  # stale factors: refresh them and try again
                    refresh = True
                    continue
                detail = ("non-finite correction" if not finite else why or (  # why: the merit search's
                    "inadmissible states" if evt is None or not evt.admissible else "no decrease of the residual"))
                return relaxed(it, f"line search failed ({detail})")
            contraction = rnt / rn
            z, ev, rn = zt, evt, rnt
            history.append(rn)
            if rn < s.residual_tol:
                return True, z, ev, it, history, ""
            if rn < best[0]:
                best = (rn, z, ev)
            wandering = rn > s.divergence_factor * history[0] or (
                not snapping and it >= s.stall_iterations and rn > history[0])
            stalled = (not snapping and it >= s.stall_iterations and len(history) >= 4
                       and rn > s.stall_reduction * history[-4])
            if wandering or stalled:
                # give up early: the caller retries without the predictor (after a
                # wandering attempt) or with a smaller increment
                word = "diverging" if wandering else _STALLED
                return relaxed(it, f"{word} (scaled residual {history[0]:.2e} -> {rn:.2e})")
            if modified:
                refresh = contraction > s.refresh_ratio or alpha < 1.0
            else:  # a chord step next when close enough, unless the last one contracted poorly
                refresh = not (s.chord_below is not None and rn < s.chord_below
                               and (fresh or contraction <= s.refresh_ratio))
        return relaxed(it, _EXHAUSTED)

    def _trial(self, z, dz, a, vt):
        """The state ``z + a dz`` (on the free unknowns) and its residual-only evaluation."""
        zt = z.copy()
        zt[self.pb.free] += a * dz
        return zt, self.evaluate(zt, vt, tangent=False)

    def _merit_search(self, z, dz, ev, vt, v0, s, rho):
        """Backtracking (Armijo) on the augmented Lagrangian phi = L + rho/2 |c|^2.

        ``c`` are the constraint rows of the residual (pressure equations over the solid
        volume, volume equation over the cavity volume). The step satisfies their
        linearisation, so phi'(0) = R . dz - rho |c|^2; rho is raised (to 2 R . dz / |c|^2)
        when that is not negative. With factors of correct inertia (the reduced Hessian
        positive definite) dz then descends phi, so the iterates head for a minimum of the
        energy on the constraints, a stable state, not for any equilibrium. Returns
        ((a, z_a, evaluation, rho, its scaled residual), "") or (None, the reason) when no
        admissible trial decreases phi enough. rho only grows within an attempt; where |c|
        is tiny it can grow large, and phi then mostly measures the constraints."""
        self.n_merit_searches += 1
        _, pressures, volume = self._scaled_squares(ev, v0)
        c2 = pressures + volume
        g0 = _dot(ev.residual, dz)
        if g0 > 0.0 and c2 > 0.0:
            rho = max(rho, 2.0 * g0 / c2)
        slope = g0 - rho * c2
        if not slope < 0.0:
            return None, "not a descent direction of the merit function"
        phi0 = ev.energy + 0.5 * rho * c2
        a, admissible = 1.0, False
        for _ in range(s.max_backtracks + 1):
            zt, evt = self._trial(z, dz, a, vt)
            if evt.admissible:
                admissible = True
                forces, pressures, volume = self._scaled_squares(evt, v0)
                phi = evt.energy + 0.5 * rho * (pressures + volume)
                rnt = math.sqrt(forces + pressures + volume)  # = self.norm(evt, v0)
                if phi <= phi0 + 1e-4 * a * slope or rnt < s.residual_tol:
                    return (a, zt, evt, rho, rnt), ""
            a *= 0.5
        return None, "no decrease of the merit function" if admissible else "inadmissible states"

    def _projected_search(self, z, dz, ev, vt, s):
        """Step length along ``dz`` by the projected residual g(a) = dz . R(z + a dz).

        The longest admissible step a_1 <= 1 (halving from 1) is taken unless g changes
        sign between 0 and a_1 with |g(a_1)| > ``line_search_ratio`` |g(0)|, i.e. unless
        the step overshoots the stationary point of the Lagrangian along dz; then the
        sign change is bracketed by regula falsi (Illinois variant, each trial kept
        inside the middle 80 % of the bracket). Returns (a, z_a, evaluation) or None.
        """
        a_hi = 1.0
        for _ in range(s.max_backtracks + 1):
            zt, evt = self._trial(z, dz, a_hi, vt)
            if evt.admissible:
                break
            a_hi *= 0.5
        else:
            return None
        g0 = _dot(dz, ev.residual)
        g_hi = _dot(dz, evt.residual)
        if g0 == 0.0 or g_hi * g0 > 0 or abs(g_hi) <= s.line_search_ratio * abs(g0):
            return a_hi, zt, evt
        a_lo, g_lo, side = 0.0, g0, 0
        best = (a_hi, zt, evt)
        for _ in range(s.line_search_steps):
            a = a_hi - g_hi * (a_hi - a_lo) / (g_hi - g_lo)
            width = a_hi - a_lo
            a = min(max(a, a_lo + 0.1 * width), a_hi - 0.1 * width)
            zt, evt = self._trial(z, dz, a, vt)
            if not evt.admissible:
                a_hi, g_hi = a, g_hi  # shrink from above; keep the sign information
                continue
            g = _dot(dz, evt.residual)
            best = (a, zt, evt)
            if abs(g) <= s.line_search_ratio * abs(g0):
                break
            if g * g_hi > 0:  # same side as the upper end: move it
                a_hi, g_hi = a, g
                if side == 1:
                    g_lo *= 0.5
                side = 1
            else:
                a_lo, g_lo = a, g
                if side == -1:
                    g_hi *= 0.5
                side = -1
        return best


    def relax(self, z, vt, v0, iterations: int, damping: float):
        """Pseudo-transient continuation to the target volume ``vt`` from ``z``.

        Each iteration solves (K + c D) dz = -R, with D the displacement block's
        diagonal at the start (absolute values; the pressure and volume rows are
        left as they are, so the linearised constraints hold at every iteration),
        and takes the whole step (halved only while inadmissible). The damping follows
        the residual (switched evolution relaxation): c <- c min(|R_new| / |R|, 10),
        so it fades to a Newton iteration as the residual falls, and grows again
        when it rises. The iterates follow a damped path instead of Newton's tangent
        jumps; near a crease-like spot that pure Newton attempts cannot pass, this
        lands in the equilibrium a little further on in some of the cases where
        Newton wanders (docs/fe-convergence.md). A converged state is exact: the
        residual is not changed. Returns (ok, z, ev, its, history, msg).
        """
        s, pb = self.s, self.pb
        ev, rn, done = self._start(z, vt, v0, s, tangent=True)
        if done is not None:
            return done
        history = [rn]
        diag = self._u_diagonal(ev.matrix)
        d_u = np.abs(ev.matrix.data[diag])
        c = float(damping)
        for it in range(1, iterations + 1):
            try:
                self.solver.factor(_diagonal_added(ev.matrix, diag, c * d_u))
            except Exception as exc:
                _reraise_interrupt(exc)
                self.have_factors = False
                return False, z, ev, it, history, f"factorisation failed: {exc}"
            self.have_factors = False  # the factors are of the damped matrix
            dz = self.solver.solve(-ev.residual)
            self.n_iterations += 1
            if not np.all(np.isfinite(dz)):
                return False, z, ev, it, history, "non-finite correction"
            alpha = 1.0
            for _ in range(s.max_backtracks + 1):
                zt = z.copy()
                zt[pb.free] += alpha * dz
                evt = self.evaluate(zt, vt, tangent=True)
                if evt.admissible:
                    break
                alpha *= 0.5
            else:
                return False, z, ev, it, history, "inadmissible states"
            rnt = self.norm(evt, v0)
            c = max(c, damping) * 4.0 if alpha < 1.0 else c * min(rnt / rn, 10.0)
            z, ev, rn = zt, evt, rnt
            history.append(rn)
            if rn < s.residual_tol:
                return True, z, ev, it, history, ""
            if rn > s.divergence_factor * history[0]:
                return False, z, ev, it, history, f"diverging (scaled residual {history[0]:.2e} -> {rn:.2e})"
        return False, z, ev, iterations, history, "no convergence in rescue_iterations"


def _diagonal_added(K: sp.csr_matrix, positions: np.ndarray, values: np.ndarray) -> sp.csr_matrix:
    """``K`` with ``values`` added at ``positions`` of its data: the values copied, the
    index arrays shared (PARDISO keeps its analysis of them)."""
    A = sp.csr_matrix((K.data.copy(), K.indices, K.indptr), shape=K.shape, copy=False)
    A.has_canonical_format = True
    A.data[positions] += values
    return A


def _safely(newton: _Newton, attempt, z, *args):
    """``attempt(z, *args)`` (`_Newton.run` or `_Newton.relax`), with any numerical
    exception turned into a failed attempt."""
    try:
        return attempt(z, *args)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError, MemoryError) as exc:
        newton.have_factors = False
        return False, z, None, 0, [], f"{type(exc).__name__}: {exc}"


def _guarded(newton: _Newton, z, vt, v0, settings: InflationSettings | None = None):
    """`_Newton.run`, with any numerical exception turned into a failed attempt."""
    return _safely(newton, newton.run, z, vt, v0, settings)
