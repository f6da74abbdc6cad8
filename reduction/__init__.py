"""SEREP model reduction of the beam to the sensor's degrees of freedom."""

from reduction.errors import ReductionError
from reduction.model import ReducedModel
from reduction.sensor import reduce_at_sensor
from reduction.serep import SerepReduction, modal_serep, serep

__all__ = [
    "ReducedModel",
    "ReductionError",
    "SerepReduction",
    "modal_serep",
    "reduce_at_sensor",
    "serep",
]
