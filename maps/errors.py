"""Errors of the position maps."""


class MapError(ValueError):
    """A map that cannot be built, inverted, read or calibrated as asked; the message says why."""
