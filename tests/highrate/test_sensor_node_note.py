"""The run's note for a sensor that the first mode barely moves at some roller positions."""

from __future__ import annotations

import numpy as np

import highrate
from highrate.runtime.notes import WEAK_SENSOR_AMPLITUDE, sensor_node_note


def test_the_note_names_where_the_first_mode_barely_moves_the_sensor():
    # m = 1 / phi_s^2: an amplitude falling linearly to zero at 300 mm, where the sensor sits
    x = np.linspace(0.08, 0.30, 221)
    phi = (0.30 - x) / 0.22
    with np.errstate(divide="ignore"):
        m = 1.0 / phi**2
    m[phi == 0.0] = np.nan  # the map's mass where the sensor sits on the support
    note = sensor_node_note(x, m)
    weak = x[phi < WEAK_SENSOR_AMPLITUDE]
    assert note is not None
    assert f"{1e3 * weak.min():.0f}-300 mm" in note and "node" in note
    assert sensor_node_note(x, np.full(x.size, 0.4)) is None  # the same amplitude everywhere
    assert sensor_node_note(x, np.full(x.size, np.nan)) is None  # a map without masses
    odd = np.full(x.size, 0.4)
    odd[:3] = (-1.0, 0.0, np.inf)  # masses that say nothing of the amplitude are left out
    assert sensor_node_note(x, odd) is None


def test_the_shipped_rig_gets_no_note_and_a_sensor_over_the_travel_does(tmp_path):
    ds8 = highrate.load_rig("dropbear-ds8").position_map()
    assert sensor_node_note(ds8.pin_position_m, ds8.m_kg) is None
    # a 600 mm steel beam whose roller travels 80-300 mm, the sensor at 300 mm: at the
    # travel's end the sensor sits over the roller, a node of every mode
    rig = tmp_path / "rig.toml"
    rig.write_text('name = "sensor-over-the-travel"\n[beam]\nlength_m = 0.6\nwidth_m = 0.04\n'
                   'thickness_m = 0.008\nyoungs_modulus_pa = 200e9\ndensity_kg_m3 = 7850\n'
                   '[pin]\nstiffness_n_m = "rigid"\nrange_m = [0.08, 0.30]\n'
                   '[sensor]\nposition_m = 0.30\n[mesh]\nelements = 60\n')
    over = highrate.load_rig(rig).position_map()
    note = sensor_node_note(over.pin_position_m, over.m_kg)
    assert note is not None and note.endswith("towards the tip, avoids this")
    assert "-300 mm" in note
