"""A straightforward per-cell Python implementation of Busbice's rule.

Written from the rule's text, dict-of-dicts like the original program, one cell at a time:
the yardstick for the batched engine in tests and the peer in ``benchmarks/``. Never used
by the engine itself.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from worminator.models.busbice import MUSCLE_PREFIXES, busbice_readout


class BusbiceReference:
    """One instance of the busbice model over named cells in update order."""

    def __init__(self, cells: Sequence[str], edges: Iterable[tuple[str, str, int]], *,
                 order: str = "file", readout: str = "published", threshold: int = 30) -> None:
        self.cells = list(cells)
        self.position = {c: k for k, c in enumerate(self.cells)}
        self.out: dict[str, dict[str, int]] = {c: {} for c in self.cells}
        for pre, post, w in edges:
            self.out[pre][post] = self.out[pre].get(post, 0) + int(w)
        self.acc = {c: 0 for c in self.cells}
        self.order = order
        self.threshold = threshold
        left, right = busbice_readout(readout)
        self.left = [c for c in left if c in self.acc]
        self.right = [c for c in right if c in self.acc]

    def tick(self, electrode: Iterable[str] = ()) -> tuple[int, int, set[str]]:
        """One tick with the electrode set; returns (L, R, fired cells)."""
        stimulated = set(electrode)
        fired = {c for c in self.cells
                 if not c.startswith(MUSCLE_PREFIXES) and abs(self.acc[c]) > self.threshold}
        new = {}
        for i in self.cells:
            if i in fired:
                total = 0
                for j in fired:
                    if self.order == "synchronous" or self.position[j] > self.position[i]:
                        total += self.out[j].get(i, 0)
                new[i] = total
            else:
                total = self.acc[i]
                for s in stimulated:
                    total += self.out[s].get(i, 0)
                for j in fired:
                    total += self.out[j].get(i, 0)
                new[i] = total
        left = sum(new[c] for c in self.left)
        right = sum(new[c] for c in self.right)
        for c in self.left + self.right:
            new[c] = 0
        self.acc = new
        return left, right, fired
