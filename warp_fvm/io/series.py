"""``series.csv``: one row of diagnostics per output frame, written as it is produced.

Rows go to ``series.csv.partial`` and are flushed at once; ``close()`` renames the file to its
final name, so the final file appears atomically and holds every completed frame.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..core.diagnostics import SERIES_COLUMNS, Frame

HEADER = ",".join(SERIES_COLUMNS)


def probe_columns(prefixes) -> tuple[str, ...]:
    """The series columns of the probes after the first: ``<prefix>_ux``, ``<prefix>_uy``."""
    return tuple(f"{p}_{c}" for p in prefixes for c in ("ux", "uy"))


def format_row(frame: Frame) -> str:
    return ",".join(repr(v) if isinstance(v, float) else str(v) for v in frame.row())


class SeriesWriter:
    """Write ``path`` row by row. ``keep_until_step``: continue an earlier file (resume),
    keeping its rows up to that step; ``extra``: the columns after ``SERIES_COLUMNS`` (further
    probes, ``Frame.probes``)."""

    def __init__(self, path: str | Path, keep_until_step: int | None = None,
                 extra: tuple[str, ...] = ()):
        self.path = Path(path)
        header = ",".join(SERIES_COLUMNS + tuple(extra))
        self.partial = self.path.with_name(self.path.name + ".partial")
        kept = []
        if keep_until_step is not None:
            source = self.partial if self.partial.exists() else self.path
            lines = source.read_text(encoding="utf-8").splitlines()[1:] if source.exists() else []
            kept = [ln for ln in lines if ln and int(ln.split(",", 1)[0]) <= keep_until_step]
        with open(self.partial, "w", encoding="utf-8", newline="\n") as f:
            f.write("\n".join([header] + kept) + "\n")
        self._file = open(self.partial, "a", encoding="utf-8", newline="\n")

    def write(self, frame: Frame) -> None:
        self._file.write(format_row(frame) + "\n")
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()
            os.replace(self.partial, self.path)
