"""Stereo pairing by stamp and the keep-latest hand-off between the ROS thread and the worker.

Left and right images arrive on separate topics, so a pair is formed here from the two
streams by stamp, within a tolerance; camera intrinsics change rarely, so the latest one of
each side is kept rather than matched per frame. The worker that runs the network is slower
than the camera on small machines: it takes frames from a small mailbox that holds the newest
pairs, oldest first, so one slow frame delays the next instead of losing it, latency stays
bounded, and every pair pushed out unprocessed is counted as dropped.
Nothing here imports ROS, so it is tested and reused without a ROS install.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class StereoPair(Generic[T]):
    """A left and a right item whose stamps agree within the pairing tolerance."""

    stamp_ns: int  # the left stamp: every output carries it
    left: T
    right: T
    right_stamp_ns: int


class StereoPairer(Generic[T]):
    """Pair two streams by stamp.

    Each side keeps up to ``max_pending`` unpaired items. An item pairs with the waiting
    item of the other side whose stamp is nearest, if within ``tolerance_ns``. Streams are
    in stamp order on each topic, so once a pair forms at stamp ``s`` nothing older than
    ``s`` can pair any more: those items are discarded and counted in ``unpaired``.
    """

    def __init__(self, tolerance_ns: int, max_pending: int = 8) -> None:
        if tolerance_ns < 0:
            raise ValueError(f"pairing tolerance must be >= 0 ns, got {tolerance_ns}")
        if max_pending < 1:
            raise ValueError(f"max_pending must be >= 1, got {max_pending}")
        self.tolerance_ns = tolerance_ns
        self.max_pending = max_pending
        self._pending: dict[str, deque[tuple[int, T]]] = {"left": deque(), "right": deque()}
        self.paired = 0
        self.unpaired = 0

    def add_left(self, stamp_ns: int, item: T) -> StereoPair[T] | None:
        """Offer a left item; return the pair it completes, if any."""
        return self._add("left", "right", stamp_ns, item)

    def add_right(self, stamp_ns: int, item: T) -> StereoPair[T] | None:
        """Offer a right item; return the pair it completes, if any."""
        return self._add("right", "left", stamp_ns, item)

    def pending(self) -> int:
        """Return how many items wait for a partner."""
        return sum(len(queue) for queue in self._pending.values())

    def reset(self) -> None:
        """Forget every waiting item (after a stamp jump), counting them as unpaired."""
        self.unpaired += self.pending()
        for queue in self._pending.values():
            queue.clear()

    def _add(self, side: str, other: str, stamp_ns: int, item: T) -> StereoPair[T] | None:
        candidates = self._pending[other]
        best = None
        for position, (other_stamp, _) in enumerate(candidates):
            gap = abs(other_stamp - stamp_ns)
            if gap <= self.tolerance_ns and (best is None or gap < best[0]):
                best = (gap, position)
        if best is None:
            queue = self._pending[side]
            queue.append((stamp_ns, item))
            if len(queue) > self.max_pending:
                queue.popleft()
                self.unpaired += 1
            return None
        other_stamp, other_item = candidates[best[1]]
        del candidates[best[1]]
        left_stamp = stamp_ns if side == "left" else other_stamp
        self._discard_older_than(min(stamp_ns, other_stamp))
        self.paired += 1
        if side == "left":
            return StereoPair(left_stamp, item, other_item, other_stamp)
        return StereoPair(left_stamp, other_item, item, stamp_ns)

    def _discard_older_than(self, stamp_ns: int) -> None:
        for queue in self._pending.values():
            kept = [(s, i) for s, i in queue if s >= stamp_ns]
            self.unpaired += len(queue) - len(kept)
            queue.clear()
            queue.extend(kept)


class LatestMailbox(Generic[T]):
    """A thread-safe mailbox of the newest ``capacity`` items; ``get`` takes the oldest of them.

    ``put`` into a full mailbox pushes the oldest item out, counted in ``dropped``. With a
    capacity of 1 it keeps only the newest item: the least latency, and a loss whenever one
    item comes while the last is still being worked on.
    """

    def __init__(self, capacity: int = 1) -> None:
        if not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"mailbox capacity must be a positive integer, got {capacity!r}")
        self._condition = threading.Condition()
        self._items: deque[T] = deque()
        self._capacity = capacity
        self._closed = False
        self.dropped = 0

    def put(self, item: T) -> bool:
        """Store ``item``; return True when that pushed out one that was never taken."""
        with self._condition:
            pushed_out = len(self._items) == self._capacity
            if pushed_out:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self._condition.notify()
            return pushed_out

    def get(self, timeout: float | None = None) -> T | None:
        """Take the oldest item, waiting up to ``timeout`` s; None on timeout or when closed."""
        with self._condition:
            self._condition.wait_for(lambda: self._items or self._closed, timeout)
            return self._items.popleft() if self._items else None

    def close(self) -> None:
        """Wake every waiting ``get`` for good (shutdown)."""
        with self._condition:
            self._closed = True
            self._condition.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed
