"""``bench NAME``: speed and scaling benchmarks (figures printed, medians of several runs)."""
from __future__ import annotations

import importlib
import pkgutil

from .. import benchmarks


def _available() -> list[str]:
    """Benchmark modules: those with a ``run`` (others, like the kNN reference, are their helpers)."""
    names = (m.name for m in pkgutil.iter_modules(benchmarks.__path__) if not m.name.startswith("_"))
    return sorted(n for n in names if hasattr(importlib.import_module(f".{n}", benchmarks.__name__), "run"))


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("bench", help="speed benchmarks: " + ", ".join(_available()))
    names = parser.add_subparsers(dest="benchmark", required=True)
    for name in _available():
        module = importlib.import_module(f".{name}", benchmarks.__name__)
        sub = names.add_parser(name, help=(module.__doc__ or "").strip().splitlines()[0] if module.__doc__ else None)
        module.add_arguments(sub)
        sub.set_defaults(run=module.run)
