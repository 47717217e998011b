"""Exceptions raised while a node starts or handles input."""


class StartupError(RuntimeError):
    """A node cannot start (hardware missing, bad configuration); the process exits non-zero."""


class ParameterError(StartupError):
    """A parameter has a wrong type, length or value; the message names the parameter."""

    def __init__(self, name: str, reason: str) -> None:
        super().__init__(f"parameter '{name}': {reason}")
        self.name = name
        self.reason = reason


class MessageError(ValueError):
    """An incoming message is malformed (wrong length, unknown names, non-finite values)."""
