"""Per-item progress lines with an ETA on stderr for long stages (sweeps, campaigns)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field


def duration_text(seconds: float) -> str:
    """'42 s', '3 min 05 s' or '1 h 02 min'."""
    seconds = max(0.0, float(seconds))
    if seconds < 60.0:
        return f"{seconds:.0f} s"
    minutes, secs = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes} min {secs:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


@dataclass
class Progress:
    """Counts finished items of ``total`` (``cached`` of them free) and writes one line per item:
    ``label: 3/10 done (2 cached), 41 s elapsed, ETA 1 min 22 s``. The ETA extrapolates the mean time of the
    items computed so far to the items still to compute."""

    label: str
    total: int
    cached: int = 0
    write: Callable[[str], object] = field(default=lambda text: sys.stderr.write(text))  # stderr at write time
    start: float = field(default_factory=time.perf_counter)
    done: int = 0
    computed: int = 0

    def eta_s(self, elapsed: float) -> float | None:
        """Seconds left: ``elapsed`` per computed item times the items still to compute (None: none computed)."""
        remaining = self.total - self.cached - self.computed
        if self.computed == 0:
            return None
        return elapsed / self.computed * max(remaining, 0)

    def step(self, was_cached: bool = False) -> None:
        self.done += 1
        self.computed += 0 if was_cached else 1
        elapsed = time.perf_counter() - self.start
        eta = self.eta_s(elapsed)
        eta_text = "" if eta is None else f", ETA {duration_text(eta)}"
        cached = f" ({self.cached} cached)" if self.cached else ""
        self.write(f"{self.label}: {self.done}/{self.total} done{cached}, {duration_text(elapsed)} elapsed{eta_text}\n")
