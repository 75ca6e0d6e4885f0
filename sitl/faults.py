"""Seeded link faults (loss, duplication, reordering, latency) for one direction of one link."""
from __future__ import annotations

import heapq
import itertools
import random
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Faults:
    """Probabilities per message, and a fixed added latency, for one direction."""

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    latency_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
        if self.latency_s < 0:
            raise ValueError(f"latency_s must be >= 0, got {self.latency_s!r}")


class FaultLine:
    """Decides each item's fate with a seeded RNG, three draws per item, and releases it when due.

    The n-th item always meets the same draws, whatever the timing. A held-back item goes out
    right after the next item that is not lost, or after `hold_s` if none comes.
    """

    def __init__(self, faults: Faults, seed: str, hold_s: float = 0.2) -> None:
        self.faults = faults
        self._rng = random.Random(seed)
        self._hold_s = hold_s
        self._held: tuple[Any, int, float] | None = None
        self._queue: list[tuple[float, int, Any]] = []
        self._order = itertools.count()
        self._clean = faults == Faults()
        self._ready: list[Any] = []

    def push(self, item: Any, now: float) -> str:
        """Offer one item; returns its fate: 'lost', 'held', 'sent' or 'duplicated'."""
        if self._clean:
            self._ready.append(item)
            return "sent"
        f = self.faults
        r_loss, r_dup, r_reorder = self._rng.random(), self._rng.random(), self._rng.random()
        if r_loss < f.loss:
            return "lost"
        copies = 2 if r_dup < f.duplicate else 1
        if self._held is None and r_reorder < f.reorder:
            self._held = (item, copies, now)
            return "held"
        self._schedule(item, copies, now)
        self._release_held(now)
        return "duplicated" if copies == 2 else "sent"

    def due(self, now: float) -> list[Any]:
        """Items whose time has come, in sending order."""
        if self._clean:
            out, self._ready = self._ready, []
            return out
        if self._held is not None and now - self._held[2] >= self._hold_s:
            self._release_held(now)
        out = []
        while self._queue and self._queue[0][0] <= now:
            out.append(heapq.heappop(self._queue)[2])
        return out

    def next_due(self) -> float | None:
        """When `due` next has something to return, if ever."""
        if self._ready:
            return 0.0
        times = [self._queue[0][0]] if self._queue else []
        if self._held is not None:
            times.append(self._held[2] + self._hold_s)
        return min(times) if times else None

    def clear(self) -> None:
        """Forget everything in flight (the far end rebooted); the RNG stream goes on."""
        self._held = None
        self._queue.clear()
        self._ready.clear()

    def _schedule(self, item: Any, copies: int, now: float) -> None:
        for _ in range(copies):
            heapq.heappush(self._queue, (now + self.faults.latency_s, next(self._order), item))

    def _release_held(self, now: float) -> None:
        if self._held is not None:
            item, copies, _ = self._held
            self._held = None
            self._schedule(item, copies, now)
