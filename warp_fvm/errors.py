"""Exceptions that the CLI turns into exit codes.

``SceneError`` (exit 2): the input is invalid; nothing was simulated or written.
``SimulationFailure`` (exit 3): the simulation broke down (non-finite state, inverted triangle);
every frame up to the failure has been written.
``OutputError`` (exit 4): an output file could not be written (disk full, read-only file
system, I/O error); the frames written before are kept, no partial file is left.
"""

import json
import re

_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


_NO_VALUE = object()


def format_value(value) -> str:
    """A TOML-like rendering of a scene value for error messages."""
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {format_value(v)}"
                               for k, v in value.items()) + "}"
    return str(value)


class SceneError(ValueError):
    """Invalid scene, mesh or command-line input.

    ``str(err)`` is one line: ``SOURCE: KEY = VALUE: MESSAGE`` (parts that are unknown are left out).
    """

    def __init__(self, message: str, source: str | None = None, key: str | None = None,
                 value=_NO_VALUE):
        self.source = source
        self.key = key
        where = key or ""
        if value is not _NO_VALUE:
            shown = format_value(value)
            if len(shown) > 60:
                shown = shown[:57] + "..."
            where = f"{where} = {shown}" if where else shown
        prefix = ": ".join(p for p in (source, where) if p)
        message = " ".join(message.split())
        text = f"{prefix}: {message}" if prefix else message
        super().__init__(_CONTROL.sub(lambda m: repr(m.group())[1:-1], text))  # always one line


class SimulationFailure(RuntimeError):
    """The state became invalid at an output frame. ``str(err)`` names step, time and element."""

    def __init__(self, message: str, step: int, time: float):
        self.step = step
        self.time = time
        super().__init__(f"step {step}, t = {time:.6g} s: {message}")


class OutputError(RuntimeError):
    """A file of the run could not be written. ``str(err)`` is one line: ``PATH: cannot write:
    REASON`` (``REASON`` as the operating system says it, e.g. "No space left on device")."""

    def __init__(self, path, reason: str, errno: int | None = None):
        self.path, self.reason, self.errno = str(path), " ".join(str(reason).split()), errno
        super().__init__(_CONTROL.sub(lambda m: repr(m.group())[1:-1],
                                      f"{self.path}: cannot write: {self.reason}"))
