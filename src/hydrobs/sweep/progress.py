"""The sweep's progress line: done / failed / diverged / running, rate and time left.

On a terminal one line is redrawn in place (at most 4 times a second); otherwise (a log file,
CI) a line is printed every 10 % of the runs or every 30 s, whichever comes first, and at the
end. Time left = runs to go / the rate of this session (runs finished per wall second since
the first task was sent); the runs already stored before a resume count as done but not in
the rate.
"""

from __future__ import annotations

import sys
import time

__all__ = ["Progress", "format_duration"]


def format_duration(s: float | None) -> str:
    if s is None or s != s or s == float("inf"):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"


class Progress:
    """Progress of one sweep invocation (module docstring)."""

    def __init__(self, total: int, stored: int, *, label: str = "sweep", stream=None,
                 enabled: bool = True) -> None:
        self.total, self.stored, self.label = total, stored, label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.done = self.failed = self.diverged = self.running = self.retried = 0
        self._last = 0.0
        self._last_frac = -1

    @property
    def finished(self) -> int:
        return self.stored + self.done

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        rate = self.done / el if self.done and el > 0 else None
        left = self.total - self.finished
        eta = left / rate if rate else None
        parts = [f"{self.label}: {self.finished}/{self.total} done",
                 f"{self.failed} failed", f"{self.diverged} diverged",
                 f"{self.running} running"]
        if self.retried:
            parts.append(f"{self.retried} retried")
        rpm = f"{60.0 * rate:.1f} runs/min" if rate else "- runs/min"
        return (", ".join(parts) + f" | {rpm} | elapsed {format_duration(el)}, left "
                f"{format_duration(eta if left else 0.0)}")

    def update(self, *, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty:
            if force or now - self._last >= 0.25:
                self.stream.write("\r" + self.line().ljust(110)[:160])
                self.stream.flush()
                self._last = now
            return
        frac = int(10 * self.finished / max(self.total, 1))
        if force or frac != self._last_frac or now - self._last >= 30.0:
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self._last, self._last_frac = now, frac

    def close(self) -> None:
        if not self.enabled:
            return
        self.update(force=True)
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
