"""The coarse PneuNet actuator (committed meshes): half model against full model, and
the basic physics of the curves (zero response at zero volume, bending towards the
bottom layer, pressure rising then flattening)."""

from dataclasses import replace

import numpy as np
import pytest

from actuator_fe.constants import G_PA, KAPPA_REF_PER_M, V0_M3
from actuator_fe.materials import NeoHookean, ecoflex, elite_double
from actuator_fe.mesh_io import load_committed_mesh
from actuator_fe.solver import InflationSettings, inflate

MATERIALS = {"ecoflex": ecoflex(), "elite": elite_double()}


def _run(name, max_dv, **kw):
    settings = InflationSettings(volume_scale_m3=V0_M3, max_volume_change=max_dv, initial_increment=0.2,
                                 max_increment=0.4, **kw)
    return inflate(load_committed_mesh(name), MATERIALS, settings)


@pytest.fixture(scope="module")
def half_t4():
    return _run("actuator_t4.0_half_coarse", 0.6)


def test_half_model_matches_full_model(half_t4):
    full = _run("actuator_t4.0_full_coarse", 0.6)
    half = half_t4
    assert half.volume_factor == 2 and full.volume_factor == 1
    assert half.success and full.success
    dv = half.volume_change_m3[1:]
    p_full = np.interp(dv, full.volume_change_m3, full.pressure_Pa)
    k_full = np.interp(dv, full.volume_change_m3, full.curvature_per_m)
    dp = np.max(np.abs(half.pressure_Pa[1:] - p_full) / np.abs(p_full))
    dk = np.max(np.abs(half.curvature_per_m[1:] - k_full) / np.abs(k_full))
    print(f"\nhalf ({half.n_dofs} dofs) vs full ({full.n_dofs} dofs) at dV = {np.round(dv / V0_M3, 3)}: "
          f"max relative difference in p {dp:.2e}, in kappa {dk:.2e}")
    assert dp < 0.01 and dk < 0.01


def test_actuator_curves_are_physical(half_t4):
    r = half_t4
    assert r.volume_change_m3[0] == 0 and r.pressure_Pa[0] == 0 and r.curvature_per_m[0] == 0
    assert np.all(np.diff(r.volume_change_m3) > 0)
    assert np.all(r.pressure_Pa[1:] > 0)
    assert np.all(np.diff(r.curvature_per_m) > 0)  # bends towards the bottom layer, more and more
    # the pressure-volume curve is concave (softening towards the plateau)
    slope = np.diff(r.pressure_Pa) / np.diff(r.volume_change_m3)
    assert np.all(np.diff(slope) < 0)
    assert np.all(r.newton_iterations[1:] <= 10)
    assert r.settings["volume_scale_m3"] == V0_M3
    print(f"\nt = 4 mm coarse: dV {np.round(r.volume_change_m3 / V0_M3, 3)}, P {np.round(r.pressure_Pa / G_PA, 4)}, "
          f"K {np.round(r.curvature_per_m / KAPPA_REF_PER_M, 4)}")


def test_stop_reasons_are_results():
    r = _run("actuator_t4.0_half_coarse", 5.0, curvature_stop=0.02)
    assert r.success and r.stop_reason == "curvature_reached"
    assert r.curvature_per_m[-1] / KAPPA_REF_PER_M >= 0.02
    r = _run("actuator_t4.0_half_coarse", 5.0, max_steps=1)
    assert not r.success and r.stop_reason == "max_steps"
    assert len(r.volume_change_m3) == 2


def test_projected_line_search_converges_to_the_same_states(half_t4):
    """The projected line search changes how Newton gets to each state, not the states:
    the same curve as the default search, to the solver's tolerance."""
    r = _run("actuator_t4.0_half_coarse", 0.6, line_search="projected")
    ref = half_t4
    assert r.success
    p_ref = np.interp(r.volume_change_m3[1:], ref.volume_change_m3, ref.pressure_Pa)
    k_ref = np.interp(r.volume_change_m3[1:], ref.volume_change_m3, ref.curvature_per_m)
    np.testing.assert_allclose(r.volume_change_m3, ref.volume_change_m3, rtol=1e-9)
    np.testing.assert_allclose(r.pressure_Pa[1:], p_ref, rtol=1e-5)
    np.testing.assert_allclose(r.curvature_per_m[1:], k_ref, rtol=1e-5)
    assert r.settings["line_search"] == "projected"


