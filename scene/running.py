"""The long job running in the window now (at most one): set by the operators' long-job mixin when
it starts and cleared when it ends, read by the panels for its progress and by the polls that
refuse a second one. The one owner of this state is ``operators.long_job``."""
from __future__ import annotations

_active: list = []  # [(job, label of the operator running it, what its steps are)] or []


def start(job, label: str, steps: str = "steps") -> None:
    _active[:] = [(job, label, steps)]


def end() -> None:
    _active.clear()


def job():
    """The running job (``operators.long_job.Job``), or None."""
    return _active[0][0] if _active else None


def label() -> str:
    """The label of the operator running the job ("" when none runs)."""
    return _active[0][1] if _active else ""


def steps() -> str:
    """What the running job's progress counts ("gap events", "files")."""
    return _active[0][2] if _active else "steps"
