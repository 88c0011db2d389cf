"""A small text progress bar for long work (fitting) on stderr."""

from __future__ import annotations

import math
import sys
import time


class ProgressBar:
    """A one-line progress bar on stderr:
    ``[####----] 120/300  objective -1234.5  2.1 s, at most 3 s left``.

    ``quantity`` names the value shown (the objective of a fit); with ``early_stop`` the time
    left is an upper bound (a fit may converge before ``total``), else an estimate.

    On a terminal the line is rewritten at most every 0.1 s; elsewhere (logs, pipes) a line is
    printed at every tenth of ``total``.
    """

    def __init__(
        self,
        total: int,
        label: str,
        stream=None,
        width: int = 24,
        quantity: str = "objective",
        early_stop: bool = True,
    ):
        self.total, self.label, self.width = total, label, width
        self.quantity, self.early_stop = quantity, early_stop
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start = time.monotonic()
        self.last = -math.inf
        self.next_tenth = 1

    def __call__(self, iteration: int, value: float) -> None:
        """Fit callback: report ``iteration`` and the objective ``value``."""
        now = time.monotonic()
        if self.tty:
            if now - self.last < 0.1 and iteration < self.total:
                return
            self.last = now
            self.stream.write("\r" + self._line(iteration, value, now))
            self.stream.flush()
        elif iteration * 10 >= self.next_tenth * self.total:
            self.next_tenth = iteration * 10 // self.total + 1
            self.stream.write(self._line(iteration, value, now) + "\n")

    def _line(self, iteration: int, value: float, now: float) -> str:
        filled = min(self.width, round(self.width * iteration / self.total))
        bar = "#" * filled + "-" * (self.width - filled)
        spent = now - self.start
        left = ""
        if 0 < iteration < self.total:
            bound = "at most " if self.early_stop else "about "
            left = f", {bound}{_duration(spent / iteration * (self.total - iteration))} left"
        return (
            f"{self.label} [{bar}] {iteration:>{len(str(self.total))}}/{self.total}  "
            f"{self.quantity} {value:.4f}  {spent:.1f} s{left}"
        )

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _duration(seconds: float) -> str:
    """``"42 s"``, ``"3 min 5 s"`` or ``"2 h 10 min"``."""
    seconds = round(seconds)
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60} min"
