"""Benchmarks behind ``python -m core bench NAME``: each module has ``add_arguments(parser)`` and
``run(args)``, prints its figures (medians of several runs) and returns an exit status."""

import statistics
import time


def median_time(function, runs: int) -> tuple[float, list[float]]:
    """The median wall seconds of ``function()`` over ``runs`` calls, and every call's seconds."""
    times = []
    for _ in range(runs):
        began = time.perf_counter()
        function()
        times.append(time.perf_counter() - began)
    return statistics.median(times), times
