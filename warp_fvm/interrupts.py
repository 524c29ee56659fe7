"""SIGINT and SIGTERM: when they stop a command, and the sections they never cut.

The CLI calls ``install()`` first thing (``warp_fvm.cli.main``), so that a signal at any moment
ends the command with exit 130 and a message. Then, by phase:

* start-up (reading the input, building the model, opening the output files): a signal stops
  at once (``KeyboardInterrupt``), except inside a ``critical()`` section (writing a file),
  where it waits for the end of the section;
* the run loop (``running()``): the first signal asks the run to stop after the frame in
  progress (``requested()``, polled between frames); a second stops it at once, but never
  inside a ``critical()`` section (recording a frame, a checkpoint): it waits for the end of
  the section, so a frame is recorded in every output or in none;
* stopping and closing (``closing()``, and from the moment a signal stopped the command):
  signals are only counted, so the outputs are always closed and renamed into place.

Without ``install()`` (a library user, a notebook) the sections change nothing: Python's own
SIGINT handler raises ``KeyboardInterrupt`` wherever the program is.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
from contextlib import contextmanager

EARLY, STARTUP, RUNNING, CLOSING = "early", "startup", "running", "closing"
SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _State:
    def __init__(self, phase: str = STARTUP):
        self.phase = phase
        self.depth = 0  # critical sections entered
        self.pending = False  # a stop-now signal came inside a critical section
        self.received: list[str] = []


_state = _State()


def _handle(signum, _frame) -> None:
    s = _state
    s.received.append(signal.Signals(signum).name)
    if s.phase in (EARLY, CLOSING) or (s.phase == RUNNING and len(s.received) == 1):
        return  # closing: only counted; running: the loop stops after this frame
    if s.depth:
        s.pending = True
        return
    s.phase = CLOSING  # stopping now: the clean-up is not cut by further signals
    raise KeyboardInterrupt


_early: dict = {}  # the handlers ``early()`` replaced


def early() -> None:
    """Count SIGINT and SIGTERM from now on, before ``installed()`` (which then stops at once if
    one came): the command line calls this before it imports anything else."""
    global _state
    if threading.current_thread() is not threading.main_thread() or _early:
        return
    _state = _State(EARLY)
    for sig in SIGNALS:
        _early[sig] = signal.signal(sig, _handle)


@contextmanager
def installed():
    """Handle SIGINT and SIGTERM as described above while the block runs (in the main thread;
    elsewhere nothing changes); the previous handlers are restored afterwards. Signals
    counted since ``early()`` stay counted: ``requested()`` tells the command to stop."""
    global _state
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came = _state.received if _state.phase == EARLY else []
    _state = _State()
    _state.received = list(came)  # (the command checks ``requested()`` first)
    previous = {}
    try:
        for sig in SIGNALS:
            old = signal.signal(sig, _handle)
            previous[sig] = _early.pop(sig) if sig in _early else old
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def requested() -> bool:
    """True once a signal came (the run loop then stops after the frame in progress)."""
    return bool(_state.received)


def received() -> list[str]:
    """The names of the signals received so far (``SIGINT``, ``SIGTERM``)."""
    return list(_state.received)


class critical:
    """A section that a stop-now signal never cuts: the signal is held until its end (then
    ``KeyboardInterrupt`` is raised there, unless the section ended by another exception)."""

    __slots__ = ()

    def __enter__(self):
        _state.depth += 1
        return self

    def __exit__(self, exc_type, exc, tb):
        s = _state
        s.depth -= 1
        if s.depth == 0 and s.pending:
            s.pending = False
            if exc_type is None and s.phase != CLOSING:
                s.phase = CLOSING
                raise KeyboardInterrupt
        return False


@contextmanager
def running():
    """The run loop: from here the first signal asks to stop after the frame in progress."""
    if _state.phase != CLOSING:
        _state.phase = RUNNING
    yield


def closing() -> None:
    """From here on signals are only counted (stopping, closing the outputs, the summary)."""
    _state.phase = CLOSING


def exit_process(code: int) -> None:
    """End the process with ``code`` after a signal, the outputs being closed: standard streams
    and log handlers flushed, then ``os._exit``. Not ``sys.exit``: once a ``KeyboardInterrupt``
    has passed through code that C ran with ``PyRun_*`` (an extension's start-up code, say),
    CPython under ``python -m`` ends the process by SIGINT whatever exit code is given
    (``_Py_UnhandledKeyboardInterrupt``, bpo-1054041), so a parent would see −2, not 130."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # closed, or a broken pipe
            pass
    os._exit(code)
