"""Frequency <-> pin-position maps: fast pin sweeps, monotone lookup, calibration, HDF5 store."""

from maps.build import build_position_map, default_range, rising_branch_end
from maps.errors import MapError
from maps.lookup import PositionLookup, PositionMap, monotone_prefix
from maps.store import load_map, save_map, write_h5_atomically
from maps.sweep import FirstModeSweep, sweep_first_mode

__all__ = [
    "FirstModeSweep",
    "MapError",
    "PositionLookup",
    "PositionMap",
    "build_position_map",
    "default_range",
    "load_map",
    "monotone_prefix",
    "rising_branch_end",
    "save_map",
    "sweep_first_mode",
    "write_h5_atomically",
]
