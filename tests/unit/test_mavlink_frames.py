"""ENU <-> NED conversions: known cases and round-trip properties."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nsf_gcs.mavlink import frames

finite = st.floats(-1e6, 1e6, allow_nan=False)
angles = st.floats(-20.0, 20.0, allow_nan=False)


def test_enu_east_is_ned_east_and_up_is_minus_down() -> None:
    assert frames.enu_to_ned(1.0, 2.0, 3.0) == (2.0, 1.0, -3.0)
    assert frames.ned_to_enu(2.0, 1.0, -3.0) == (1.0, 2.0, 3.0)


@given(finite, finite, finite)
def test_position_round_trip(x: float, y: float, z: float) -> None:
    assert frames.ned_to_enu(*frames.enu_to_ned(x, y, z)) == (x, y, z)


def test_array_version_matches_scalar_and_checks_shape() -> None:
    a = np.array([[1.0, 2.0, 3.0], [-4.0, 5.0, -6.0]])
    out = frames.enu_to_ned_array(a)
    assert out.tolist() == [list(frames.enu_to_ned(*row)) for row in a]
    assert np.array_equal(frames.ned_to_enu_array(out), a)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        frames.enu_to_ned_array([1.0, 2.0])


@pytest.mark.parametrize(
    ("yaw_enu", "yaw_ned"),
    [(0.0, math.pi / 2), (math.pi / 2, 0.0), (math.pi, -math.pi / 2), (-math.pi / 2, math.pi)],
)
def test_yaw_known_headings(yaw_enu: float, yaw_ned: float) -> None:
    # east (ENU 0) is NED +90 deg; north (ENU +90) is NED 0; west is NED -90; south is NED 180
    assert frames.yaw_enu_to_ned(yaw_enu) == pytest.approx(yaw_ned, abs=1e-12)


@given(angles)
def test_yaw_round_trip_and_wrap(yaw: float) -> None:
    ned = frames.yaw_enu_to_ned(yaw)
    assert -math.pi < ned <= math.pi
    back = frames.yaw_ned_to_enu(ned)
    assert math.isclose(math.cos(back), math.cos(yaw), abs_tol=1e-9)
    assert math.isclose(math.sin(back), math.sin(yaw), abs_tol=1e-9)


def test_wrap_pi_bounds_and_rejects_nan() -> None:
    assert frames.wrap_pi(math.pi) == pytest.approx(math.pi)
    assert frames.wrap_pi(-math.pi) == pytest.approx(math.pi)
    assert frames.wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    with pytest.raises(ValueError, match="finite"):
        frames.wrap_pi(math.nan)


def test_attitude_and_rates_flip_pitch_and_yaw_sense() -> None:
    roll, pitch, yaw = frames.attitude_ned_to_enu(0.1, 0.2, 0.0)
    assert (roll, pitch) == (0.1, -0.2)
    assert yaw == pytest.approx(math.pi / 2)
    assert frames.body_rates_ned_to_enu(1.0, 2.0, 3.0) == (1.0, -2.0, -3.0)
    assert frames.yaw_rate_enu_to_ned(0.5) == -0.5 == frames.yaw_rate_ned_to_enu(0.5)
