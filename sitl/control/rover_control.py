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
from sitl.plant.quadrotor import wrap_pi
from sitl.plant.rover import RoverEstimate, RoverState
from sitl.profiles import RoverParams

MAX_CONTROL_DT_S = 1.0


class RoverOnboardController:
    """Stateless tracker; ``command`` returns (u m/s, w rad/s) within the rover's limits."""

    def __init__(self, params: RoverParams) -> None:
        self.params = params

    def reset(self) -> None:
        """Nothing to forget (the law is static); present for symmetry with the quad."""

    def command(self, state: RoverState, setpoint: Setpoint, dt: float) -> tuple[float, float]:
        return self.command_estimate(RoverEstimate.from_state(state), setpoint, dt)

    def command_estimate(self, state: RoverEstimate, setpoint: Setpoint, dt: float
                         ) -> tuple[float, float]:
        """:meth:`command` from the plain-float estimate (the autopilot's per-step path)."""
        if not 0.0 < dt <= MAX_CONTROL_DT_S:
            raise ValueError(f"control dt must be in (0, {MAX_CONTROL_DT_S}] s, got {dt!r}")
        p = self.params
        pos, vel = setpoint.position, setpoint.velocity
        x, y = state.x, state.y
        psi = state.heading
        refs: list[float | None] = []
        for target, ff, cur in ((pos[0], vel[0], x), (pos[1], vel[1], y)):
            if target is not None:
                refs.append(
                    (ff or 0.0)
                    + p.position_speed_limit_m_s * math.tanh(p.position_gain_1_m * (target - cur))
                )
            else:
                refs.append(ff)
        if refs[0] is None and refs[1] is None:
            u = 0.0
            if setpoint.yaw is not None:
                w = (setpoint.yaw_rate or 0.0) + p.heading_gain_1_s * wrap_pi(setpoint.yaw - psi)
            else:
                w = setpoint.yaw_rate or 0.0
        else:
            rx = refs[0] or 0.0
            ry = refs[1] or 0.0
            c, s = math.cos(psi), math.sin(psi)
            u = c * rx + s * ry
            w = (-s * rx + c * ry) / p.control_point_offset_m
        scale = max(abs(u) / p.max_linear_m_s, abs(w) / p.max_angular_rad_s, 1.0)
        return u / scale, w / scale
