"""``series.csv``: one row of diagnostics per output frame, written as it is produced.

Rows go to ``series.csv.partial`` and are flushed at once; ``close()`` renames the file to its
final name, so the final file appears atomically and holds every completed frame.
"""

from __future__ import annotations

import os
from pathlib import Path

from .simulation import SERIES_COLUMNS, Frame


class SeriesWriter:
    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self._file = open(self.partial, "w", encoding="utf-8", newline="\n")
        self._file.write(",".join(SERIES_COLUMNS) + "\n")
        self._file.flush()

    def write(self, frame: Frame) -> None:
        self._file.write(",".join(repr(v) if isinstance(v, float) else str(v)
                                  for v in frame.row()) + "\n")
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()
            os.replace(self.partial, self.path)
