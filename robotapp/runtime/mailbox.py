"""The latest-frame mailbox between the camera task and the perception worker.

It holds at most one item. ``put`` replaces an item that was not yet taken (the
replaced one is counted in ``dropped``) and never blocks; ``take`` blocks the
consumer thread until an item arrives, the timeout passes, or the mailbox is
closed. So when perception falls behind, old frames are dropped, never queued.
"""

from __future__ import annotations

import threading
from typing import Generic, TypeVar

T = TypeVar("T")


class LatestMailbox(Generic[T]):
    """A one-slot, drop-oldest, thread-safe mailbox."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: T | None = None
        self._full = False
        self._closed = False
        self.put_count = 0
        self.dropped = 0

    def put(self, item: T) -> None:
        """Leave ``item`` for the consumer, replacing (and counting) any item not yet taken."""
        with self._cond:
            if self._full:
                self.dropped += 1
            self._item = item
            self._full = True
            self.put_count += 1
            self._cond.notify()

    def take(self, timeout: float | None = None) -> T | None:
        """The latest item, waiting up to ``timeout`` s; None on timeout or once closed."""
        with self._cond:
            if not self._full and not self._closed:
                self._cond.wait(timeout)
            if not self._full:
                return None
            item = self._item
            self._item = None
            self._full = False
            return item

    def close(self) -> None:
        """Wake the consumer; later ``take`` calls return what is left, then None."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def full(self) -> bool:
        """An item is waiting to be taken."""
        return self._full

    @property
    def closed(self) -> bool:
        return self._closed
