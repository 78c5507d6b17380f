"""Scan watchdog: stop the robot when the laser goes quiet (no middleware here).

The brain feeds the watchdog on every scan and checks it from a timer. When no scan has
arrived for ``timeout_s`` (counted from the start, too), :meth:`ScanWatchdog.check` reports
``TRIPPED`` once; the node then publishes zero velocity (and keeps re-publishing it every
``repeat_s`` while tripped, :meth:`ScanWatchdog.due_repeat`) and logs it. The next scan
reports ``RECOVERED`` from :meth:`ScanWatchdog.feed` and motion resumes from the brain.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable


class WatchdogEvent(enum.Enum):
    TRIPPED = "tripped"
    RECOVERED = "recovered"


class ScanWatchdog:
    """Trips after ``timeout_s`` without a scan; ``clock`` returns seconds (monotonic)."""

    def __init__(self, timeout_s: float = 0.5, repeat_s: float = 0.5,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not (timeout_s > 0 and math.isfinite(timeout_s)):
            raise ValueError(f"watchdog timeout must be a positive number of seconds, got {timeout_s!r}")
        if not repeat_s >= 0:
            raise ValueError(f"watchdog repeat period must be >= 0 s, got {repeat_s!r}")
        self.timeout_s = float(timeout_s)
        self.repeat_s = float(repeat_s)
        self.clock = clock
        self.started_at = clock()
        self.last_scan_at: float | None = None
        self.tripped = False
        self.tripped_at: float | None = None
        self.trips = 0
        self._last_stop_at = -math.inf

    def silence_s(self, now: float | None = None) -> float:
        """Seconds since the last scan (or since the start, before the first scan)."""
        now = self.clock() if now is None else now
        ref = self.started_at if self.last_scan_at is None else self.last_scan_at
        return now - ref

    def feed(self, now: float | None = None) -> WatchdogEvent | None:
        """A scan arrived. Returns ``RECOVERED`` if the watchdog was tripped."""
        now = self.clock() if now is None else now
        self.last_scan_at = now
        if self.tripped:
            self.tripped = False
            return WatchdogEvent.RECOVERED
        return None

    def check(self, now: float | None = None) -> WatchdogEvent | None:
        """``TRIPPED`` the first time the silence reaches ``timeout_s``, else None."""
        now = self.clock() if now is None else now
        if not self.tripped and self.silence_s(now) >= self.timeout_s:
            self.tripped = True
            self.tripped_at = now
            self.trips += 1
            self._last_stop_at = now
            return WatchdogEvent.TRIPPED
        return None

    def due_repeat(self, now: float | None = None) -> bool:
        """While tripped: whether another zero-velocity command is due (every ``repeat_s``;
        never when ``repeat_s`` is 0)."""
        if not self.tripped or self.repeat_s == 0:
            return False
        now = self.clock() if now is None else now
        if now - self._last_stop_at >= self.repeat_s:
            self._last_stop_at = now
            return True
        return False


__all__ = ["ScanWatchdog", "WatchdogEvent"]
