"""SET_POSITION_TARGET_LOCAL_NED decoding, bit by bit, LOCAL_NED and BODY_NED, NED -> ENU."""

from __future__ import annotations

import math

import pytest

from sitl.control.setpoint import Setpoint
from sitl.mavlink.setpoints import PositionTarget, SetpointError, decode_position_target

NAN = float("nan")


def target(mask: int, frame: int = 1, **fields: float) -> PositionTarget:
    values = dict.fromkeys(
        ("x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate"), 0.0
    )
    values.update(fields)
    return PositionTarget(frame, mask, **values)


def decode(t: PositionTarget, pos: tuple[float, float, float] = (0.0, 0.0, 0.0),
           yaw: float = 0.0) -> Setpoint:
    return decode_position_target(t, position_enu_now=pos, yaw_enu_now=yaw)


def test_mavsdk_velocity_mask_2503_gives_velocity_and_yaw_in_enu() -> None:
    sp = decode(target(2503, vx=1.0, vy=2.0, vz=-0.5, yaw=0.0, x=NAN, y=NAN, z=NAN))
    assert sp.position == (None, None, None)
    assert sp.velocity == (2.0, 1.0, 0.5)  # (east, north, up)
    assert sp.acceleration == (None, None, None)
    assert sp.yaw == pytest.approx(math.pi / 2)  # NED yaw 0 (north) = ENU pi/2
    assert sp.yaw_rate is None


def test_mavsdk_position_mask_2552_gives_position_and_yaw() -> None:
    sp = decode(target(2552, x=10.0, y=-4.0, z=-2.5, yaw=math.pi / 2, vx=NAN))
    assert sp.position == (-4.0, 10.0, 2.5)
    assert sp.velocity == (None, None, None)
    assert sp.yaw == pytest.approx(0.0)  # NED east = ENU 0


def test_position_plus_velocity_2496_and_other_tools_3576_3527() -> None:
    sp = decode(target(2496, x=1.0, y=2.0, z=-3.0, vx=0.1, vy=0.2, vz=-0.3))
    assert sp.position == (2.0, 1.0, 3.0)
    assert sp.velocity == pytest.approx((0.2, 0.1, 0.3))
    sp = decode(target(3576, x=1.0, y=2.0, z=-3.0))
    assert sp.position == (2.0, 1.0, 3.0) and sp.yaw is None and sp.yaw_rate is None
    sp = decode(target(3527, vx=1.0, vy=0.0, vz=0.0))
    assert sp.velocity == (0.0, 1.0, -0.0) and sp.yaw is None


def test_each_axis_decoded_independently() -> None:
    # z position only, horizontal velocity only, yaw rate only: no table of magic masks.
    mask = 1 | 2 | 32 | 64 | 128 | 256 | 1024
    sp = decode(target(mask, z=-1.5, vx=0.5, vy=-0.5, yaw_rate=0.3))
    assert sp.position == (None, None, 1.5)
    assert sp.velocity == (-0.5, 0.5, None)
    assert sp.yaw_rate == pytest.approx(-0.3)  # NED clockwise -> ENU counter-clockwise


def test_acceleration_is_converted_when_not_ignored() -> None:
    sp = decode(target(0b111 | 0b111000 | 1024 | 2048, afx=1.0, afy=2.0, afz=3.0))
    assert sp.acceleration == (2.0, 1.0, -3.0)


def test_body_ned_velocity_rotated_by_current_yaw() -> None:
    # Vehicle heading north (ENU yaw pi/2): body forward = north = ENU +y.
    sp = decode(target(2503 | 1024, frame=8, vx=1.0, vy=0.0, vz=0.0), yaw=math.pi / 2)
    assert sp.velocity == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)
    # Heading east (ENU yaw 0): forward = east, right = south.
    sp = decode(target(2503 | 1024, frame=8, vx=1.0, vy=1.0, vz=0.0), yaw=0.0)
    assert sp.velocity == pytest.approx((1.0, -1.0, 0.0), abs=1e-12)


def test_body_ned_position_is_an_offset_from_the_vehicle() -> None:
    sp = decode(target(2552 | 1024, frame=8, x=2.0, y=0.0, z=-1.0), pos=(5.0, 5.0, 1.0), yaw=0.0)
    assert sp.position == pytest.approx((7.0, 5.0, 2.0))


@pytest.mark.parametrize(
    ("t", "fragment"),
    [
        (target(2503, frame=0), "coordinate_frame"),
        (target(2055 | 512), "force"),  # accelerations used, as forces
        (target(2503, vx=NAN), "velocity x"),
        (target(2552, z=math.inf), "position z"),
        (target(2503, vy=1e6), "exceeds"),
        (target(2552 & ~1024, yaw=NAN), "yaw"),
        (target(0xFFF & ~512), "ignores every field"),
        (target(0x1FFFF), "uint16"),
        (target(2552 & ~2048, yaw_rate=100.0), "yaw_rate"),
        (target(0b110 | 0b111000 | 0b111000000 | 3072, frame=8), "BODY_NED"),
    ],
)
def test_bad_targets_are_refused_with_a_reason(t: PositionTarget, fragment: str) -> None:
    with pytest.raises(SetpointError, match=fragment):
        decode(t)


def test_force_bit_with_ignored_accelerations_is_followed_as_px4() -> None:
    # MAVProxy's `velocity` command: velocity only, mask 0xFC7 = 4039 (bit 512 set).
    sp = decode(target(4039, vx=1.0, vy=-0.5, vz=0.0))
    assert sp.velocity == pytest.approx((-0.5, 1.0, 0.0))
    assert sp.acceleration == (None, None, None)


def test_nan_in_ignored_fields_is_fine() -> None:
    sp = decode(target(2503, x=NAN, y=NAN, z=NAN, afx=NAN, afy=NAN, afz=NAN, yaw_rate=NAN,
                       vx=0.0, vy=0.0, vz=0.0))
    assert sp.velocity == (0.0, 0.0, -0.0)
