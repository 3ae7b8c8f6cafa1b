"""Which event loop an in-the-loop test runs on (tests/sitl and tests/sitl_gcs import the hook
into their conftest): lockstep, unless the test or its module is marked `realtime`.

The mark goes on the test function or the module: pytest-asyncio chooses the loop before
parametrization, so a mark on one parameter is not seen."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Mapping

import pytest

import lockstep


def pytest_asyncio_loop_factories(
    config: pytest.Config, item: pytest.Item
) -> Mapping[str, Callable[[], asyncio.AbstractEventLoop]]:
    if item.get_closest_marker("realtime") is not None:
        return {"realtime": asyncio.new_event_loop}
    return {"lockstep": lockstep.VirtualTimeLoop}
