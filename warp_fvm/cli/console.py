"""The console side of the CLI: exit codes, the error and warning lines, signals, the device
(with Warp's native start-up notices filtered) and the progress display.

Progress: on a terminal, one line (bar, percent, steps, simulated time, steps/s, time left)
redrawn in place once the run has lasted ``delay`` seconds, at most every ``interval``
seconds, and closed with a newline. Elsewhere (CI logs, nohup, a notebook's captured stderr)
a plain line every ``log_interval`` seconds (10 by default):
``progress: 43.1% t = 1.724 of 4 s, step 4,310 of 10,000, 6,204 steps/s, 0:00:01 left``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
import time

from .. import interrupts
from ..errors import SceneError

EXIT_OK, EXIT_INPUT, EXIT_FAILED, EXIT_OUTPUT, EXIT_INTERRUPTED = 0, 2, 3, 4, 130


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


# Printed by Warp's native library (to file descriptor 2, past sys.stderr) when it finds no CUDA
# driver: it concerns a run only when the run asked for a CUDA device.
CUDA_DRIVER_NOTICE = "Could not find or load the NVIDIA CUDA driver"


@contextlib.contextmanager
def native_stderr(lines: list):
    """Capture what native code (Warp's) prints on file descriptor 2 while the block runs into
    ``lines``; no signal cuts the block (the descriptor is always restored)."""
    with interrupts.critical():
        sys.stderr.flush()
        saved = os.dup(2)
        with tempfile.TemporaryFile() as captured:
            os.dup2(captured.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved, 2)
                os.close(saved)
                captured.seek(0)
                lines += captured.read().decode("utf-8", "replace").splitlines()


def init_warp(keep_cuda_notices: bool) -> None:
    """``wp.init()`` with what it prints on file descriptor 2 captured and passed on to stderr,
    less the missing-CUDA-driver notice unless ``keep_cuda_notices``."""
    import warp as wp

    lines: list[str] = []
    with native_stderr(lines):
        wp.init()
    for line in lines:
        if keep_cuda_notices or CUDA_DRIVER_NOTICE not in line:
            print(line, file=sys.stderr)


def select_device(name: str):
    """The Warp device ``name``; SceneError (``--device``) when it is not available, with
    Warp's own lines about it folded into that one line. Warp's missing-driver notice is
    dropped for CPU runs (it does not concern them)."""
    import warp as wp

    from ..runtime import quiet

    quiet()
    lines: list[str] = []
    device = None
    with native_stderr(lines):
        wp.init()
        try:
            device = wp.get_device(name)
        except (RuntimeError, ValueError):
            pass
    if device is None:
        names = ", ".join(d.alias for d in wp.get_devices())
        said = next((ln.split(":", 1)[-1].strip() for ln in lines if ln.strip()), "")
        why = f"; Warp says: {said}" if said else ""
        raise SceneError(f"device not available (available: {names}{why})", "--device", None,
                         name)
    for line in lines:
        if name.startswith("cuda") or CUDA_DRIVER_NOTICE not in line:
            print(line, file=sys.stderr)
    return device


def report(result, source: str, quiet: bool = False, failure: str | None = None) -> int:
    """Print the summary (unless quiet) and the failure, write-error or interruption line; the
    exit code. ``failure``: the failure line's text after ``error: `` (default: from
    ``result.failure``)."""
    if not quiet:
        print(result.summary())
    output_error = getattr(result, "output_error", None)
    if output_error is not None:
        print(f"error: {output_error} (the run stopped at step {result.steps}; the frames "
              f"written before are kept)", file=sys.stderr)
        return EXIT_OUTPUT
    if result.failure is not None:
        failure = failure or f"{source}: simulation failed at {result.failure}"
        print(f"error: {failure}", file=sys.stderr)
        return EXIT_FAILED
    if result.interrupted or interrupts.requested():
        names = "/".join(dict.fromkeys(interrupts.received())) or "SIGINT"
        print(f"interrupted ({names}) at step {result.steps}; every completed frame is saved",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


class Progress:
    """Progress of a run on ``stream`` (default stderr), called as ``(step, total, time)`` at
    each frame (``time`` [s] simulated, optional); see the module docstring. ``tty`` forces the
    terminal (True) or the log-line (False) display; default: ``stream.isatty()``."""

    def __init__(self, stream=None, delay: float = 2.0, interval: float = 0.25, width: int = 24,
                 log_interval: float = 10.0, tty: bool | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.delay, self.interval, self.width = delay, interval, width
        self.log_interval = log_interval
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else tty
        self.start = time.perf_counter()
        self._shown = self._last = 0.0
        self._first_step = None

    def __call__(self, step: int, total: int, sim_time: float | None = None) -> None:
        """Report that ``step`` of ``total`` steps are done, at simulated time ``sim_time``."""
        now = time.perf_counter()
        if self._first_step is None:
            self._first_step, self.start, self._last = step, now, now
            return
        wait = self.delay if self.tty else self.log_interval
        if now - self.start < wait or now - self._last < (self.interval if self.tty
                                                          else self.log_interval):
            return
        self._last = now
        rate = (step - self._first_step) / max(now - self.start, 1e-9)
        left = (total - step) / rate if rate > 0 else float("inf")
        pct = 100 * step / max(total, 1)
        clock = ""
        if sim_time is not None and step > 0:
            clock = f"t = {sim_time:.4g} of {sim_time * total / step:.4g} s"
        if self.tty:
            done = int(self.width * step / max(total, 1))
            eta = time.strftime("%H:%M:%S", time.gmtime(left)) if left < 8.64e4 else "--:--:--"
            self.stream.write(f"\r[{'#' * done}{'.' * (self.width - done)}] {pct:5.1f}% "
                              f"{step:,}/{total:,} steps  {clock + '  ' if clock else ''}"
                              f"{rate:,.0f} steps/s  ETA {eta} ")
            self._shown = now
        else:
            eta = (f"{int(left // 3600)}:{time.strftime('%M:%S', time.gmtime(left))}"
                   if left < 3.6e8 else "?")
            self.stream.write(f"progress: {pct:.1f}% {clock + ', ' if clock else ''}step "
                              f"{step:,} of {total:,}, {rate:,.0f} steps/s, {eta} left\n")
        self.stream.flush()

    def close(self) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = 0.0
