"""Scan-to-command latency statistics (no middleware here).

The brain node stamps each scan on receipt (``time.perf_counter_ns``) and records the
interval when the command derived from it has been handed to the middleware. Samples go
into a preallocated ring buffer (the newest ``capacity``), so recording costs no allocation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LatencySummary:
    """Latency percentiles in microseconds over ``count`` samples."""

    count: int
    p50_us: float
    p90_us: float
    p99_us: float
    max_us: float
    mean_us: float

    def format(self, what: str = "scan-to-command latency") -> str:
        if self.count == 0:
            return f"{what}: no samples"
        return (f"{what} over {self.count} scans: p50 {self.p50_us:.0f} us, p90 {self.p90_us:.0f} us, "
                f"p99 {self.p99_us:.0f} us, max {self.max_us:.0f} us")

    def to_dict(self) -> dict:
        return {"count": self.count, "p50_us": self.p50_us, "p90_us": self.p90_us,
                "p99_us": self.p99_us, "max_us": self.max_us, "mean_us": self.mean_us}


class LatencyStats:
    """Ring buffer of latency samples in nanoseconds."""

    def __init__(self, capacity: int = 100_000) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self._ns = np.zeros(int(capacity), np.int64)
        self._n = 0  # samples ever recorded

    @property
    def capacity(self) -> int:
        return int(self._ns.shape[0])

    def __len__(self) -> int:
        return min(self._n, self.capacity)

    @property
    def total(self) -> int:
        """Samples ever recorded (including those the ring has overwritten)."""
        return self._n

    def record_ns(self, latency_ns: int) -> None:
        self._ns[self._n % self.capacity] = latency_ns
        self._n += 1

    def samples_ns(self) -> np.ndarray:
        """The retained samples, oldest first."""
        n, c = self._n, self.capacity
        if n <= c:
            return self._ns[:n].copy()
        k = n % c
        return np.concatenate([self._ns[k:], self._ns[:k]])

    def summary(self) -> LatencySummary:
        s = self.samples_ns()
        if s.size == 0:
            return LatencySummary(0, float("nan"), float("nan"), float("nan"), float("nan"), float("nan"))
        p50, p90, p99 = np.percentile(s, [50, 90, 99]) / 1e3
        return LatencySummary(int(s.size), float(p50), float(p90), float(p99), float(s.max()) / 1e3,
                              float(s.mean()) / 1e3)


__all__ = ["LatencyStats", "LatencySummary"]
