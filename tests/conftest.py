"""Shared test fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data" / "dropbear-ds8"

STEEL_BEAM_TOML = """
name = "test-beam"
[beam]
length_m = 1.0
width_m = 0.05
thickness_m = 0.005
youngs_modulus_pa = 200e9
density_kg_m3 = 7850
[sensor]
position_m = 0.3
[mesh]
elements = 100
"""


@pytest.fixture
def steel_rig():
    """A 1 m steel strip, 50 x 5 mm, no tip mass, sensor at 0.3 m, 100 elements."""
    from fem import rig_from_toml

    return rig_from_toml(STEEL_BEAM_TOML, source="test-beam.toml")
