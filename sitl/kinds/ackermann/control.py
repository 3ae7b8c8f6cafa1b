"""Onboard speed and steering law of the Ackermann rover in OFFBOARD, in the spirit of PX4's
rover-Ackermann module: the velocity setpoint (or one derived from a position setpoint) is a
course and a speed; the course error becomes a yaw-rate demand, the yaw rate a steering angle
through the bicycle model at the measured speed, delta = atan(L * yaw_rate / v), and the
speed is capped in a turn so the lateral acceleration v^2 / R stays below its limit.

The car cannot turn on the spot: it keeps driving (forward, at the cornering speed at worst)
while the course error shrinks, so a setpoint behind it is reached through a turn of at least
the minimum radius. Without a horizontal setpoint (yaw or yaw rate only) it stops: yaw alone
is not controllable. A position setpoint within the acceptance radius is reached: stop; one
inside the circle the car drives at full lock towards it (which it would orbit for ever) is
first driven away from, straight ahead, until that circle passes through it.
"""

from __future__ import annotations

import math

from sitl.control.setpoint import Setpoint
from sitl.kinds.ackermann.params import AckermannLiveParams
from sitl.kinds.ackermann.plant import AckermannEstimate
from sitl.kinds.ackermann.profile import AckermannParams
from sitl.plant.angles import wrap_pi

MAX_CONTROL_DT_S = 1.0
# Below this measured speed the steering angle is computed as if the car moved this fast: it
# steers towards the course before it rolls, instead of dividing by zero.
STEER_SPEED_FLOOR_M_S = 0.1
STOP = (0.0, 0.0)


def _axis_ref(target: float | None, feed_forward: float | None, current: float,
              speed_limit: float, gain: float) -> float | None:
    """Velocity reference of one horizontal axis: the saturated position loop plus
    feed-forward, or the feed-forward alone (None: the axis is not commanded)."""
    if target is None:
        return feed_forward
    return (feed_forward or 0.0) + speed_limit * math.tanh(gain * (target - current))


class AckermannOnboardController:
    """Stateless; ``command`` returns (speed m/s, steering angle rad, + = left)."""

    def __init__(self, params: AckermannParams) -> None:
        # The profile is frozen: read its gains once, not at every step.
        self._speed_limit = params.position_speed_limit_m_s
        self._gain = params.position_gain_1_m
        self._heading_gain = params.heading_gain_1_s
        self._acceptance_m = params.acceptance_radius_m

    def command(self, state: AckermannEstimate, setpoint: Setpoint, dt: float,
                lp: AckermannLiveParams) -> tuple[float, float]:
        """The drive command for one step, within RA_MAX_SPEED, RA_MAX_STR_ANG and the
        cornering limit RA_MAX_LAT_ACCEL (``lp``), steering by RA_WHEEL_BASE."""
        if not 0.0 < dt <= MAX_CONTROL_DT_S:
            raise ValueError(f"control dt must be in (0, {MAX_CONTROL_DT_S}] s, got {dt!r}")
        px, py, _ = setpoint.position
        fx, fy, _ = setpoint.velocity
        if (px is not None and py is not None and fx is None and fy is None
                and math.hypot(px - state.x, py - state.y) < self._acceptance_m):
            return STOP
        rx = _axis_ref(px, fx, state.x, self._speed_limit, self._gain)
        ry = _axis_ref(py, fy, state.y, self._speed_limit, self._gain)
        if rx is None and ry is None:
            return STOP
        rx, ry = rx or 0.0, ry or 0.0
        speed = min(math.hypot(rx, ry), lp.speed_max_m_s)
        if speed < 1e-3:
            return STOP
        course_error = wrap_pi(math.atan2(ry, rx) - state.heading)
        yaw_rate = self._heading_gain * course_error
        lock = lp.max_steer_rad
        if px is not None and py is not None:
            dx, dy = px - state.x, py - state.y
            bearing = wrap_pi(math.atan2(dy, dx) - state.heading)
            # A point at distance d and bearing b is inside the full-lock circle on its side
            # when d < 2 R_min |sin b|.
            r_min = lp.wheel_base_m / math.tan(lock)
            if math.hypot(dx, dy) < 2.0 * r_min * abs(math.sin(bearing)):
                yaw_rate = 0.0
        v_steer = max(abs(state.speed_m_s), STEER_SPEED_FLOOR_M_S)
        steer = math.atan(lp.wheel_base_m * yaw_rate / v_steer)
        steer = min(lock, max(-lock, steer))
        tan_steer = abs(math.tan(steer))
        if tan_steer > 1e-9:
            # v^2 / R <= a_lat with R = L / tan(delta).
            speed = min(speed, math.sqrt(lp.lat_accel_max_m_s2 * lp.wheel_base_m / tan_steer))
        return speed, steer
