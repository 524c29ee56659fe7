"""The console side of the CLI: exit codes, the error and warning lines, signals, the device,
and a one-line progress display.

The progress line (percent, steps, steps/s and time left) is shown only when stderr is a
terminal and the run has lasted ``delay`` seconds, refreshed at most every ``interval`` seconds,
and closed with a newline; otherwise it prints nothing.
"""

from __future__ import annotations

import logging
import signal
import sys
import time

from ..errors import SceneError

EXIT_OK, EXIT_INPUT, EXIT_FAILED, EXIT_INTERRUPTED = 0, 2, 3, 130


class StderrHandler(logging.Handler):
    """``warning: message`` lines on the current sys.stderr."""

    def emit(self, record):
        print(f"{record.levelname.lower()}: {record.getMessage()}", file=sys.stderr)


def install_log_handler(quiet: bool = False) -> None:
    """Route the ``warp_fvm`` logger's messages to stderr as ``level: message`` lines: info
    and up, or warnings and up when ``quiet``."""
    logger = logging.getLogger("warp_fvm")
    logger.setLevel(logging.WARNING if quiet else logging.INFO)
    if not any(isinstance(h, StderrHandler) for h in logger.handlers):
        logger.addHandler(StderrHandler(logging.INFO))
        logger.propagate = False


def select_device(name: str):
    """The Warp device ``name``; SceneError (``--device``) when it is not available."""
    import warp as wp

    from ..runtime import quiet

    quiet()
    wp.init()
    try:
        return wp.get_device(name)
    except (RuntimeError, ValueError):
        names = ", ".join(d.alias for d in wp.get_devices())
        raise SceneError(f"device not available (available: {names})", "--device", None,
                         name) from None


class StopFlag:
    """SIGINT/SIGTERM ask the run to stop after the frame in progress; a second one stops now."""

    def __init__(self):
        self.signal = None

    def __call__(self) -> bool:
        return self.signal is not None

    def handle(self, signum, _frame):
        if self.signal is not None:
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum).name

    def __enter__(self):
        self._previous = {s: signal.signal(s, self.handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc):
        for s, handler in self._previous.items():
            signal.signal(s, handler)


def report(result, source: str, quiet: bool = False, failure: str | None = None) -> int:
    """Print the summary (unless quiet) and the failure or interruption line; the exit code.
    ``failure``: the failure line's text after ``error: `` (default: from ``result.failure``)."""
    if not quiet:
        print(result.summary())
    if result.failure is not None:
        failure = failure or f"{source}: simulation failed at {result.failure}"
        print(f"error: {failure}", file=sys.stderr)
        return EXIT_FAILED
    if result.interrupted:
        print(f"interrupted at step {result.steps}; every completed frame is saved",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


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
