"""A one-line progress display on a terminal: percent, steps, steps/s and time left.

Shown only when stderr is a terminal and the run has lasted ``delay`` seconds, refreshed at most
every ``interval`` seconds, and closed with a newline; otherwise it prints nothing.
"""

import sys
import time


class Progress:
    def __init__(self, stream=None, delay: float = 2.0, interval: float = 0.25, width: int = 24):
        self.stream = stream if stream is not None else sys.stderr
        self.delay, self.interval, self.width = delay, interval, width
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start = time.perf_counter()
        self._shown = self._last = 0.0
        self._first_step = None

    def __call__(self, step: int, total: int) -> None:
        """Report that ``step`` of ``total`` steps are done."""
        now = time.perf_counter()
        if self._first_step is None:
            self._first_step, self.start = step, now
            return
        if not self.enabled or now - self.start < self.delay or now - self._last < self.interval:
            return
        self._last = now
        rate = (step - self._first_step) / max(now - self.start, 1e-9)
        left = (total - step) / rate if rate > 0 else float("inf")
        done = int(self.width * step / max(total, 1))
        eta = time.strftime("%H:%M:%S", time.gmtime(left)) if left < 8.64e4 else "--:--:--"
        self.stream.write(f"\r[{'#' * done}{'.' * (self.width - done)}] {100 * step / total:5.1f}% "
                          f"{step:,}/{total:,} steps  {rate:,.0f} steps/s  ETA {eta} ")
        self.stream.flush()
        self._shown = now

    def close(self) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = 0.0
