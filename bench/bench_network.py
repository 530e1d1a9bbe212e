"""Benchmark: reference (solve_ivp) vs fast batched network integration.

Prints, in one run, for a population of 50 four-actuator chains (the CMA-ES use case):
reference solves per second, fast-path solves per second, their ratio per system, and
the accuracy achieved (max |dK| against a tight reference). Also a vectorised-NumPy
prototype of the same Rosenbrock scheme, the alternative to the compiled kernel, timed
without dense output (a lower bound on its cost).

Usage: python bench/bench_network.py [--library PATH] [--n-ref N] [--seed S]
Uses the shipped library when it exists, else a synthetic one in a temporary folder.
"""

from __future__ import annotations

import argparse
import math
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from actuator_fe.library import default_library_path, read_library
from network.batch import curve_arrays, simulate_batch
from network.graph import Topology
from network.kernel import HAVE_NUMBA
from network.reference import solve_reference
from network.schedule import PulseSchedule
from network.testing import stiff_plateau_curves, write_test_library

THICKNESS_M = np.array([4.0e-3, 2.9e-3, 2.1e-3, 1.5e-3])   # the paper's fixed actuators


def population(rng, n, plateau):
    """A CMA-ES-like population: xi log-uniform over the paper's range; pulses that keep
    most systems inside the library (P_input up to ~1.3 x the lowest plateau)."""
    xi = 10 ** rng.uniform(math.log10(31.4), math.log10(62863), (n, 4))
    P = rng.uniform(0.3, 1.3, n) * plateau
    T = rng.uniform(0.02, 0.25, n)
    return xi, PulseSchedule.rectangular(P, T)


