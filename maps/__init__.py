"""Frequency <-> pin-position maps: fast pin sweeps, monotone lookup, calibration, HDF5 store.

The map type and its lookup (`PositionMap`, `PositionLookup`) and the store need no beam model;
building maps and sweeping the pin do, so those names (and `fem`) load on first use. That keeps
``import maps`` light for the estimator, which may use map types but never `fem`.
"""

from maps.errors import MapError
from maps.lookup import PositionLookup, PositionMap, monotone_prefix
from maps.store import load_map, save_map, write_h5_atomically

_LAZY = {
    "FirstModeSweep": "maps.sweep",
    "sweep_first_mode": "maps.sweep",
    "build_position_map": "maps.build",
    "default_range": "maps.build",
    "rising_branch_end": "maps.build",
}

__all__ = [
    "MapError",
    "PositionLookup",
    "PositionMap",
    "load_map",
    "monotone_prefix",
    "save_map",
    "write_h5_atomically",
    *_LAZY,
]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'maps' has no attribute {name!r}")