@pytest.mark.parametrize("bad", [dict(stall_reduction=1.0), dict(stall_reduction=-0.1),
                                 dict(rescue_increments=(0.1, -0.2)), dict(rescue_iterations=0),
                                 dict(line_search="wolfe"), dict(line_search_ratio=1.0),
                                 dict(line_search_steps=0), dict(rescue_line_searches=()),
                                 dict(rescue_line_searches=("residual", "exact")),
                                 dict(stall_accept_tol=1e-9), dict(stall_accept_tol=1.0),
                                 dict(retry_after_stall=1), dict(retry_after_exhausted=0),
                                 dict(pseudo_transient_increments=(0.1, 0.0)),
                                 dict(pseudo_transient_damping=0.0), dict(chord_below=1e-7),
                                 dict(chord_below=1.0), dict(inertia_correction=0.0),
                                 dict(inertia_correction=1.0), dict(inertia_correction="1e-4"),
                                 dict(inertia_probe_every=-1), dict(inertia_probe_every=1.5),
                                 dict(snap_line_search="wolfe"), dict(factor_precision="half"),
                                 dict(reproducible=1), dict(rescue_gent_limit=1.5),
                                 dict(rescue_gent_limit=-0.1), dict(rescue_gent_limit="0.97")])
def test_bad_continuation_settings_name_the_parameter(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        InflationSettings(**bad)


def test_rescue_attempt_mechanics():
    """`_rescue` tries its increments from the last state with the persistent settings,
    restores the caller's settings, and reports failure as None."""
    from actuator_fe.assembly import MixedProblem
    from actuator_fe.linsolve import SymmetricSolver
    from actuator_fe.solver import _Newton, _rescue

    pb = MixedProblem(load_committed_mesh("actuator_t4.0_half_coarse"), MATERIALS)
    z0 = pb.zero_state()
    v0 = pb.cavity_volume(z0)
    target = lambda dv: v0 + dv * V0_M3 / 2  # noqa: E731 - half model
    s = InflationSettings(volume_scale_m3=V0_M3, rescue_increments=(0.05,), rescue_iterations=20)
    newton = _Newton(pb, s, SymmetricSolver())
    out = _rescue(newton, z0, 0.0, target, v0)
    assert newton.s is s
    assert out is not None and out[4] == pytest.approx(0.05)
    assert abs(out[1].volume - target(0.05)) < 1e-6 * v0  # the residual tolerance on the volume
    s1 = InflationSettings(volume_scale_m3=V0_M3, rescue_increments=(0.05,), rescue_iterations=1)
    newton = _Newton(pb, s1, SymmetricSolver())
    assert _rescue(newton, z0, 0.0, target, v0) is None and newton.s is s1
    # with two line searches, each is tried: twice the iterations of one failing pass
    s2 = replace(s1, rescue_line_searches=("residual", "projected"))
    calls = []
    newton = _Newton(pb, s2, SymmetricSolver())
    run = newton.run
    newton.run = lambda *a: calls.append(a[3].line_search) or run(*a)
    assert _rescue(newton, z0, 0.0, target, v0) is None
    assert calls == ["residual", "projected"]


def test_pseudo_transient_rescue_reaches_newtons_state():
    """`_Newton.relax` (damped iterations, the residual unchanged) converges to the state
    Newton converges to at the same volume; `_rescue`'s second pass uses it, counts it,
    and fails as None when its iterations are too few. The settings' fingerprint
    leaves the pass out while it is disabled (older libraries' keys stay valid)."""
    from actuator_fe.assembly import MixedProblem
    from actuator_fe.linsolve import SymmetricSolver
    from actuator_fe.solver import _Newton, _rescue

    pb = MixedProblem(load_committed_mesh("actuator_t4.0_half_coarse"), MATERIALS)
    z0 = pb.zero_state()
    v0 = pb.cavity_volume(z0)
    target = lambda dv: v0 + dv * V0_M3 / 2  # noqa: E731 - half model
    s = InflationSettings(volume_scale_m3=V0_M3, pseudo_transient_increments=(0.3,), rescue_iterations=40,
                          residual_tol=1e-9)
    newton = _Newton(pb, s, SymmetricSolver())
    ok, z_n, ev_n, its_n, _, _ = newton.run(z0, target(0.3), v0)
    assert ok
    ok, z_r, ev_r, its_r, hist, msg = newton.relax(z0, target(0.3), v0, 40, s.pseudo_transient_damping)
    assert ok, msg
    assert hist[-1] < 1e-9 and its_r >= its_n  # damping costs iterations from a plain start
    assert abs(z_r[pb.pc_index] - z_n[pb.pc_index]) < 1e-6 * abs(z_n[pb.pc_index])
    u = slice(0, pb.n_u)
    assert np.max(np.abs(z_r[u] - z_n[u])) < 1e-5 * np.max(np.abs(z_n[u]))  # 1.1e-6 measured
    out = _rescue(newton, z0, 0.0, target, v0, pseudo_transient=True)
    assert out is not None and out[4] == pytest.approx(0.3) and newton.n_pseudo_transient == 1
    few = _Newton(pb, replace(s, rescue_iterations=1), SymmetricSolver())
    assert _rescue(few, z0, 0.0, target, v0, pseudo_transient=True) is None and few.n_pseudo_transient == 0
    assert "pseudo_transient_increments" not in InflationSettings().parameters()
    assert "pseudo_transient_damping" not in InflationSettings().parameters()
    assert s.parameters()["pseudo_transient_increments"] == (0.3,)


@pytest.mark.parametrize("increments", [(), (0.05,)])
def test_pseudo_transient_pass_follows_a_failed_newton_rescue(monkeypatch, increments):
    """`inflate` runs the pseudo-transient pass only when it is enabled and only after the
    Newton rescue has failed (an unreachable tolerance makes every attempt fail)."""
    import actuator_fe.solver as S

    tm = load_committed_mesh("shell_octant_ratio1.5_level1")
    mats = {"solid": NeoHookean(shear_modulus_Pa=1.0e4, bulk_modulus_Pa=1.0e7)}
    calls, real = [], S._rescue

    def rescue(newton, z0, dv_prev, target_volume, v0, pseudo_transient=False):
        calls.append(pseudo_transient)
        return real(newton, z0, dv_prev, target_volume, v0, pseudo_transient)

    monkeypatch.setattr(S, "_rescue", rescue)
    s = InflationSettings(max_volume_change=0.3, residual_tol=1e-17, max_newton_iterations=3,
                          rescue_increments=(0.05,), rescue_iterations=2, pseudo_transient_increments=increments)
    r = inflate(tm, mats, s)
    assert r.stop_reason == "increment_below_minimum"
    assert calls == ([False, True] if increments else [False])
    assert r.timings["n_pseudo_transient_steps"] == 0


def test_stall_acceptance_takes_the_best_state_of_a_stalled_attempt():
    """With an unreachable tolerance (below the residual's rounding floor) Newton
    stalls at every step: without `stall_accept_tol` the run stops at once; with it,
    each step is accepted at its best state, counted, and its residual recorded."""
    tm = load_committed_mesh("shell_octant_ratio1.5_level1")
    mats = {"solid": NeoHookean(shear_modulus_Pa=1.0e4, bulk_modulus_Pa=1.0e7)}
    base = dict(max_volume_change=0.3, residual_tol=1e-17, max_newton_iterations=6)
    stuck = inflate(tm, mats, InflationSettings(**base, rescue_increments=()))
    assert stuck.stop_reason == "increment_below_minimum" and stuck.volume_change_m3.size == 1
    r = inflate(tm, mats, InflationSettings(**base, stall_accept_tol=1e-8))
    assert r.stop_reason == "max_volume_reached"
    assert r.timings["n_relaxed_steps"] == r.volume_change_m3.size - 1 > 0
    assert np.all(r.residual_norms[1:] < 1e-8)
    tight = inflate(tm, mats, InflationSettings(max_volume_change=0.3))
    p_tight = np.interp(r.volume_change_m3, tight.volume_change_m3, tight.pressure_Pa)
    np.testing.assert_allclose(r.pressure_Pa[1:], p_tight[1:], rtol=1e-4)


_RETRY_SETTINGS = {"stalled": "retry_after_stall", "exhausted": "retry_after_exhausted"}


@pytest.mark.parametrize("retry", [True, False])
@pytest.mark.parametrize("failure", list(_RETRY_SETTINGS))
def test_retry_after_a_failed_predicted_attempt_is_optional(monkeypatch, retry, failure):
    """A predicted attempt that stalls (or runs out of iterations) is retried from the
    last converged state at the same volume with ``retry_after_stall=True`` (the default;
    ``retry_after_exhausted=True``, not the default) and cut back at once otherwise. The
    other kind of failure is retried by its own setting."""
    import actuator_fe.solver as S

    tm = load_committed_mesh("shell_octant_ratio1.5_level1")
    mats = {"solid": NeoHookean(shear_modulus_Pa=1.0e4, bulk_modulus_Pa=1.0e7)}
    messages = {"stalled": f"{S._STALLED} (scaled residual 1.0e-02 -> 5.0e-03)", "exhausted": S._EXHAUSTED}
    setting = _RETRY_SETTINGS[failure]

    def run(kind, **kw):
        calls, real = [], S._guarded

        def guarded(newton, z, vt, v0, settings=None):
            calls.append(vt)
            if len(calls) == 2:  # the second step's attempt, the first from the predictor
                return False, z, None, 4, [1.0], messages[kind]
            return real(newton, z, vt, v0, settings)

        monkeypatch.setattr(S, "_guarded", guarded)
        r = inflate(tm, mats, InflationSettings(max_volume_change=0.2, **kw))
        monkeypatch.setattr(S, "_guarded", real)
        assert r.stop_reason == "max_volume_reached"
        return calls, r

    calls, r = run(failure, **{setting: retry})
    if retry:
        assert calls[2] == calls[1]  # same target volume, from the last state
    else:
        assert calls[2] < calls[1]  # cut back
    assert (setting in r.settings) and (r.settings[setting] is retry)
    assert (setting in InflationSettings(**{setting: retry}).parameters()) is not retry  # True: the older key
    other = next(kind for kind in messages if kind != failure)  # retried when its own setting says so
    calls, _ = run(other, **{setting: retry, _RETRY_SETTINGS[other]: True})
    assert calls[2] == calls[1]


def test_attempts_from_the_anchor_reuse_its_factors_and_give_the_same_iterates():
    """Every attempt from the last converged state after the first reuses that state's
    evaluation and factors: the same attempt, one factorisation fewer."""
    from actuator_fe.assembly import MixedProblem
    from actuator_fe.linsolve import SymmetricSolver
    from actuator_fe.solver import _Newton

    pb = MixedProblem(load_committed_mesh("actuator_t4.0_half_coarse"), MATERIALS)
    z0 = pb.zero_state()
    v0 = pb.cavity_volume(z0)
    s = InflationSettings(volume_scale_m3=V0_M3)
    anchored = _Newton(pb, s, SymmetricSolver())
    anchored.anchor_at(z0)
    first = anchored.run(z0, v0 + 0.05 * V0_M3 / 2, v0)
    n_factor, n_chord = anchored.solver.n_factor, anchored.n_chord
    second = anchored.run(z0, v0 + 0.02 * V0_M3 / 2, v0)
    assert anchored.n_anchor_reuses == 1 and first[0] and second[0]
    fresh = _Newton(pb, s, SymmetricSolver())
    plain = fresh.run(z0, v0 + 0.02 * V0_M3 / 2, v0)
    # the same iterates bit for bit (PARDISO's reproducible mode, test_fe_linsolve.py)
    assert second[3] == plain[3]
    assert second[4] == plain[4] and np.array_equal(second[1], plain[1])
    assert anchored.solver.n_factor - n_factor == fresh.solver.n_factor - 1
    # its chord step after the anchored first iteration solves with the anchor's factor set
    assert anchored.n_chord - n_chord == fresh.n_chord >= 1


def test_the_anchors_kept_evaluation_has_the_energy_of_the_new_target():
    """An attempt from the anchor reuses its evaluation with another target volume: the
    volume row and the Lagrangian's -p_c (V - V_t) term change with it."""
    from actuator_fe.assembly import MixedProblem
    from actuator_fe.linsolve import SymmetricSolver
    from actuator_fe.solver import _Newton

    pb = MixedProblem(load_committed_mesh("actuator_t4.0_half_coarse"), MATERIALS)
    z0 = pb.zero_state()
    v0 = pb.cavity_volume(z0)
    s = InflationSettings(volume_scale_m3=V0_M3)
    newton = _Newton(pb, s, SymmetricSolver())
    ok, z1, *_ = newton.run(z0, v0 + 0.05 * V0_M3 / 2, v0)
    assert ok and z1[pb.pc_index] > 0
    newton.anchor_at(z1)
    assert newton.run(z1, v0 + 0.08 * V0_M3 / 2, v0)[0]  # keeps z1's evaluation
    vt = v0 + 0.07 * V0_M3 / 2
    kept, _, _ = newton._anchored_start(vt, v0, s)
    assert newton.n_anchor_reuses == 1
    direct = pb.evaluate(z1, vt, tangent=False)
    assert kept.energy == pytest.approx(direct.energy, rel=1e-12)
    np.testing.assert_allclose(kept.residual, direct.residual, rtol=0, atol=1e-12 * np.abs(direct.residual).max())


def test_chord_steps_reach_the_same_states_with_fewer_factorisations(half_t4):
    """Full Newton's last iterations on the attempt's latest factors (``chord_below``,
    the default) converge to the same states as fresh tangents throughout."""
    fresh = _run("actuator_t4.0_half_coarse", 0.6, chord_below=None)
    chord = half_t4
    assert chord.settings["chord_below"] == InflationSettings().chord_below
    assert fresh.timings["n_chord_iterations"] == 0 < chord.timings["n_chord_iterations"]
    assert chord.timings["n_factor"] < fresh.timings["n_factor"]
    assert np.all(chord.residual_norms[1:] < InflationSettings().residual_tol)
    np.testing.assert_allclose(chord.volume_change_m3, fresh.volume_change_m3)
    # both converged to the scaled residual 1e-6: the states agree to that level
    np.testing.assert_allclose(chord.pressure_Pa, fresh.pressure_Pa, rtol=1e-5)
    np.testing.assert_allclose(chord.curvature_per_m, fresh.curvature_per_m, rtol=1e-5, atol=1e-9)
    print(f"\nchord steps: {chord.timings['n_factor']} against {fresh.timings['n_factor']} factorisations, "
          f"{chord.timings['newton_iterations']} against {fresh.timings['newton_iterations']} iterations, "
          f"{chord.timings['n_chord_iterations']} chord iterations")
    assert "chord_below" not in InflationSettings(chord_below=None).parameters()


def test_benchmark_setting_overrides_are_parsed_and_checked():
    from actuator_fe.solver import parse_overrides

    assert parse_overrides(["chord_below=None", "max_increment=0.4"]) == {"chord_below": None,
                                                                           "max_increment": 0.4}
    for bad, word in (("chord_below", "NAME=VALUE"), ("chord_below=foo", "NAME=VALUE"),
                      ("chordbelow=1e-4", "chordbelow")):
        with pytest.raises(ValueError, match=word):
            parse_overrides([bad])


def test_inertia_correction_shifts_an_unstable_tangent_until_its_inertia_is_stable():
    """With ``inertia_correction``, a tangent with one negative eigenvalue too many (here
    made so by lowering one displacement diagonal entry) is factored shifted, until
    PARDISO counts one negative eigenvalue per constraint row; a stable tangent, or any
    tangent without the setting, is factored as it is."""
    from actuator_fe.assembly import MixedProblem
    from actuator_fe.linsolve import SymmetricSolver, pardiso_available
    from actuator_fe.solver import _Newton

    if not pardiso_available():
        pytest.skip("the inertia needs PARDISO")
    pb = MixedProblem(load_committed_mesh("actuator_t4.0_half_coarse"), MATERIALS)
    z0 = pb.zero_state()
    K = pb.evaluate(z0, pb.cavity_volume(z0)).matrix
    s = InflationSettings(volume_scale_m3=V0_M3, inertia_correction=1e-4)
    newton = _Newton(pb, s, SymmetricSolver())
    stable = newton.n_negative_stable
    assert stable == int(np.sum(newton.is_p)) + 1
    assert newton._factor(K, s) is False and newton.n_inertia_corrections == 0
    assert newton.solver.inertia()[1] == stable
    i = int(np.flatnonzero(newton.is_u)[len(newton.is_u) // 3])
    row = slice(K.indptr[i], K.indptr[i + 1])
    assert K.indices[row][0] == i  # the diagonal entry comes first in its row
    unstable = K.copy()
    unstable.data[K.indptr[i]] = -unstable.data[K.indptr[i]]
    newton.solver.factor(unstable)
    assert newton.solver.inertia()[1] == stable + 1
    assert newton._factor(unstable, replace(s, inertia_correction=None)) is False
    assert newton._factor(unstable, s) is True
    assert newton.n_inertia_corrections >= 1 and newton.solver.inertia()[1] == stable
    assert newton._shift >= 1e-4
    np.testing.assert_array_equal(unstable.data[K.indptr[i]], -K.data[K.indptr[i]])  # not changed in place
    # SuperLU reports no inertia: the tangent is factored as it is
    plain = _Newton(pb, s, SymmetricSolver("superlu"))
    assert plain.solver.inertia() is None
    assert plain._factor(unstable, s) is False and plain.n_inertia_corrections == 0
    # without the probe the first factorisation is already the shifted one
    n_factor, n_corr = newton.solver.n_factor, newton.n_inertia_corrections
    assert newton._factor(unstable, s, probe=False) is True
    assert newton.solver.n_factor - n_factor == newton.n_inertia_corrections - n_corr >= 1
    assert newton.solver.inertia()[1] == stable
    assert "inertia_correction" not in InflationSettings(inertia_correction=None).parameters()
    assert InflationSettings().parameters()["inertia_correction"] == 1e-4
    # the probe's default (every iteration) keeps the thirteenth session's key
    assert "inertia_probe_every" not in InflationSettings().parameters()
    assert InflationSettings().parameters()["snap_line_search"] == "merit"
    assert "snap_line_search" not in InflationSettings(snap_line_search="residual").parameters()
    assert "snap_line_search" not in InflationSettings(inertia_correction=None).parameters()  # inert then
    assert "line_search_ratio" not in InflationSettings().parameters()
    assert InflationSettings(snap_line_search="projected").parameters()["line_search_ratio"] == 0.8
    assert InflationSettings(inertia_probe_every=2).parameters()["inertia_probe_every"] == 2
    assert "inertia_probe_every" not in InflationSettings(inertia_correction=None,
                                                          inertia_probe_every=2).parameters()


def test_inertia_correction_keeps_the_curve_on_stable_states_past_a_crease_spot():
    """Coarse t = 2.9 mm to dV = 7, with steps of up to 0.5 (the solver's largest before the
    twenty-sixth session; with 0.4, today's, Newton without the correction stays on stable
    states there): past dV = 5.5 (a local snap of the skin) Newton without the correction
    converges to equilibria with one unstable mode (one negative eigenvalue beyond the
    constraints); with it (the default) every converged state is stable, and the two
    curves agree before the spot."""
    from actuator_fe.assembly import MixedProblem
    from actuator_fe.linsolve import SymmetricSolver, pardiso_available
    from actuator_fe.solver import _Newton

    if not pardiso_available():
        pytest.skip("the inertia needs PARDISO")
    tagged = load_committed_mesh("actuator_t2.9_half_coarse")
    runs = {}
    for ic in (None, InflationSettings().inertia_correction):
        states = []
        s = InflationSettings(volume_scale_m3=V0_M3, max_volume_change=7.0, max_increment=0.5, inertia_correction=ic)
        r = inflate(tagged, MATERIALS, s, on_step=lambda pb, z, info: states.append((info["dV"], z.copy())))
        assert r.stop_reason == "max_volume_reached"
        runs[ic] = (r, states)
    pb = MixedProblem(tagged, MATERIALS, intorder=InflationSettings().quadrature_order)
    newton = _Newton(pb, InflationSettings(), SymmetricSolver())
    v0 = pb.cavity_volume(pb.zero_state())

    def unstable_modes(dv, z):
        newton.solver.factor(pb.evaluate(z, v0 + dv * V0_M3 / 2).matrix)
        return newton.solver.inertia()[1] - newton.n_negative_stable

    (plain, plain_states), (corrected, corrected_states) = runs.values()
    assert plain.timings["n_inertia_corrections"] == 0 < corrected.timings["n_inertia_corrections"]
    late = lambda states: [(dv, z) for dv, z in states if dv > 5.0]  # noqa: E731
    modes_plain = [unstable_modes(dv, z) for dv, z in late(plain_states)]
    modes_corrected = [unstable_modes(dv, z) for dv, z in late(corrected_states)]
    print(f"\nunstable modes past dV = 5: without the correction {modes_plain}, with it {modes_corrected}; "
          f"{corrected.timings['n_inertia_corrections']} corrections")
    assert max(modes_plain) == 1 and max(modes_corrected) == 0
    # the same steps and states up to the spot
    n = 14  # dV = 5.039
    np.testing.assert_allclose(plain.volume_change_m3[:n + 1], corrected.volume_change_m3[:n + 1])
    np.testing.assert_allclose(plain.pressure_Pa[:n + 1], corrected.pressure_Pa[:n + 1], rtol=1e-6)
    # the residual search in the corrected attempts (the solver before the fifteenth
    # session; the default is the merit search) reaches the same stable state at dV = 7
    residual_states = []
    s = InflationSettings(volume_scale_m3=V0_M3, max_volume_change=7.0, max_increment=0.5, snap_line_search="residual")
    residual = inflate(tagged, MATERIALS, s,
                       on_step=lambda pb, z, info: residual_states.append((info["dV"], z.copy())))
    modes_residual = [unstable_modes(dv, z) for dv, z in late(residual_states)]
    print(f"residual search in the corrected attempts: unstable modes {modes_residual}, "
          f"{residual.timings['n_factor']} factorisations against {corrected.timings['n_factor']}")
    assert residual.stop_reason == "max_volume_reached" and max(modes_residual) == 0
    assert residual.timings["n_merit_searches"] == 0 < corrected.timings["n_merit_searches"]
    assert plain.timings["n_merit_searches"] == 0  # no corrections, no snapping attempts
    assert residual.pressure_Pa[-1] == pytest.approx(corrected.pressure_Pa[-1], rel=1e-6)
    assert residual.curvature_per_m[-1] == pytest.approx(corrected.curvature_per_m[-1], rel=1e-5)


@pytest.mark.parametrize("limit", [None, 0.0])
def test_no_rescue_at_or_above_the_rescue_gent_limit(monkeypatch, limit):
    """A run whose last converged state is at or above `rescue_gent_limit` of the lock
    stops without a rescue (here the limit 0: every state), and says so; with None the
    rescue is tried. The limit is in the settings' key unless it is None (older
    libraries' keys stay valid) or there is no rescue to limit."""
    import actuator_fe.solver as S

    tm = load_committed_mesh("shell_octant_ratio1.5_level1")
    mats = {"solid": NeoHookean(shear_modulus_Pa=1.0e4, bulk_modulus_Pa=1.0e7)}
    calls, real = [], S._rescue

    def rescue(*args, **kwargs):
        calls.append(kwargs.get("pseudo_transient", False))
        return real(*args, **kwargs)

    monkeypatch.setattr(S, "_rescue", rescue)
    s = InflationSettings(max_volume_change=0.3, residual_tol=1e-17, max_newton_iterations=3,
                          rescue_increments=(0.05,), rescue_iterations=2, pseudo_transient_increments=(0.05,),
                          rescue_gent_limit=limit)
    r = inflate(tm, mats, s)
    assert r.stop_reason == "increment_below_minimum"
    assert calls == ([] if limit == 0.0 else [False, True])
    assert ("no rescue at (I1bar-3)/Jm >= rescue_gent_limit = 0.0" in r.message) == (limit == 0.0)
    assert ("rescue_gent_limit" in s.parameters()) == (limit is not None)
    assert "rescue_gent_limit" not in replace(s, rescue_increments=(), pseudo_transient_increments=()).parameters()
