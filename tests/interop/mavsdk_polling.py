"""Waiting on MAVSDK: its getters are latest-value reads, so a test polls them, with a deadline."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import pytest


async def eventually(cond: Callable[[], Any], within_s: float, what: str,
                     every_s: float = 0.1) -> Any:
    """Await `cond()` (a coroutine function) until it returns a truthy value (polling: MAVSDK's
    getters are latest-value reads)."""
    try:
        async with asyncio.timeout(within_s):
            while True:
                value = await cond()
                if value:
                    return value
                await asyncio.sleep(every_s)
    except TimeoutError:
        pytest.fail(f"timed out after {within_s} s (wall) waiting for {what}")
