"""The GCS-in-the-loop tests run in lockstep: every async test here runs on a
`lockstep.VirtualTimeLoop`, so a flight's outcome does not depend on the machine's load.
Tests marked `realtime` (a GCS or emulator process of their own, signals to a subprocess, the
console on Textual's loop) get an ordinary event loop (tests/loop_choice.py)."""

from __future__ import annotations

from loop_choice import pytest_asyncio_loop_factories

__all__ = ["pytest_asyncio_loop_factories"]  # a hook: pytest finds it by name here
