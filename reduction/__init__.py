"""SEREP model reduction of the beam to the sensor's degrees of freedom.

`ReducedModel`, `serep` and `modal_serep` need only numpy; `reduce_at_sensor` builds the beam
model, so it (and with it `fem`) is imported on first use. That keeps ``import reduction`` light
for the estimator, which may use the model type but never `fem`.
"""

from reduction.errors import ReductionError
from reduction.model import ReducedModel
from reduction.serep import SerepReduction, modal_serep, serep

__all__ = [
    "ReducedModel",
    "ReductionError",
    "SerepReduction",
    "modal_serep",
    "reduce_at_sensor",
    "serep",
]


def __getattr__(name: str):
    if name == "reduce_at_sensor":
        from reduction.sensor import reduce_at_sensor

        return reduce_at_sensor
    raise AttributeError(f"module 'reduction' has no attribute {name!r}")
