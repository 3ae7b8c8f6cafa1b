"""`BoundedQueue`: the one bounded FIFO of the runtime (events for the runner, messages for a
waiter), filled synchronously from callbacks and drained by one coroutine.

When full, the oldest item is dropped and counted: a slow consumer loses history, never the
latest news, and a producer in a receive path never blocks.
"""

from __future__ import annotations

import asyncio
import collections
from typing import Generic, TypeVar

__all__ = ["BoundedQueue"]

T = TypeVar("T")


class BoundedQueue(Generic[T]):
    def __init__(self, maxsize: int = 256) -> None:
        if maxsize < 1:
            raise ValueError(f"queue maxsize must be >= 1, got {maxsize}")
        self._items: collections.deque[T] = collections.deque(maxlen=maxsize)
        self._ready = asyncio.Event()
        self.dropped = 0

    def __len__(self) -> int:
        return len(self._items)

    def put_nowait(self, item: T) -> None:
        if len(self._items) == self._items.maxlen:
            self.dropped += 1
        self._items.append(item)
        self._ready.set()

    def get_nowait(self) -> T | None:
        return self._items.popleft() if self._items else None

    async def get(self, timeout_s: float) -> T:
        """The oldest item; TimeoutError after `timeout_s` seconds of the loop's time."""
        async with asyncio.timeout(timeout_s):
            while not self._items:
                self._ready.clear()
                await self._ready.wait()
        return self._items.popleft()
