"""Small meshes for the solver tests that need no mesher (unit-cube patches), and the
committed coarse actuator at a small random state."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import skfem as fem

from actuator_fe.tagged_mesh import TaggedMesh


def cube_patch(n: int = 2, distort: float = 0.0, seed: int = 0, two_materials: bool = True) -> TaggedMesh:
    """Unit cube [0, 1]^3 of tetrahedra with rollers on x = 0, y = 0, z = 0.

    The three other faces form the boundary ``cavity`` (the "cavity" is then the
    outside, its volume ``-|solid|``: fine for tangent and patch checks). Interior nodes
    are moved randomly by up to ``distort`` of the spacing, so the patch is irregular.
    """
    m = fem.MeshTet.init_tensor(*(np.linspace(0.0, 1.0, n + 1),) * 3)
    if distort:
        rng = np.random.default_rng(seed)
        p = m.p.copy()
        interior = np.all((p > 1e-9) & (p < 1 - 1e-9), axis=0)
        p[:, interior] += distort / n * rng.uniform(-1, 1, size=(3, int(interior.sum())))
        m = fem.MeshTet(p, m.t)
    cent = m.p[:, m.t].mean(axis=1)
    if two_materials:
        sub = {"ecoflex": np.flatnonzero(cent[0] < 0.5), "elite": np.flatnonzero(cent[0] >= 0.5)}
    else:
        sub = {"solid": np.arange(m.nelements)}
    tol = 1e-9
    bnd = {"cavity": m.facets_satisfying(lambda x: (x[0] > 1 - tol) | (x[1] > 1 - tol) | (x[2] > 1 - tol),
                                         boundaries_only=True),
           "sx": m.facets_satisfying(lambda x: x[0] < tol, boundaries_only=True),
           "sy": m.facets_satisfying(lambda x: x[1] < tol, boundaries_only=True),
           "sz": m.facets_satisfying(lambda x: x[2] < tol, boundaries_only=True)}
    return TaggedMesh(mesh=m, subdomains=sub, boundaries=bnd, symmetry={"sx": 0, "sy": 1, "sz": 2})


def coarse_actuator_at_random_state(seed: int, pressures: bool = True):
    """The committed coarse half actuator (t = 2.9 mm, 4-point quadrature) with its two
    materials, and a small random state of it: displacements of about 2e-6 m and, with
    ``pressures``, material pressures of about 1e3 Pa. Returns (problem, state)."""
    from actuator_fe.assembly import MixedProblem
    from actuator_fe.materials import ecoflex, elite_double
    from actuator_fe.mesh_io import load_committed_mesh

    pb = MixedProblem(load_committed_mesh("actuator_t2.9_half_coarse"),
                      {"ecoflex": ecoflex(), "elite": elite_double()}, intorder=2)
    rng = np.random.default_rng(seed)
    z = pb.zero_state()
    z[:pb.n_u] = 2e-6 * rng.standard_normal(pb.n_u)
    if pressures:
        z[pb.n_u:pb.pc_index] = 1e3 * rng.standard_normal(pb.n_p)
    return pb, z


def load_bench_script(name: str):
    """The module of ``bench/<name>.py`` (the benchmarks are scripts, not a package)."""
    path = Path(__file__).resolve().parents[1] / "bench" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
