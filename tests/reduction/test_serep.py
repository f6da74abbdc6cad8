"""SEREP: reduced eigenvalues equal the full model's, T expands masters to mode shapes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla

from fem import PinSpec, TipSpec, apply_pin, assemble_beam, natural_frequencies_hz, solve_modes
from reduction import ReductionError, reduce_at_sensor, serep


@pytest.fixture
def pinned(steel_rig):
    rig = dataclasses.replace(steel_rig, tip=TipSpec(mass_kg=0.2))
    model = assemble_beam(rig)
    return rig, model, solve_modes(apply_pin(model, 0.2345), 4)


@pytest.mark.parametrize("p", [1, 2])
def test_reduced_eigenvalues_equal_full_model_with_point_masters(pinned, p):
    rig, model, modes = pinned
    # Masters not listed first, and not in ascending order: points inside elements.
    masters = model.probe_rows([0.9137, 0.6021][:p] if p == 2 else [0.7311])
    red = serep(modes.system.free_stiffness, model.mass, modes.free_shapes[:, :p], masters)
    lam = sla.eigh(red.stiffness, red.mass, eigvals_only=True)
    np.testing.assert_allclose(lam, modes.eigenvalues[:p], rtol=1e-8)


def test_reduced_eigenvalues_with_dof_index_masters(pinned):
    _, model, modes = pinned
    masters = np.array([model.dof_count - 1, 37])  # tip slope DOF, then an interior DOF
    red = serep(modes.system.free_stiffness, model.mass, modes.free_shapes[:, :2], masters)
    lam = sla.eigh(red.stiffness, red.mass, eigvals_only=True)
    np.testing.assert_allclose(lam, modes.eigenvalues[:2], rtol=1e-8)


def test_transform_expands_master_displacements_to_mode_shapes(pinned):
    _, model, modes = pinned
    masters = model.probe_rows([0.95, 0.55, 0.35])
    phi = modes.free_shapes[:, :2]
    red = serep(modes.system.free_stiffness, model.mass, phi, masters)
    np.testing.assert_allclose(red.transform @ (masters @ phi), phi, atol=1e-12 * np.abs(phi).max())
    # With m > p the reduced matrices are still the modal ones seen through T.
    np.testing.assert_allclose(red.transform.T @ (model.mass @ red.transform), red.mass)


def test_single_dof_at_sensor_reproduces_first_frequency_and_eq_11(steel_rig):
    rig = dataclasses.replace(steel_rig, tip=TipSpec(mass_kg=0.3))
    for a in (None, 0.11, 0.4567):
        reduced = reduce_at_sensor(rig, a)
        f1 = natural_frequencies_hz(rig, a, 1)[0]
        assert reduced.frequency_hz == pytest.approx(f1, rel=1e-10)
        modes = solve_modes(apply_pin(assemble_beam(rig), a), 1)
        phi_s = modes.deflection_at(rig.sensor.position_m)[0, 0]
        assert reduced.m_kg == pytest.approx(1 / phi_s**2, rel=1e-8)  # Eq. 11 (separate solves)
        assert reduced.k_n_m == pytest.approx(modes.eigenvalues[0] / phi_s**2, rel=1e-8)
        assert reduced.c_ns_m == pytest.approx(rig.damping.stiffness_proportional_s * reduced.k_n_m)


def test_single_dof_with_a_spring_pin(steel_rig):
    rig = dataclasses.replace(steel_rig, pin=PinSpec(stiffness_n_m=2e3))
    reduced = reduce_at_sensor(rig, 0.5)
    assert reduced.frequency_hz == pytest.approx(natural_frequencies_hz(rig, 0.5, 1)[0], rel=1e-10)
    assert reduced.frequency_hz > natural_frequencies_hz(rig, None, 1)[0]
    # k and m themselves (f alone cannot tell where the sensor is): with one mode and one
    # master, SEREP's T = phi / phi(s) gives m = 1 / phi(s)^2 and k = omega^2 / phi(s)^2 for the
    # mass-normalised mode phi; phi(s) read off the full model's mode at the sensor
    modes = solve_modes(apply_pin(assemble_beam(rig), 0.5), 1)
    phi_s = modes.deflection_at(rig.sensor.position_m)[0, 0]
    assert reduced.m_kg == pytest.approx(1.0 / phi_s**2, rel=1e-8)
    assert reduced.k_n_m == pytest.approx(modes.eigenvalues[0] / phi_s**2, rel=1e-8)
    moved = dataclasses.replace(rig, sensor=dataclasses.replace(rig.sensor, position_m=0.33))
    assert reduce_at_sensor(moved, 0.5).m_kg != pytest.approx(reduced.m_kg, rel=1e-3)


def test_sensor_on_the_pin_is_a_clear_error(steel_rig):
    with pytest.raises(ReductionError, match="no deflection at the sensor"):
        reduce_at_sensor(steel_rig, steel_rig.sensor.position_m)


def test_fewer_masters_than_modes_is_an_error(pinned):
    _, model, modes = pinned
    with pytest.raises(ReductionError, match="at least as many masters"):
        serep(model.stiffness, model.mass, modes.free_shapes[:, :2], model.probe_rows(0.5))


def test_modal_form_equals_matrix_form(pinned):
    from reduction import modal_serep

    _, model, modes = pinned
    masters = model.probe_rows([0.81, 0.42])
    a = serep(modes.system.free_stiffness, model.mass, modes.free_shapes[:, :2], masters)
    b = modal_serep(modes.eigenvalues[:2], modes.free_shapes[:, :2], masters)
    np.testing.assert_allclose(a.mass, b.mass, rtol=1e-10)
    np.testing.assert_allclose(a.stiffness, b.stiffness, rtol=1e-7)
    np.testing.assert_allclose(a.transform, b.transform, rtol=1e-10, atol=1e-14)


def test_damping_and_loads_are_projected_by_the_same_transform(pinned):
    _, model, modes = pinned
    masters = model.probe_rows([0.9137, 0.6021])
    stiffness, mass = modes.system.free_stiffness, model.mass
    alpha, beta = 2e-5, 0.3
    red = serep(stiffness, mass, modes.free_shapes[:, :2], masters,
                damping=alpha * stiffness + beta * mass)
    # Rayleigh damping stays Rayleigh with the same coefficients (T^T (a K + b M) T is linear),
    # to the cancellation of T^T K T (cond(K) eps, about 1e-10 here; BLAS threads vary it)
    np.testing.assert_allclose(red.damping, alpha * red.stiffness + beta * red.mass,
                               rtol=1e-8, atol=1e-8 * np.abs(alpha * red.stiffness).max())
    # a single dashpot c0 at DOF i reduces to c0 t_i t_i^T, t_i the i-th row of T
    i, c0 = 57, 3.5
    dashpot = np.zeros((model.dof_count, model.dof_count))
    dashpot[i, i] = c0
    local = serep(stiffness, mass, modes.free_shapes[:, :2], masters, damping=dashpot)
    np.testing.assert_allclose(local.damping, c0 * np.outer(red.transform[i], red.transform[i]),
                               rtol=1e-12)
    # a load does the same virtual work on any master displacement u as r does on T u
    rng = np.random.default_rng(4)
    load, u = rng.standard_normal(model.dof_count), rng.standard_normal(2)
    assert red.force_map(load) @ u == pytest.approx(load @ (red.transform @ u), rel=1e-12)
    np.testing.assert_array_equal(red.force_map(np.eye(model.dof_count)[i]), red.transform[i])
