"""The topic goals' one-slot mailbox: a goal flood costs one plan at a time, the last goal always planned."""

from __future__ import annotations

import threading
from typing import Optional

__all__ = ["GoalMailbox"]


class GoalMailbox:
    """A one-slot mailbox: :meth:`put` replaces an unserved item (latest wins).

    Attributes
    ----------
    received : int
        Items put so far.
    coalesced : int
        Items replaced before they were taken.
    """

    def __init__(self):
        self._cond = threading.Condition()
        self._item = None
        self._closed = False
        self.received = 0
        self.coalesced = 0

    def put(self, item) -> None:
        """Store ``item``, replacing (and counting) an item not yet taken."""
        with self._cond:
            if self._item is not None:
                self.coalesced += 1
            self._item = item
            self.received += 1
            self._cond.notify()

    def put_if_empty(self, item) -> bool:
        """Store ``item`` unless an item waits (which then wins); True when stored."""
        with self._cond:
            if self._item is not None:
                return False
            self._item = item
            self.received += 1
            self._cond.notify()
            return True

    def take(self, timeout: Optional[float] = None):
        """The stored item (then empty), or None on timeout or after :meth:`close`."""
        with self._cond:
            if self._item is None and not self._closed:
                self._cond.wait(timeout)
            item, self._item = self._item, None
            return item

    def close(self) -> None:
        """Wake the consumer; later :meth:`take` calls return at once."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
