"""``series.csv``: one row of diagnostics per output frame, written as it is produced.

Rows go to ``series.csv.partial`` and are flushed at once (one ``write`` each); ``close()``
renames the file to its final name, so the final file appears atomically and holds every
completed frame. ``sync()`` also flushes it to the disk (before a checkpoint). A resumed run
keeps the whole rows up to its checkpoint's step (a row cut by a kill or a full disk is
dropped) and rewrites the file beside before renaming it, so a second kill loses nothing.
After a write error the file is cut back to its last whole row and renamed as well.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..core.diagnostics import SERIES_COLUMNS, Frame
from .safefile import atomic_write, output_errors, read_regular

MAX_SERIES_BYTES = 16 * 2**30  # a series read back by resume (10^8 rows)

HEADER = ",".join(SERIES_COLUMNS)
_write = os.write  # (a name of this module, so that a test can make it fail)


def probe_columns(prefixes) -> tuple[str, ...]:
    """The series columns of the probes after the first: ``<prefix>_ux``, ``<prefix>_uy``."""
    return tuple(f"{p}_{c}" for p in prefixes for c in ("ux", "uy"))


def format_row(frame: Frame) -> str:
    return ",".join(repr(v) if isinstance(v, float) else str(v) for v in frame.row())


def _kept_rows(source: Path, columns: int, keep_until_step: int) -> list[str]:
    """The whole rows of ``source`` (a newline at the end, ``columns`` fields, an integer step)
    with step ≤ ``keep_until_step``, in order, stopping at the first that is not."""
    if not source.exists() and not source.is_symlink():
        return []
    text = read_regular(source, MAX_SERIES_BYTES, what="series").decode("utf-8", "replace")
    lines = text.split("\n")[1:-1]  # the header; the last piece has no newline: cut or empty
    kept = []
    for line in lines:
        fields = line.split(",")
        try:
            step = int(fields[0])
        except ValueError:
            break
        if len(fields) != columns or step > keep_until_step:
            break
        kept.append(line)
    return kept


class SeriesWriter:
    """Write ``path`` row by row. ``keep_until_step``: continue an earlier file (resume),
    keeping its rows up to that step; ``extra``: the columns after ``SERIES_COLUMNS`` (further
    probes, ``Frame.probes``)."""

    def __init__(self, path: str | Path, keep_until_step: int | None = None,
                 extra: tuple[str, ...] = ()):
        self.path = Path(path)
        columns = SERIES_COLUMNS + tuple(extra)
        header = ",".join(columns)
        self.partial = self.path.with_name(self.path.name + ".partial")
        kept = []
        if keep_until_step is not None:
            source = self.partial if self.partial.exists() else self.path
            kept = _kept_rows(source, len(columns), keep_until_step)
            last = int(kept[-1].split(",", 1)[0]) if kept else None
            if last != keep_until_step:
                from ..errors import SceneError

                held = "no rows" if last is None else f"rows up to step {last}"
                raise SceneError(f"the series holds {held}, not up to the checkpoint's step "
                                 f"{keep_until_step}: it cannot be continued whole", str(source))
        text = ("\n".join([header] + kept) + "\n").encode("utf-8")
        atomic_write(self.partial, lambda f: f.write(text))  # (via .series.csv.partial.partial)
        with output_errors(self.partial):
            self._fd = os.open(self.partial, os.O_WRONLY | os.O_APPEND)
        self._good = len(text)  # bytes of whole rows
        self._failed = False

    def write(self, frame: Frame) -> None:
        data = (format_row(frame) + "\n").encode("utf-8")
        with output_errors(self.partial):
            try:
                written = _write(self._fd, data)
                if written != len(data):  # a short write: the disk is full
                    raise OSError(28, os.strerror(28), str(self.partial))
            except OSError:
                self._failed = True
                raise
        self._good += len(data)

    def sync(self) -> None:
        """Flush the rows written so far to the disk."""
        with output_errors(self.partial):
            os.fsync(self._fd)

    def close(self) -> None:
        """Rename the file into place (cut back to its last whole row after a write error)."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            if self._failed:
                with output_errors(self.partial):
                    os.ftruncate(fd, self._good)
        finally:
            os.close(fd)
        with output_errors(self.path):
            os.replace(self.partial, self.path)
