"""Progress on a terminal: a callback for ``core.fill`` (and any job counting steps) that prints a line
every few seconds, for the command line and for Blender run in background mode."""
from __future__ import annotations

import time
from typing import Callable, TextIO


class ConsoleProgress:
    """A ``progress(done, total)`` callback printing, every ``interval`` seconds, the steps done, the
    time so far and an estimate of the rest (nothing for a job quicker than that), then answering
    what ``report`` answers (None: always go on).

    stream: where the lines go (None: standard output at the time of printing).
    """

    def __init__(self, report: Callable[[int, int], bool] | None = None, label: str = "fill",
                 steps: str = "steps", interval: float = 2.0, clock=time.perf_counter,
                 stream: TextIO | None = None):
        self.report, self.label, self.steps, self.interval, self.clock = report, label, steps, interval, clock
        self.stream = stream
        self.began = self.clock()
        self.last = self.began

    def __call__(self, done: int, total: int) -> bool:
        now = self.clock()
        if now - self.last >= self.interval and 0 < done < total:
            self.last = now
            print(self.line(done, total, now - self.began), file=self.stream, flush=True)
        return True if self.report is None else self.report(done, total)

    def line(self, done: int, total: int, elapsed: float) -> str:
        left = elapsed * (total - done) / done
        return (f"  {self.label}: {done} of {total} {self.steps}, {elapsed:.1f} s elapsed, "
                f"about {left:.0f} s left")
