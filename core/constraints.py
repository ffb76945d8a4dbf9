"""Option constraints declared beside the options, checked once before any work.

In the manner of scikit-learn's ``_parameter_constraints``: an options class lists, per field, the
constraints a value may satisfy (any one of them will do)::

    @dataclass(frozen=True)
    class SplineOptions:
        _parameter_constraints: ClassVar[dict] = {
            "window": [Interval(Integral, 1, None, closed="left")],
            "damping": [Interval(Real, 0, None, closed="neither"), None],
        }
        window: int = 3
        damping: float | None = 0.15

``validate`` raises one ``ValueError`` naming the option, the value and what is allowed. The command
line builds its choices (``choices``) and parses its text values (``from_text``) from the same lists.
A constraint is an ``Interval``, ``StrOptions``, ``Labels``, ``bool`` (True or False) or ``None``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from numbers import Integral
from typing import Any

import numpy as np

__all__ = ["Interval", "Labels", "StrOptions", "choices", "constraints_of", "describe", "from_text",
           "validate"]


@dataclass(frozen=True)
class Interval:
    """Numbers of ``type`` (``Integral`` or ``Real``) between ``left`` and ``right`` (None: unbounded);
    ``closed`` is "left", "right", "both" or "neither". An unbounded side never includes infinity;
    NaN and booleans are never in an interval."""

    type: type
    left: float | None
    right: float | None
    closed: str = "both"

    def __contains__(self, value: Any) -> bool:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, self.type):
            return False
        if math.isnan(value) or math.isinf(value):
            return False
        left_ok = self.left is None or (value >= self.left if self.closed in ("left", "both") else value > self.left)
        right_ok = self.right is None or (value <= self.right if self.closed in ("right", "both") else value < self.right)
        return left_ok and right_ok

    def __str__(self) -> str:
        kind = "an int" if self.type is Integral else "a float"
        opening = "[" if self.closed in ("left", "both") and self.left is not None else "("
        closing = "]" if self.closed in ("right", "both") and self.right is not None else ")"
        left = "-inf" if self.left is None else f"{self.left:g}"
        right = "inf" if self.right is None else f"{self.right:g}"
        return f"{kind} in the range {opening}{left}, {right}{closing}"

    def parse(self, text: str):
        return int(text) if self.type is Integral else float(text)


@dataclass(frozen=True)
class StrOptions:
    """One of the strings ``options``."""

    options: frozenset

    def __init__(self, options):
        object.__setattr__(self, "options", frozenset(options))

    def __contains__(self, value: Any) -> bool:
        return isinstance(value, str) and value in self.options

    def __str__(self) -> str:
        return "one of " + ", ".join(map(repr, sorted(self.options)))

    def parse(self, text: str) -> str:
        return text


@dataclass(frozen=True)
class Labels:
    """A sequence (tuple or list) of strings, e.g. marker labels or method names, not one string."""

    def __contains__(self, value: Any) -> bool:
        return isinstance(value, (tuple, list)) and all(isinstance(v, str) for v in value)

    def __str__(self) -> str:
        return "a sequence of names"

    def parse(self, text: str) -> tuple[str, ...]:
        return tuple(t.strip() for t in text.split(",") if t.strip())


def _satisfies(value: Any, constraint) -> bool:
    if constraint is None:
        return value is None
    if constraint is bool:
        return isinstance(value, (bool, np.bool_))
    return value in constraint


def _constraint_text(constraint) -> str:
    if constraint is None:
        return "None"
    if constraint is bool:
        return "True or False"
    return str(constraint)


def describe(constraints: list, with_none: bool = True) -> str:
    """What ``constraints`` allow, in words ("an int in the range [1, inf) or None")."""
    texts = [_constraint_text(c) for c in constraints if with_none or c is not None]
    return texts[0] if len(texts) == 1 else ", ".join(texts[:-1]) + " or " + texts[-1]


def constraints_of(options_class: type) -> dict[str, list]:
    """The class's ``_parameter_constraints`` (an empty dict when it declares none)."""
    return dict(getattr(options_class, "_parameter_constraints", {}))


def validate(options_class: type, values: dict, owner: str, names: dict[str, str] | None = None) -> None:
    """Check ``values`` (option name -> value) against the class's constraints; the first value that
    satisfies none raises ValueError "<owner> 'name' must be ...; got value" (``owner`` e.g. "fill
    method 'spline' option"). ``names`` maps option names to how the message calls them instead
    (command-line flags)."""
    declared = constraints_of(options_class)
    for name, value in values.items():
        allowed = declared.get(name)
        if allowed is None or any(_satisfies(value, c) for c in allowed):
            continue
        shown = (names or {}).get(name)
        what = shown if shown else f"{owner} {name!r}"
        raise ValueError(f"{what} must be {describe(allowed, with_none=not shown)}; got {value!r}")


def from_text(options_class: type, name: str, text: str, owner: str, shown: str | None = None) -> Any:
    """The value of option ``name`` written as ``text`` on a command line: the first of its constraints
    that parses it and holds ("none" for None, "true" / "false" for booleans, comma-separated names);
    ValueError as ``validate`` when none does (naming the option ``shown``, e.g. its flag, if given)."""
    allowed = constraints_of(options_class).get(name, [])
    shown_value = repr(text)
    # "none" is None, not a name: None and booleans are tried first.
    for constraint in sorted(allowed, key=lambda c: 0 if c is None else 1 if c is bool else 2):
        try:
            if constraint is None:
                value = None if text.strip().lower() == "none" else ...
            elif constraint is bool:
                value = {"true": True, "false": False}.get(text.strip().lower(), ...)
            else:
                value = constraint.parse(text)
        except ValueError:
            continue
        if value is not ... and _satisfies(value, constraint):
            return value
        if value is not ... and not isinstance(value, str):
            shown_value = repr(value)  # it read as a number, out of range
    what = shown if shown else f"{owner} {name!r}"
    raise ValueError(f"{what} must be {describe(allowed, with_none=not shown)}; got {shown_value}")


def choices(options_class: type, name: str) -> tuple[str, ...]:
    """The strings option ``name`` may be (its ``StrOptions``), sorted."""
    return tuple(sorted(s for c in constraints_of(options_class).get(name, []) if isinstance(c, StrOptions)
                        for s in c.options))


def undeclared(options_class: type) -> list[str]:
    """Init fields of the options class without a declared constraint (a test keeps this empty)."""
    declared = constraints_of(options_class)
    return [f.name for f in fields(options_class) if f.init and f.name != "passed" and f.name not in declared]
