"""Exceptions of the VDC control core (no ROS dependency)."""


class ModelError(ValueError):
    """A robot description cannot be turned into a VDC model; the message names the joint/link."""


class GainError(ValueError):
    """A gain or bound set has a wrong length or an invalid (non-positive, non-finite) value."""
