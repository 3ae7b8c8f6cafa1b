"""Setpoint shaping: the trusted constructor, the speed-limited carrot, stick mappings."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl.control.setpoint import Setpoint, trusted_setpoint
from sitl.kinds.quad.guidance import (
    SpeedLimiter,
    clip_velocity,
    quad_manual_command,
    quad_stick_velocity,
)
from sitl.kinds.rover.drive import limit_drive, rover_stick_command

DT = 0.005


def test_trusted_setpoint_equals_the_validated_one_field_for_field() -> None:
    args = ((1.0, None, 2.0), (0.5, 0.1, None), (None, None, 0.2), 0.3, None)
    fast = trusted_setpoint(*args)
    slow = Setpoint(position=args[0], velocity=args[1], acceleration=args[2], yaw=args[3],
                    yaw_rate=args[4])
    assert fast == slow
    assert {f.name for f in dataclasses.fields(Setpoint)} == {
        "position", "velocity", "acceleration", "yaw", "yaw_rate"
    }, "Setpoint gained a field: update trusted_setpoint"


def test_clip_velocity() -> None:
    vel, changed = clip_velocity((3.0, 4.0, 0.0), 1.0, 1.0, 1.0)
    assert vel == pytest.approx((0.6, 0.8, 0.0)) and changed
    assert clip_velocity((None, None, -5.0), 1.0, 1.0, 2.0) == ((None, None, -2.0), True)
    assert clip_velocity((0.1, None, None), 1.0, 1.0, 1.0) == ((0.1, None, None), False)


def _fly_carrot(target: tuple[float, float, float], vmax: float, up: float, dn: float,
                seconds: float) -> tuple[list[float], list[float], SpeedLimiter]:
    lim = SpeedLimiter(1.0, 1.0)
    lim.reset(0.0, 0.0, 1.0)
    sp = Setpoint(position=target)
    speeds: list[float] = []
    vz: list[float] = []
    for _ in range(round(seconds / DT)):
        out = lim.limit(sp, lim.carrot, (0.0, 0.0, 0.0), DT, vmax, up, dn)
        speeds.append(math.hypot(out.velocity[0] or 0.0, out.velocity[1] or 0.0))
        vz.append(out.velocity[2] or 0.0)
    return speeds, vz, lim


@settings(max_examples=30, deadline=None)
@given(
    st.floats(-20, 20), st.floats(-20, 20), st.floats(0.0, 5.0),
    st.floats(0.2, 3.0), st.floats(0.2, 2.0), st.floats(0.2, 2.0),
)
def test_carrot_respects_limits_and_settles_on_the_target(
    x: float, y: float, z: float, vmax: float, up: float, dn: float
) -> None:
    dist = math.hypot(x, y) + abs(z - 1.0)
    seconds = 4.0 + 1.5 * dist / min(vmax, up, dn)
    speeds, vz, lim = _fly_carrot((x, y, z), vmax, up, dn, seconds)
    assert max(speeds) <= vmax + 1e-9
    assert max(vz) <= up + 1e-9 and min(vz) >= -dn - 1e-9
    assert lim.carrot == pytest.approx((x, y, z), abs=1e-6)
    assert speeds[-1] == 0.0 and vz[-1] == 0.0


def test_settled_setpoint_passes_through_unchanged() -> None:
    lim = SpeedLimiter()
    lim.reset(1.0, 2.0, 3.0)
    sp = Setpoint(position=(1.0, 2.0, 3.0), yaw=0.2)
    assert lim.limit(sp, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), DT, 1.0, 1.0, 1.0) is sp
    vel_only = Setpoint(velocity=(0.5, 0.0, 0.0))
    assert lim.limit(vel_only, (0.0, 0.0, 1.0), (0.5, 0.0, 0.0), DT, 1.0, 1.0, 1.0) is vel_only
    too_fast = Setpoint(velocity=(5.0, 0.0, 0.0))
    assert lim.limit(too_fast, (0.0, 0.0, 1.0), (0.5, 0.0, 0.0), DT, 1.0, 1.0, 1.0).velocity == (
        1.0, 0.0, 0.0)


def test_a_trajectory_passes_through_unshaped_and_the_carrot_rides_it() -> None:
    """Position with velocity (what a GCS streams in OFFBOARD) is not slowed by the carrot's
    acceleration limit, as in PX4; only its velocity is clipped to the speed limits."""
    lim = SpeedLimiter(accel_xy_m_s2=1.0, accel_z_m_s2=1.0)
    lim.reset(0.0, 0.0, 1.0)  # at rest, far from the trajectory
    sp = Setpoint(position=(5.0, 0.0, 2.0), velocity=(2.0, 0.0, 0.5))
    assert lim.limit(sp, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), DT, 3.0, 1.0, 1.0) is sp
    assert lim.carrot == (5.0, 0.0, 2.0)
    fast = Setpoint(position=(5.0, 0.0, 2.0), velocity=(4.0, 0.0, 0.5))
    out = lim.limit(fast, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), DT, 3.0, 1.0, 1.0)
    assert out.position == (5.0, 0.0, 2.0) and out.velocity == (3.0, 0.0, 0.5)
    # A plain position target (no velocity) is still shaped: the carrot moves on from the
    # trajectory by one step (of at most the speed limit), it does not jump to the target.
    far = Setpoint(position=(10.0, 0.0, 2.0))
    shaped = lim.limit(far, (5.0, 0.0, 2.0), (0.0, 0.0, 0.0), DT, 3.0, 1.0, 1.0)
    assert shaped.position[0] is not None and shaped.position[0] < 5.1


def test_stick_sign_conventions() -> None:
    cmd = quad_manual_command(1.0, 0.5, -0.2, 0.3)
    assert (cmd.pitch, cmd.roll, cmd.climb, cmd.yaw_rate) == (-1.0, 0.5, -0.2, -0.3)
    # Facing north (yaw pi/2): forward stick = north, right stick = east, yaw right = CW.
    ve, vn, vu, r = quad_stick_velocity(1.0, 0.0, 0.5, 1.0, math.pi / 2, 2.0, 1.0, 0.5, 1.0)
    assert (ve, vn, vu, r) == pytest.approx((0.0, 2.0, 0.5, -1.0))
    ve, vn, _, _ = quad_stick_velocity(0.0, 1.0, 0.0, 0.0, math.pi / 2, 2.0, 1.0, 0.5, 1.0)
    assert (ve, vn) == pytest.approx((2.0, 0.0))
    assert rover_stick_command(0.5, -1.0, 0.8, 1.0) == (0.4, 1.0)
    assert limit_drive(2.0, 0.5, 1.0, 1.0) == (1.0, 0.25)
