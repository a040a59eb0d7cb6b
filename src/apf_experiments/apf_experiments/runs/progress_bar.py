"""A one-line text progress bar on stderr for long batches of flights."""

from __future__ import annotations

import sys
import threading
import time
from typing import TextIO


class ProgressBar:
    """A one-line text bar on stderr (a line per tenth when stderr is not a terminal)."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None, width: int = 30):
        self.total = max(total, 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self.done = 0
        self.t0 = time.monotonic()
        self.tty = self.stream.isatty()
        self._last_tenth = -1
        self._lock = threading.Lock()
        self._draw('')

    def advance(self, n: int = 1, note: str = '') -> None:
        with self._lock:
            self.done = min(self.total, self.done + n)
            self._draw(note)

    def close(self) -> float:
        """End the line; returns the elapsed wall time, s."""
        elapsed = time.monotonic() - self.t0
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()
        return elapsed

    def _draw(self, note: str) -> None:
        filled = int(self.width * self.done / self.total)
        bar = '#' * filled + '-' * (self.width - filled)
        line = (f'{self.label} [{bar}] {self.done}/{self.total} '
                f'{time.monotonic() - self.t0:6.1f} s {note}')
        if self.tty:
            self.stream.write('\r' + line[:150].ljust(150))
        else:
            tenth = 10 * self.done // self.total
            if tenth == self._last_tenth and self.done != self.total:
                return
            self._last_tenth = tenth
            self.stream.write(line + '\n')
        self.stream.flush()