def numpy_rosenbrock(curves, top, xi0, beta, schedule, rtol, atol):
    """Vectorised-NumPy ode23s over the batch, per-system adaptive steps (no dense
    output, no range checks: a lower bound on the cost of this alternative)."""
    n_sys, n_act = xi0.shape[0], top.n_act
    data = curve_arrays(curves, n_sys, n_act)
    Pv, Ps, h_grid, last = data["Pv"], data["Ps"], data["gh"], data["nl"]
    A = top.incidence
    src = top.source_sign
    d = 1.0 / (2.0 + math.sqrt(2.0))
    e32 = 6.0 + math.sqrt(2.0)
    rows = np.arange(n_sys)[:, None]
    cols = np.arange(n_act)[None, :]
    eye = np.eye(n_act)

    def pressure(y):
        u = np.clip(y / h_grid, 0.0, last - 1e-12)
        k = np.minimum(u.astype(np.int64), last - 1)
        s = u - k
        y0, y1 = Pv[rows, cols, k], Pv[rows, cols, k + 1]
        m0, m1 = Ps[rows, cols, k] * h_grid, Ps[rows, cols, k + 1] * h_grid
        s2, s3 = s * s, s * s * s
        P = (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * m1
        dP = ((6 * s2 - 6 * s) * (y0 - y1) + (3 * s2 - 4 * s + 1) * m0 + (3 * s2 - 2 * s) * m1) / h_grid
        return P, dP

    def rhs(y, p_in, jac):
        P, dP = pressure(y)
        drop = src[None, :] * p_in[:, None] - P @ A
        root = np.sqrt(1.0 + 4.0 * beta * xi0 * np.abs(drop))
        q = 2.0 * xi0 * drop / (1.0 + root)
        f = q @ A.T
        if not jac:
            return f, None
        g = xi0 / root                                   # (n_sys, n_tube)
        J = -np.einsum("ie,se,ke->sik", A, g, A) * dP[:, None, :]
        return f, J

    y = np.zeros((n_sys, n_act))
    t = np.zeros(n_sys)
    h = np.full(n_sys, 1e-6)
    piece = np.zeros(n_sys, dtype=np.int64)
    times = np.concatenate([schedule.switch_times, np.ones((n_sys, 1))], axis=1)
    done = np.zeros(n_sys, bool)
    iterations = 0
    while not done.all():
        iterations += 1
        p_in = schedule.levels[np.arange(n_sys), np.minimum(piece, schedule.n_pieces - 1)]
        end = np.minimum(times[np.arange(n_sys), np.minimum(piece + 1, times.shape[1] - 1)], 1.0)
        h = np.where(end - t <= 1.01 * h, end - t, h)
        f0, J = rhs(y, p_in, True)
        W = eye[None] - (h * d)[:, None, None] * J
        k1 = np.linalg.solve(W, f0[..., None])[..., 0]
        f1, _ = rhs(y + 0.5 * h[:, None] * k1, p_in, False)
        k2 = np.linalg.solve(W, (f1 - k1)[..., None])[..., 0] + k1
        ynew = y + h[:, None] * k2
        f2, _ = rhs(ynew, p_in, False)
        k3 = np.linalg.solve(W, (f2 - e32 * (k2 - f1) - 2 * (k1 - f0))[..., None])[..., 0]
        sc = atol + rtol * np.maximum(np.abs(y), np.abs(ynew))
        err = np.max(np.abs(h[:, None] / 6 * (k1 - 2 * k2 + k3)) / sc, axis=1)
        accept = (err <= 1.0) & ~done
        t = np.where(accept, t + h, t)
        y = np.where(accept[:, None], ynew, y)
        grow = 0.8 * np.maximum(err, 1e-12) ** (-1 / 3)
        factor = np.where(accept, np.clip(grow, 0.2, 5.0), np.maximum(0.1, grow))
        h = h * factor
        switched = accept & (t >= end - 1e-15)
        piece = np.where(switched, piece + 1, piece)
        h = np.where(switched, 1e-6, h)
        done |= t >= 1.0 - 1e-15
    return y, iterations


class CheapCurves:
    """Duck-typed stand-in for a CurveSet of shape (n_act,) with a lean NumPy Hermite
    evaluation (~10x less overhead per call than the general CurveSet), to time the
    reference solver itself rather than the library's per-call overhead."""

    def __init__(self, curves):
        self.dV_max = np.asarray(curves.dV_max, float)
        self._h = float(curves.grid_step)
        self._last = np.rint(self.dV_max / self._h).astype(np.int64)
        self._data = {w: (np.asarray(getattr(curves, f"{w}_values")),
                          np.asarray(getattr(curves, f"{w}_slopes"))) for w in "PK"}
        self._cols = np.arange(self.dV_max.size)

    def _eval(self, which, x):
        v, m = self._data[which]
        u = np.clip(x / self._h, 0.0, self._last - 1e-12)
        k = np.minimum(u.astype(np.int64), self._last - 1)
        s = u - k
        c = self._cols
        y0, y1, m0, m1 = v[c, k], v[c, k + 1], m[c, k] * self._h, m[c, k + 1] * self._h
        s2, s3 = s * s, s * s * s
        f = (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * m1
        df = ((6 * s2 - 6 * s) * (y0 - y1) + (3 * s2 - 4 * s + 1) * m0 + (3 * s2 - 2 * s) * m1) / self._h
        below = x < 0
        f = np.where(below, v[c, 0] + m[c, 0] * x, f)
        df = np.where(below, m[c, 0], df)
        return f, df

    def pressure(self, x, strict=False):
        return self._eval("P", x)[0] if np.ndim(x) == 1 else np.array([self._eval("P", r)[0] for r in x])

    def pressure_slope(self, x, strict=False):
        return self._eval("P", x)[1] if np.ndim(x) == 1 else np.array([self._eval("P", r)[1] for r in x])

    def curvature(self, x, strict=False):
        return self._eval("K", x)[0] if np.ndim(x) == 1 else np.array([self._eval("K", r)[0] for r in x])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--library", help="library .h5 (default: shipped, else synthetic)")
    parser.add_argument("--n-pop", type=int, default=50)
    parser.add_argument("--n-ref", type=int, default=10, help="systems solved by the reference")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--rtol", type=float, default=1e-6, help="fast path and reference rtol")
    args = parser.parse_args(argv)

    tmp = tempfile.TemporaryDirectory()
    path = Path(args.library) if args.library else default_library_path()
    if not path.is_file():
        path = write_test_library(Path(tmp.name) / "synthetic.h5", stiff_plateau_curves())
        kind = "synthetic (network.testing.stiff_plateau_curves)"
    else:
        kind = "file"
    interp = read_library(path).interpolator()
    curves1 = interp.curves(THICKNESS_M)
    plateau = float(np.nanmin(np.nanmax(curves1.P_values[..., :len(curves1.P_values[0]) // 4], axis=-1)))
    rng = np.random.default_rng(args.seed)
    n = args.n_pop
    xi, sched = population(rng, n, plateau)
    top = Topology.chain(4)
    curves = interp.curves(np.broadcast_to(THICKNESS_M, (n, 4)))
    rtol, atol = args.rtol, args.rtol * 1e-3

    print(f"library: {path} ({kind}); machine: {platform.processor() or platform.machine()}, "
          f"numba: {HAVE_NUMBA}")
    print(f"population: {n} four-actuator chains, t = {THICKNESS_M * 1e3} mm, xi log-uniform "
          f"[31.4, 62863], P_input in [0.3, 1.3] x {plateau:.3g}, T_input in [0.02, 0.25]")

    t0 = time.perf_counter()
    simulate_batch(interp.curves(THICKNESS_M[None]), top,
                   conductance=xi[:1], schedule=sched.system(0), rtol=rtol, atol=atol)
    compile_s = time.perf_counter() - t0
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        fast = simulate_batch(curves, top, conductance=xi, schedule=sched, rtol=rtol, atol=atol)
        best = min(best, time.perf_counter() - t0)
    fast_rate = n / best

    t0 = time.perf_counter()
    _, iterations = numpy_rosenbrock(curves, top, xi, np.zeros_like(xi), sched, rtol, atol)
    numpy_s = time.perf_counter() - t0

    m = min(args.n_ref, n)
    ref_s = {"LSODA": 0.0, "BDF": 0.0, "cheap": 0.0}
    err_fast, err_ref, n_cmp = 0.0, 0.0, 0
    for i in range(m):
        c = interp.curves(THICKNESS_M)
        for method in ref_s:
            t0 = time.perf_counter()
            r = solve_reference(c if method != "cheap" else CheapCurves(c), top,
                                conductance=xi[i], schedule=sched.system(i),
                                method="LSODA" if method == "cheap" else method,
                                rtol=rtol, atol=atol)
            ref_s[method] += time.perf_counter() - t0
            if method == "LSODA":
                ref = r
        tight = solve_reference(c, top, conductance=xi[i], schedule=sched.system(i),
                                method="LSODA", rtol=1e-10, atol=1e-13)
        if tight.ok and fast.ok[i] and ref.ok:
            n_cmp += 1
            err_fast = max(err_fast, float(np.max(np.abs(fast.K[i] - tight.K))))
            err_ref = max(err_ref, float(np.max(np.abs(ref.K - tight.K))))
        elif tight.ok != bool(fast.ok[i]):
            print(f"  system {i}: ok differs (reference {tight.ok}: {tight.message}; "
                  f"fast {fast.ok[i]}: {fast.message[i]})")

    rows = [
        ("reference LSODA (solve_ivp, analytic jac)", m / ref_s["LSODA"]),
        ("reference BDF (solve_ivp, analytic jac)", m / ref_s["BDF"]),
        ("reference LSODA, lean NumPy P(dV) instead of CurveSet", m / ref_s["cheap"]),
        ("fast: compiled Rosenbrock, batch of %d" % n, fast_rate),
        ("NumPy-vectorised Rosenbrock prototype (lower bound)", n / numpy_s),
    ]
    print(f"\nrtol = {rtol:g}, atol = {atol:g}; reference on {m} systems, fast path best of 3 "
          f"(first call incl. compile/cache load: {compile_s:.2f} s)")
    print(f"{'integrator':55s} {'solves/s':>10s} {'ms/solve':>10s}")
    for name, rate in rows:
        print(f"{name:55s} {rate:10.1f} {1e3 / rate:10.2f}")
    print(f"\nratio fast / reference LSODA per system: {fast_rate / rows[0][1]:.0f}x "
          f"(BDF: {fast_rate / rows[1][1]:.0f}x; lean LSODA: {fast_rate / rows[2][1]:.0f}x; NumPy prototype: "
          f"{fast_rate / rows[4][1]:.1f}x "
          f"slower than compiled, {iterations} lock-step iterations)")
    print(f"fast-path steps per system: mean {fast.n_steps.mean():.0f}, max {fast.n_steps.max()}; "
          f"{int(fast.ok.sum())}/{n} systems stayed in the library's range")
    print(f"accuracy vs LSODA at rtol 1e-10 on {n_cmp} systems (max |dK| over all actuators "
          f"and 1001 output times): fast {err_fast:.2e}, reference LSODA at rtol {rtol:g} "
          f"{err_ref:.2e}")

    # Tolerance sweep of the fast path against the same tight references.
    tights = [solve_reference(interp.curves(THICKNESS_M), top, conductance=xi[i],
                              schedule=sched.system(i), method="LSODA", rtol=1e-10, atol=1e-13)
              for i in range(m)]
    print(f"\n{'fast rtol':>10s} {'solves/s':>10s} {'mean steps':>11s} {'max |dK|':>10s} "
          f"{'|dK_max|':>10s} {'|dT_max|':>10s}")
    for rt in (1e-4, 1e-5, 1e-6, 1e-7):
        t0 = time.perf_counter()
        b = simulate_batch(curves, top, conductance=xi, schedule=sched, rtol=rt, atol=rt * 1e-3)
        dt = time.perf_counter() - t0
        both = [i for i in range(m) if tights[i].ok and b.ok[i]]
        errs = [np.max(np.abs(b.K[i] - tights[i].K)) for i in both]
        fs = b.summary()
        d_kmax = max(np.max(np.abs(fs.K_max[i] - tights[i].summary().K_max)) for i in both)
        d_tmax = max(np.max(np.abs(fs.T_at_max[i] - tights[i].summary().T_at_max)) for i in both)
        print(f"{rt:10.0e} {n / dt:10.1f} {b.n_steps.mean():11.0f} {max(errs):10.2e} "
              f"{d_kmax:10.2e} {d_tmax:10.2e}")
    print("|dK_max|, |dT_max|: summary (refined max and its time) of fast vs tight reference. A large\n"
          "|dT_max| beside a tiny |dK_max| is an ill-posed argmax, not an integration error: the\n"
          "curvature is flat to ~1e-9 over a stretch of time (an actuator at equilibrium with the\n"
          "input during the pulse), so 1e-9 differences move its argmax along the flat top.")
    tmp.cleanup()


if __name__ == "__main__":
    main()
