"""The spring clamp against its closed form, and the damping matrix of the pinned system."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fem import PinSpec, apply_pin, assemble_beam, natural_frequencies_hz
from tests.fem.test_beam_frequencies import _spring_root_cantilever_hz


@pytest.mark.parametrize("ratio", [0.5, 2.0, 20.0])
def test_spring_clamp_matches_the_cantilever_on_a_root_spring(steel_rig, ratio):
    # [clamp] rotational_stiffness = ratio EI / L: f_1 from the 4 x 4 determinant of the
    # Euler-Bernoulli beam with w(0) = 0, EI w''(0) = k w'(0) and a free tip
    beam = steel_rig.beam
    k_rot = ratio * beam.bending_stiffness_n_m2 / beam.length_m
    rig = dataclasses.replace(steel_rig, clamp=dataclasses.replace(
        steel_rig.clamp, rotational_stiffness_n_m_per_rad=k_rot))
    f = natural_frequencies_hz(rig, None, 1)[0]
    assert f == pytest.approx(_spring_root_cantilever_hz(rig, beam.length_m, k_rot), rel=1e-6)


def test_pinned_system_damping_includes_the_pin_spring(steel_rig):
    # C = alpha K of the pinned system: the pin spring's stiffness is damped as well
    rig = dataclasses.replace(steel_rig, pin=PinSpec(stiffness_n_m=5e3),
                              damping=dataclasses.replace(steel_rig.damping,
                                                          stiffness_proportional_s=2e-4))
    model = assemble_beam(rig)
    system = apply_pin(model, 0.43)
    alpha = rig.damping.stiffness_proportional_s
    assert alpha == 2e-4
    g = model.probe_rows(0.43).toarray().ravel()
    want = alpha * (model.stiffness.toarray() + 5e3 * np.outer(g, g))
    np.testing.assert_allclose(system.damping.toarray(), want, rtol=1e-12,
                               atol=1e-12 * np.abs(want).max())
