"""FollowedClock: runs at the speed-up between stamps, stands still while the emulator is
behind, jumps forward when it is ahead, never goes backwards."""

from __future__ import annotations

from typing import Any

import pytest
from pymavlink.dialects.v20 import common

from nsf_gcs.runtime.sim_clock import FollowedClock


def _decoded(sysid: int, msg: Any) -> Any:
    """`msg` as the link hands it over: packed by vehicle `sysid`, parsed back."""
    frame = msg.pack(common.MAVLink(None, sysid, 1))
    parser = common.MAVLink(None, 255, 190)
    return parser.parse_buffer(frame)[0]


class FakeMonotonic:
    """A settable monotonic time source (real seconds)."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_follows_stamps_at_the_speedup() -> None:
    mono = FakeMonotonic()
    clock = FollowedClock(4.0, max_lead_s=10.0, monotonic=mono)
    clock.observe_stamp(10.0)
    assert clock.now() == pytest.approx(10.0)
    mono.t += 0.25
    assert clock.now() == pytest.approx(11.0)  # 0.25 real s x 4
    assert clock.real_duration(2.0) == pytest.approx(0.5)


def test_stands_still_while_behind_and_never_goes_back() -> None:
    mono = FakeMonotonic()
    clock = FollowedClock(4.0, max_lead_s=10.0, monotonic=mono)
    clock.observe_stamp(10.0)
    mono.t += 0.5
    assert clock.now() == pytest.approx(12.0)
    clock.observe_stamp(11.0)  # the emulator is 1 s behind us
    assert clock.now() == pytest.approx(12.0)  # not backwards
    mono.t += 0.125  # the stamp-based time reaches 11.5: still behind, hold
    assert clock.now() == pytest.approx(12.0)
    mono.t += 0.25  # 12.5 > 12: moving again, at the emulator's pace
    assert clock.now() == pytest.approx(12.5)
    clock.observe_stamp(20.0)  # ahead: jump forward
    assert clock.now() == pytest.approx(20.0)


def test_silent_sources_slow_the_clock_down_but_not_to_a_stop() -> None:
    mono = FakeMonotonic()
    clock = FollowedClock(4.0, max_lead_s=0.15, slow_fraction=0.1, monotonic=mono)
    clock.observe_stamp(10.0)
    mono.t += 0.025  # 0.1 sim s: within the lead, full pace
    assert clock.now() == pytest.approx(10.1)
    mono.t += 0.975  # 1 real s after the stamp: 0.15 s at full pace, the rest at a tenth
    assert clock.now() == pytest.approx(10.15 + 0.1 * (4.0 - 0.15))
    clock.observe_stamp(10.0 + 4.0)  # the emulator caught up: jump to it
    assert clock.now() == pytest.approx(14.0)
    clock.observe_stamp(13.9)  # an older stamp of another vehicle changes nothing
    mono.t += 0.01
    assert clock.now() == pytest.approx(14.04)


def test_restarted_source_reanchors_and_follow_filters_sysid() -> None:
    mono = FakeMonotonic()
    clock = FollowedClock(1.0, max_lead_s=10.0, monotonic=mono)
    clock.observe_stamp(100.0)
    clock.observe_stamp(1.0)  # 99 s back: a new boot
    assert clock.now() == pytest.approx(1.0) and clock.reanchors == 1

    handler = clock.follow(2)
    handler(_decoded(3, common.MAVLink_local_position_ned_message(50_000, 0, 0, 0, 0, 0, 0)))
    handler(_decoded(2, common.MAVLink_attitude_message(50_000, 0, 0, 0, 0, 0, 0)))
    assert clock.now() == pytest.approx(1.0)  # another vehicle, another message: ignored
    handler(_decoded(2, common.MAVLink_local_position_ned_message(5_000, 0, 0, 0, 0, 0, 0)))
    assert clock.now() == pytest.approx(5.0)


def test_speedup_is_validated() -> None:
    with pytest.raises(ValueError, match="speedup"):
        FollowedClock(0.0)
    with pytest.raises(ValueError, match="max_lead_s"):
        FollowedClock(2.0, max_lead_s=0.0)
