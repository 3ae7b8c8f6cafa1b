"""Onboard tracking law of the Pioneer-like rover (the group's kinematic controller):

    [u; w] = K^-1 (xdot_d + Kp1 tanh(Kp2 (x_d - x))),  K = [cos psi, -a sin psi; sin psi, a cos psi]

on the control point x (a metres ahead of the axle), so K is always invertible (det = a).
Per horizontal axis: position (+ velocity feed-forward), velocity only, or neither (zero
velocity). With no horizontal command at all, a yaw setpoint turns the rover in place and a
yaw-rate setpoint is passed through; otherwise yaw is not controllable independently of the
control point's motion and is ignored. The output is scaled down as a whole (u and w by the
same factor) when it exceeds a limit, so the control point keeps its direction of motion.
"""

from __future__ import annotations

import math

from sitl.control.setpoint import Setpoint
from sitl.kinds.rover.plant import RoverEstimate, RoverState
from sitl.kinds.rover.profile import RoverParams
from sitl.plant.angles import wrap_pi

MAX_CONTROL_DT_S = 1.0


def _axis_ref(target: float | None, feed_forward: float | None, current: float,
              speed_limit: float, gain: float) -> float | None:
    """Velocity reference of one horizontal axis of the control point: the saturated position
    loop plus feed-forward, the feed-forward alone (None: not commanded) without a target."""
    if target is None:
        return feed_forward
    return (feed_forward or 0.0) + speed_limit * math.tanh(gain * (target - current))


class RoverOnboardController:
    """Stateless tracker; ``command`` returns (u m/s, w rad/s) within the rover's limits."""

    def __init__(self, params: RoverParams) -> None:
        self.params = params
        # The profile is frozen: read its values once, not at every step.
        self._speed_limit = params.position_speed_limit_m_s
        self._gain = params.position_gain_1_m
        self._heading_gain = params.heading_gain_1_s
        self._offset = params.control_point_offset_m
        self._u_max = params.max_linear_m_s
        self._w_max = params.max_angular_rad_s

    def reset(self) -> None:
        """Nothing to forget (the law is static); present for symmetry with the quad."""

    def command(self, state: RoverState, setpoint: Setpoint, dt: float) -> tuple[float, float]:
        return self.command_estimate(RoverEstimate.from_state(state), setpoint, dt)

    def command_estimate(self, state: RoverEstimate, setpoint: Setpoint, dt: float
                         ) -> tuple[float, float]:
        """:meth:`command` from the plain-float estimate (the autopilot's per-step path)."""
        if not 0.0 < dt <= MAX_CONTROL_DT_S:
            raise ValueError(f"control dt must be in (0, {MAX_CONTROL_DT_S}] s, got {dt!r}")
        px, py, _ = setpoint.position
        fx, fy, _ = setpoint.velocity
        limit, gain = self._speed_limit, self._gain
        rx = _axis_ref(px, fx, state.x, limit, gain)
        ry = _axis_ref(py, fy, state.y, limit, gain)
        if rx is None and ry is None:
            u = 0.0
            if setpoint.yaw is not None:
                w = (setpoint.yaw_rate or 0.0) + self._heading_gain * wrap_pi(
                    setpoint.yaw - state.heading)
            else:
                w = setpoint.yaw_rate or 0.0
        else:
            rx = rx or 0.0
            ry = ry or 0.0
            psi = state.heading
            c, s = math.cos(psi), math.sin(psi)
            u = c * rx + s * ry
            w = (-s * rx + c * ry) / self._offset
        # max(|u| / u_max, |w| / w_max, 1) without max()'s argument parsing (every step).
        scale = abs(u) / self._u_max
        w_scale = abs(w) / self._w_max
        if w_scale > scale:
            scale = w_scale
        if scale < 1.0:
            scale = 1.0
        return u / scale, w / scale
