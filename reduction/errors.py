"""Errors of the model reduction."""


class ReductionError(ValueError):
    """A reduction that cannot be done as asked (e.g. the sensor sits on a node of the mode)."""
