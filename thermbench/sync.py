"""Timestamp association: pair each frame of a master stream with its partner in another.

Thermal is the master clock. A thermal frame and a depth frame are paired when each is the
other's nearest neighbour in time and they are at most ``max_dt`` apart (after adding a
constant ``offset_s`` to the other stream). Mutual nearest neighbours make the pairing
one-to-one, as the TUM benchmark's ``associate.py`` is, and let it be decided while
streaming: a frame is settled as soon as both streams have moved on far enough past it,
so only a few frames are ever held in memory whatever the bag's length.

Duplicate stamps are dropped (the later message), stamps that go back in time are dropped
once their neighbourhood has been settled; both are counted, never crashed on.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Generic, TypeVar

A = TypeVar('A')
B = TypeVar('B')

#: A stream that has been silent for this long (in stamp time of the other stream) will
#: not deliver a message older than that any more: bag receive latency is far shorter.
LATENCY_HORIZON_S = 1.0


@dataclass(frozen=True)
class Pair(Generic[A, B]):
    """A settled master frame and its partner (``None`` when it has none)."""

    stamp_s: float
    item: A
    other_stamp_s: float | None
    other: B | None


@dataclass
class SyncStats:
    """What association did: pairs made, frames left without partner, anomalies."""

    paired: int = 0
    master_unmatched: int = 0
    other_unmatched: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    max_abs_dt_s: float = 0.0


@dataclass
class _Slot(Generic[A]):
    stamp_s: float
    item: A
    claimed: bool = False


@dataclass
class StreamAssociator(Generic[A, B]):
    """Streaming one-to-one association of a master stream with another.

    Push frames of both streams as they come out of the bag (any interleaving, each stream
    in roughly increasing stamp order); settled master frames come back from the pushes
    and from ``finish()`` in stamp order.

    Attributes:
        max_dt: Largest stamp difference of a pair (seconds).
        offset_s: Added to the other stream's stamps before comparing (a known clock offset).

    """

    max_dt: float
    offset_s: float = 0.0
    stats: SyncStats = field(default_factory=SyncStats)
    _master: deque[_Slot[A]] = field(default_factory=deque)
    _other: deque[_Slot[B]] = field(default_factory=deque)
    _master_seen: float = float('-inf')
    _other_seen: float = float('-inf')
    _last_settled: float = float('-inf')
    _recent: deque[float] = field(default_factory=deque)  # settled master stamps

    def push_master(self, stamp_s: float, item: A) -> list[Pair[A, B]]:
        """Add a master frame; returns the master frames this settles."""
        if _insert(self._master, stamp_s, item, floor=self._last_settled, stats=self.stats):
            self._master_seen = max(self._master_seen, stamp_s)
        return self._settle(final=False)

    def push_other(self, stamp_s: float, item: B) -> list[Pair[A, B]]:
        """Add a frame of the other stream; returns the master frames this settles."""
        stamp = stamp_s + self.offset_s
        floor = self._last_settled - 2 * self.max_dt
        if _insert(self._other, stamp, item, floor=floor, stats=self.stats):
            self._other_seen = max(self._other_seen, stamp)
        return self._settle(final=False)

    def finish(self) -> list[Pair[A, B]]:
        """Settle everything still pending (end of the bag)."""
        pairs = self._settle(final=True)
        self.stats.other_unmatched += sum(not s.claimed for s in self._other)
        self._other.clear()
        return pairs

    def _settle(self, *, final: bool) -> list[Pair[A, B]]:
        out: list[Pair[A, B]] = []
        while self._master:
            head = self._master[0]
            t = head.stamp_s
            if not final and not self._ready(t):
                break
            self._master.popleft()
            self._last_settled = t
            while self._recent and self._recent[0] < t - 2 * self.max_dt:
                self._recent.popleft()
            partner = self._partner(head)
            if partner is None:
                self.stats.master_unmatched += 1
                out.append(Pair(t, head.item, None, None))
                self._recent.append(t)
            else:
                partner.claimed = True
                self.stats.paired += 1
                self.stats.max_abs_dt_s = max(self.stats.max_abs_dt_s, abs(partner.stamp_s - t))
                out.append(Pair(t, head.item, partner.stamp_s - self.offset_s, partner.item))
            self._recent.append(t)
            self._prune(t)
        return out

    def _ready(self, t: float) -> bool:
        # The partner search needs the other stream up to t + max_dt; confirming that the
        # partner has no closer master needs the master stream up to t + 2 max_dt.
        other_done = (
            self._other_seen >= t + self.max_dt or self._master_seen >= t + LATENCY_HORIZON_S
        )
        master_done = (
            self._master_seen >= t + 2 * self.max_dt or self._other_seen >= t + LATENCY_HORIZON_S
        )
        return other_done and master_done

    def _partner(self, head: _Slot[A]) -> _Slot[B] | None:
        t = head.stamp_s
        best = min(
            (s for s in self._other if abs(s.stamp_s - t) <= self.max_dt),
            key=lambda s: abs(s.stamp_s - t),
            default=None,
        )
        # Mutual: no master frame, settled or pending, is closer to this partner (on a
        # tie the earlier master has claimed it already).
        if best is None or best.claimed:
            return None
        gap = abs(best.stamp_s - t)
        masters = [*self._recent, *(m.stamp_s for m in self._master)]
        if any(abs(m - best.stamp_s) < gap for m in masters):
            return None
        return best

    def _prune(self, t: float) -> None:
        # Other frames older than anything a pending master can still pair with are done.
        horizon = (self._master[0].stamp_s if self._master else t) - self.max_dt
        while self._other and self._other[0].stamp_s < horizon:
            slot = self._other.popleft()
            if not slot.claimed:
                self.stats.other_unmatched += 1


def _insert(
    queue: deque[_Slot[A]], stamp: float, item: A, *, floor: float, stats: SyncStats
) -> bool:
    """Insert in stamp order; False (and counted) for duplicates and settled-past stamps."""
    if stamp <= floor:
        stats.out_of_order += 1
        return False
    if queue and stamp <= queue[-1].stamp_s:
        if any(s.stamp_s == stamp for s in queue):
            stats.duplicates += 1
            return False
        stats.out_of_order += 1
        index = next(i for i, s in enumerate(queue) if s.stamp_s > stamp)
        queue.insert(index, _Slot(stamp, item))
        return True
    queue.append(_Slot(stamp, item))
    return True


def associate(
    master_s: list[float], other_s: list[float], *, max_dt: float, offset_s: float = 0.0
) -> list[int | None]:
    """Index of each master stamp's partner in ``other_s`` (None for none); non-streaming."""
    assoc: StreamAssociator[int, int] = StreamAssociator(max_dt=max_dt, offset_s=offset_s)
    events = sorted(
        [(t, 0, i) for i, t in enumerate(master_s)]
        + [(t + offset_s, 1, i) for i, t in enumerate(other_s)]
    )
    pairs: list[Pair[int, int]] = []
    for _, kind, i in events:
        if kind == 0:
            pairs += assoc.push_master(master_s[i], i)
        else:
            pairs += assoc.push_other(other_s[i], i)
    pairs += assoc.finish()
    result: list[int | None] = [None] * len(master_s)
    for p in pairs:
        result[p.item] = p.other
    return result
