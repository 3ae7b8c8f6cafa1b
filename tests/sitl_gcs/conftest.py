"""The GCS-in-the-loop tests run in lockstep: every async test here runs on a
`lockstep.VirtualTimeLoop`, so a flight's outcome does not depend on the machine's load.
Tests marked `realtime` (a GCS or emulator process of their own, signals to a subprocess, the
console on Textual's loop) get an ordinary event loop; the mark goes on the test function or
the module (the loop is chosen before parametrization, so a mark on one parameter is not
seen)."""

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
