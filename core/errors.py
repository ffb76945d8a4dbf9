"""Exceptions raised by core. Messages are one line and name the file and the problem."""


class C3DError(Exception):
    """A C3D file could not be read or written (malformed, missing, unsupported)."""


class MarkerSetError(ValueError):
    """Takes or priors whose marker sets do not fit together."""
