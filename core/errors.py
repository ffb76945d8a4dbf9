"""Exceptions raised by core. Messages are one line and name the file and the problem."""


class C3DError(Exception):
    """A C3D file could not be read or written (malformed, missing, unsupported)."""


class MarkerSetError(ValueError):
    """Takes or priors whose marker sets do not fit together."""


def first_line(error: BaseException) -> str:
    """The first line of ``error``'s message, or its type name when the message is empty."""
    return (str(error).strip().splitlines() or [type(error).__name__])[0]
