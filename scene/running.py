"""The long job running in the window now (at most one): set by the operators' long-job mixin when
it starts and cleared when it ends, read by the panels for its progress and by the polls that
refuse a second one. The one owner of this state is ``operators.long_job``."""
from __future__ import annotations

_active: list = []  # [(job, label of the operator running it)] or []


def start(job, label: str) -> None:
    _active[:] = [(job, label)]


def end() -> None:
    _active.clear()


def job():
    """The running job (``operators.long_job.Job``), or None."""
    return _active[0][0] if _active else None


def label() -> str:
    """The label of the operator running the job ("" when none runs)."""
    return _active[0][1] if _active else ""
