"""Homogeneous-deformation patch tests on a distorted unit cube (P2 displacement and
P1 pressure represent homogeneous states exactly, so the discrete solution must be
exact to round-off on any straight-sided mesh)."""

import numpy as np
import pytest

from actuator_fe.assembly import MixedProblem
from actuator_fe.linsolve import SymmetricSolver
from actuator_fe.materials import Gent, NeoHookean, ecoflex
from fe_helpers import cube_patch


def _newton(pb, z, target, tol=1e-11, iters=20):
    solver = SymmetricSolver()
    for _ in range(iters):
        ev = pb.evaluate(z, target)
        if np.abs(ev.residual).max() < tol:
            return z
        solver.factor(ev.matrix)
        z = z.copy()
        z[pb.free] += solver.solve(-ev.residual)
    raise AssertionError("patch Newton did not converge")


def test_hydrostatic_dilation_is_exact():
    """Near-incompressible neo-Hookean cube, loaded on three faces by the volume-
    controlled pressure: u = (lambda - 1) X, p = K (lambda^3 - 1), p_c = -p."""
    K, G, lam = 50.0, 3.0, 1.1
    tm = cube_patch(n=2, distort=0.3, two_materials=False)
    pb = MixedProblem(tm, {"solid": NeoHookean(shear_modulus_Pa=G, bulk_modulus_Pa=K)})
    z = _newton(pb, pb.zero_state(), -lam ** 3)
    U = pb.nodal_displacement(z)
    assert np.abs(U - (lam - 1.0) * pb.X.T).max() < 1e-10
    p_exact = K * (lam ** 3 - 1.0)
    assert np.abs(z[pb.n_u:pb.pc_index] - p_exact).max() < 1e-8 * p_exact
    assert z[pb.pc_index] == pytest.approx(-p_exact, rel=1e-10)


def test_uniaxial_gent_stress_is_exact():
    """Incompressible Gent cube in uniaxial tension: with the homogeneous state the
    residual vanishes except on the face x = 1, where the reactions add up to the
    nominal stress P11 times the reference area."""
    lam = 1.6
    mat = ecoflex()
    tm = cube_patch(n=2, distort=0.3, two_materials=False)
    pb = MixedProblem(tm, {"solid": mat})
    F = np.diag([lam, lam ** -0.5, lam ** -0.5])
    z = pb.zero_state()
    z[:pb.n_u] = ((F - np.eye(3)) @ pb.X).T.ravel()
    I1 = lam ** 2 + 2.0 / lam
    _, dpsi, _ = mat.energy_derivatives(np.array(I1))
    p = -dpsi * (2.0 / lam - 2.0 / 3.0 * I1)  # lateral faces traction-free
    z[pb.n_u:pb.pc_index] = p
    P11 = dpsi * (2.0 * lam - 2.0 / 3.0 * I1 / lam) + p / lam
    ev = pb.evaluate(z, 0.0)
    R = np.zeros(pb.n_total)
    R[pb.free] = ev.residual
    Ru = R[:pb.n_u].reshape(-1, 3)
    on_face = np.abs(pb.X[0] - 1.0) < 1e-12
    scale = abs(P11)
    assert np.abs(Ru[~on_face]).max() < 1e-10 * scale
    assert np.abs(Ru[on_face][:, 1:]).max() < 1e-10 * scale
    assert Ru[on_face, 0].sum() == pytest.approx(P11, rel=1e-10)
    assert np.abs(R[pb.n_u:pb.pc_index]).max() < 1e-14  # J = 1 exactly


def test_pressure_is_discontinuous_across_materials():
    tm = cube_patch(n=2)
    mats = {"ecoflex": Gent(shear_modulus_Pa=1.0, locking_parameter=5.0),
            "elite": NeoHookean(shear_modulus_Pa=3.0, bulk_modulus_Pa=50.0)}
    pb = MixedProblem(tm, mats)
    # each material has its own vertices: the interface x = 0.5 (9 vertices) is doubled
    assert pb.n_p == tm.mesh.nvertices + 9
