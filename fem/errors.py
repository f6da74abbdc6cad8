"""Errors of the beam model."""


class RigError(ValueError):
    """A rig description is invalid; the message names the file and the key."""
