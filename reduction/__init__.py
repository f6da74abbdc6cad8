"""SEREP model reduction of the beam to the sensor's degrees of freedom."""

from reduction.model import ReducedModel

__all__ = ["ReducedModel"]
