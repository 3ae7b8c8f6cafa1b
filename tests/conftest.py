"""Suite-wide settings.

Property tests are derandomized by default so that CI is reproducible; explore with
``HYPOTHESIS_PROFILE=explore pytest ...`` (random seeds), which found the edge cases that the
explicit examples in the tests now pin.

The MAVSDK interop tests (tests/interop) fly against mavsdk_server, whose clock is the wall
clock, so they cannot run in lockstep; they are marked `wall_clock` and put in one xdist group.
`make test` runs three xdist workers: one flies the interop tests one after the other, at low
speed-ups with margins that hold beside busy processes, while two share the lockstep and unit
tests (CPU-bound, and indifferent to load: their time is the loop's own).

The report's header says which build of the code is under test: plain, or how many modules
of the compiled build (`make test-compiled`) were imported as compiled code.
"""

from __future__ import annotations

import os

import build_under_test
import pytest
from hypothesis import settings

_WALL_CLOCK_DIRECTORY = "interop"


def pytest_report_header(config: pytest.Config) -> str:
    return build_under_test.describe()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.parent.name == _WALL_CLOCK_DIRECTORY:
            item.add_marker(pytest.mark.wall_clock)
            item.add_marker(pytest.mark.xdist_group(name="mavsdk"))


settings.register_profile("default", derandomize=True, deadline=None)
settings.register_profile("explore", derandomize=False, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
