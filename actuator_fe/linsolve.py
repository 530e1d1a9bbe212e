"""Sparse direct solution of the symmetric indefinite bordered system.

MKL PARDISO (through pypardiso's ctypes binding) in real symmetric indefinite mode
(``mtype = -2``) on the upper triangle, with every diagonal entry stored (explicit
zeros included; `SparsityPattern` guarantees it), Bunch-Kaufman pivoting with pivot
perturbation, scaling and weighted matching (recommended by Intel for saddle-point
systems), and iterative refinement. The symbolic analysis is done once per pattern
when ``reuse_analysis`` is on; each Newton iteration then pays only the numerical
factorisation, and extra solves with the same factors are cheap. PARDISO can factor in
single precision (``precision='single'``: MKL's ``iparm(28)``, 1.4-1.5x faster on the
actuator's tangents) with iterative refinement in double precision on top. By
default PARDISO runs in MKL's conditional numerical reproducibility mode (``iparm(34)``,
the thread count), so a factorisation repeats bit for bit, and one and two threads give
the same factors: a curve is the same from run to run, on one thread (the library
build's workers) or two.

Without pypardiso (no MKL), scipy's SuperLU on the full matrix is the fallback:
correct, but 40-100x slower at 50k unknowns (FE-NOTES.md).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

__all__ = ["SymmetricSolver", "pardiso_available"]


def pardiso_available() -> bool:
    """Whether pypardiso and its MKL runtime can be loaded."""
    try:
        import pypardiso  # noqa: F401
        from pypardiso.pardiso_wrapper import PyPardisoSolver
        PyPardisoSolver()
    except Exception:  # ImportError, or MKL's runtime missing
        return False
    return True


def mkl_threads(ps) -> int:
    """The number of threads MKL (PARDISO) will use, from the runtime ``ps`` loaded
    (a pypardiso solver)."""
    try:
        return max(1, int(ps.libmkl.mkl_get_max_threads()))
    except (AttributeError, OSError):  # an MKL runtime without the service function
        return 1


class SymmetricSolver:
    """Factor-and-solve for a symmetric matrix given by its upper triangle (CSR).

    Parameters
    ----------
    backend : {'auto', 'pardiso', 'superlu'}
        'auto' takes PARDISO when available.
    reuse_analysis : bool
        Keep PARDISO's symbolic analysis (ordering) across factorisations of matrices
        with the same pattern.
    refine_steps : int or None
        Iterative refinement steps of every solve but those with ``refine=False``, with
        the residual of the full symmetric matrix in double precision (the bordered
        matrix mixes scales of 1e-9 to 1e6). None: 0 in double precision, 1 in single.
        (Single-precision factors solve the actuator's tangent to a relative residual
        of about 3e-6, and three steps took it to 3e-12; Newton needs far less than
        double precision, and with one step it took the same iterations as in double
        precision on `coarse`, docs/fe-convergence.md.)
    precision : {'double', 'single'}
        Arithmetic of PARDISO's factorisation and solves (its ``iparm(28)``); the
        inertia is that of the single-precision factors. SuperLU always factors in
        double precision.
    reproducible : bool
        PARDISO in MKL's conditional numerical reproducibility mode (``iparm(34)`` =
        MKL's thread count): factorisations repeat bit for bit, on one thread or two.
        Its factors solve about twice as slowly on two threads (0.016 s against 0.0085
        s per refined `coarse` solve), so a two-thread `coarse` curve took 14-21 %
        longer (docs/fe-convergence.md, "Eighteenth session"). False: MKL's default,
        faster, but on two threads a factorisation varies from run to run in its last
        bits. SuperLU is always reproducible.

    Two sets of factors can be kept (``slot`` 0 and 1 of `factor` and `solve`), of
    matrices with the same pattern: with PARDISO they are its factors ``mnum`` 1 and 2
    of one analysis, so (with ``reuse_analysis``) a matrix factored in slot 1 gets
    exactly the factors slot 0 would have given it. A new analysis (another pattern,
    or every factorisation in slot 0 without ``reuse_analysis``) empties the other set.

    Attributes
    ----------
    backend : str
        The backend in use.
    factor_time_s, solve_time_s : float
        Accumulated wall time of factorisations and solves (refinement included) [s].
    n_factor, n_solve, n_refine : int
        Number of factorisations, solves and refinement steps.
    """

    def __init__(self, backend: str = "auto", reuse_analysis: bool = True, refine_steps: int | None = None,
                 precision: str = "double", reproducible: bool = True):
        if backend not in ("auto", "pardiso", "superlu"):
            raise ValueError(f"SymmetricSolver: `backend` must be 'auto', 'pardiso' or 'superlu', got {backend!r}")
        if precision not in ("double", "single"):
            raise ValueError(f"SymmetricSolver: `precision` must be 'double' or 'single', got {precision!r}")
        if not isinstance(reproducible, bool):
            raise ValueError(f"SymmetricSolver: `reproducible` must be True or False, got {reproducible!r}")
        if backend == "auto":
            backend = "pardiso" if pardiso_available() else "superlu"
        elif backend == "pardiso" and not pardiso_available():
            raise ImportError("SymmetricSolver: the 'pardiso' backend needs pypardiso with MKL "
                              "(pip install pypardiso)")
        self.backend = backend
        self.reuse_analysis = reuse_analysis
        self.reproducible = reproducible
        self.precision = precision if backend == "pardiso" else "double"
        if refine_steps is None:
            refine_steps = 1 if self.precision == "single" else 0
        self.refine_steps = int(refine_steps)
        self.n_refine = 0
        self._dtype = np.float32 if self.precision == "single" else np.float64
        self._values = [None, None]  # the matrices' values in PARDISO's precision
        self._upper = [None, None]
        self._diagonal = [None, None]  # of the matrices, for the refinement's products
        self.factor_time_s = 0.0
        self.solve_time_s = 0.0
        self.n_factor = 0
        self.n_solve = 0
        self._pardiso = None
        self._analysed_pattern = None
        self._matrix = [None, None]
        self._lu = [None, None]
        self._index_cache = None

    # ---------------------------------------------------------------- PARDISO
    def _new_pardiso(self):
        from pypardiso.pardiso_wrapper import PyPardisoSolver

        ps = PyPardisoSolver(mtype=-2)
        ps.iparm[:] = 0
        ps.set_iparm(1, 1)  # do not use defaults for everything
        ps.set_iparm(2, 2)  # nested dissection (METIS) ordering
        ps.set_iparm(8, 0)  # iterative refinement only after perturbed pivots (MKL default)
        ps.set_iparm(10, 8)  # pivot perturbation 1e-8
        ps.set_iparm(11, 1)  # symmetric scaling
        ps.set_iparm(13, 1)  # weighted matching
        if self.precision == "single":
            ps.set_iparm(28, 1)  # single-precision factors and solves (arrays in float32)
        if self.reproducible:
            # conditional numerical reproducibility: with the thread count given, the
            # threads' share of the work is fixed, so a factorisation repeats bitwise
            # (without it, two threads gave three or four different solutions in eight
            # factorisations of one matrix; one and two threads give the same factors)
            ps.set_iparm(34, mkl_threads(ps))
        return ps

    def _one_based(self, A):
        """PARDISO's one-based row pointers and column indices of ``A``, kept while
        successive matrices share their index arrays (`SparsityPattern.assemble`)."""
        cached = self._index_cache
        if cached is None or cached[0] is not A.indptr or cached[1] is not A.indices:
            cached = (A.indptr, A.indices, A.indptr.astype(np.int32) + 1, A.indices.astype(np.int32) + 1)
            self._index_cache = cached
        return cached[2], cached[3]

    def _pardiso_call(self, phase: int, A, b, slot: int = 0):
        """One PARDISO phase (pypardiso's argument list, with cached one-based indices)
        on the factors ``mnum = slot + 1`` of at most two."""
        import ctypes

        ps = self._pardiso
        ps.set_phase(phase)
        ia, ja = self._one_based(A)
        values = self._values[slot] if self._values[slot] is not None else A.data
        b = np.asfortranarray(b, dtype=self._dtype)
        x = np.zeros_like(b)
        error = ctypes.c_int32(0)
        i32 = ctypes.POINTER(ctypes.c_int32)
        real = ctypes.POINTER(ctypes.c_float if self._dtype == np.float32 else ctypes.c_double)
        ps._mkl_pardiso(ps.pt.ctypes.data_as(ctypes.POINTER(ps._pt_type[0])),
                        ctypes.byref(ctypes.c_int32(2)), ctypes.byref(ctypes.c_int32(slot + 1)),
                        ctypes.byref(ctypes.c_int32(ps.mtype)), ctypes.byref(ctypes.c_int32(phase)),
                        ctypes.byref(ctypes.c_int32(A.shape[0])), values.ctypes.data_as(real),
                        ia.ctypes.data_as(i32), ja.ctypes.data_as(i32), ps.perm.ctypes.data_as(i32),
                        ctypes.byref(ctypes.c_int32(1 if b.ndim == 1 else b.shape[1])),
                        ps.iparm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(ps.msglvl)),
                        b.ctypes.data_as(real), x.ctypes.data_as(real), ctypes.byref(error))
        if error.value != 0:
            from pypardiso.pardiso_wrapper import PyPardisoError

            raise PyPardisoError(error.value)
        return np.ascontiguousarray(x, dtype=np.float64)

    def factor(self, upper: sp.csr_matrix, slot: int = 0) -> None:
        """Factor the symmetric matrix whose upper triangle (with full diagonal) is
        ``upper``, into factor set ``slot`` (0 or 1)."""
        if slot not in (0, 1):
            raise ValueError(f"SymmetricSolver.factor: `slot` must be 0 or 1, got {slot!r}")
        t0 = time.perf_counter()
        self._upper[slot] = upper
        self._diagonal[slot] = upper.diagonal() if self.refine_steps else None
        if self.backend == "pardiso":
            A = upper if upper.has_sorted_indices else upper.sorted_indices()
            self._matrix[slot] = A
            self._values[slot] = A.data.astype(np.float32) if self.precision == "single" else None
            key = (A.shape[0], A.nnz)
            if self._pardiso is None:
                self._pardiso = self._new_pardiso()
            b = np.zeros((A.shape[0], 1))
            if self._analysed_pattern == key and (self.reuse_analysis or slot == 1):
                self._pardiso_call(22, A, b, slot)
            else:  # a new analysis invalidates both factor sets
                self._pardiso_call(12, A, b, slot)
                self._analysed_pattern = key
                self._matrix[1 - slot] = None
        else:
            from scipy.sparse.linalg import splu

            full = (upper + sp.triu(upper, k=1).T).tocsc()
            self._lu[slot] = splu(full)
        self.factor_time_s += time.perf_counter() - t0
        self.n_factor += 1

    def _solve_once(self, rhs, slot):
        if self.backend == "pardiso":
            if self._matrix[slot] is None:
                raise RuntimeError(f"SymmetricSolver.solve: no factors in slot {slot}")
            b = np.asfortranarray(rhs.reshape(rhs.shape[0], -1), dtype=float)
            return self._pardiso_call(33, self._matrix[slot], b, slot).reshape(rhs.shape)
        return self._lu[slot].solve(rhs)

    def _matvec(self, x, slot):
        U = self._upper[slot]
        return U @ x + U.T @ x - self._diagonal[slot].reshape((-1,) + (1,) * (x.ndim - 1)) * x

    def solve(self, rhs: np.ndarray, slot: int = 0, refine: bool = True) -> np.ndarray:
        """Solve with the factors of ``slot``; ``rhs`` shape (n,) or (n, k). Without
        ``refine`` the solve is not refined (`refine_steps` is skipped): for a matrix
        that only approximates the one wanted, such as a chord step's stale tangent,
        whose error is far above single precision's."""
        t0 = time.perf_counter()
        x = self._solve_once(rhs, slot)
        for _ in range(self.refine_steps if refine else 0):
            x = x + self._solve_once(rhs - self._matvec(x, slot), slot)
            self.n_refine += 1
        self.solve_time_s += time.perf_counter() - t0
        self.n_solve += 1
        return x

    def has_factors(self, slot: int = 0) -> bool:
        """Whether factor set ``slot`` holds factors (a new analysis empties the other set)."""
        return (self._matrix if self.backend == "pardiso" else self._lu)[slot] is not None

    def inertia(self):
        """(positive, negative) eigenvalue counts of the last PARDISO factorisation, or None."""
        if self.backend != "pardiso" or self._pardiso is None:
            return None
        return int(self._pardiso.iparm[21]), int(self._pardiso.iparm[22])

    def release(self) -> None:
        """Free PARDISO's internal memory."""
        if getattr(self, "_pardiso", None) is not None:
            try:  # phase -1 with this handle's maxfct (pypardiso's own call passes 1)
                A = next((m for m in self._matrix if m is not None), None)
                if A is None:
                    self._pardiso.free_memory(everything=True)
                else:
                    self._pardiso_call(-1, A, np.zeros((A.shape[0], 1)))
            except Exception:
                pass
            self._pardiso = None
            self._analysed_pattern = None
            self._index_cache = None
            self._matrix = [None, None]
            self._values = [None, None]

    def __del__(self):
        self.release()
