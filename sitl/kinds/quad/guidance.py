"""Setpoint shaping between the quad's flight modes and its onboard controller (pure, no I/O).

- :class:`SpeedLimiter` enforces the MPC_* speed limits on any quad setpoint: velocity
  components are clipped, and position targets are approached through an acceleration- and
  speed-limited "carrot" (PX4's trajectory generator does the same job), with the carrot's
  own velocity as feed-forward.
- :func:`quad_manual_command` / :func:`quad_stick_velocity` map MANUAL_CONTROL sticks (see
  sitl.autopilot.sticks for their conventions).

Frames: world ENU (x east, y north, z up); yaw 0 = east, counter-clockwise positive.
"""

from __future__ import annotations

import math

from sitl.control.setpoint import Setpoint, trusted_setpoint
from sitl.kinds.quad.plant import QuadCommand


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


def clip_velocity(
    velocity: tuple[float | None, float | None, float | None],
    xy_max: float,
    up_max: float,
    down_max: float,
) -> tuple[tuple[float | None, float | None, float | None], bool]:
    """Velocity with its horizontal norm <= xy_max and vz in [-down_max, up_max] (m/s).

    Returns (velocity, changed). None components stay None.
    """
    vx, vy, vz = velocity
    changed = False
    if vx is not None or vy is not None:
        ex = vx or 0.0
        ny = vy or 0.0
        n = math.hypot(ex, ny)
        if n > xy_max:
            k = xy_max / n
            vx = None if vx is None else vx * k
            vy = None if vy is None else vy * k
            changed = True
    if vz is not None and not -down_max <= vz <= up_max:
        vz = _clip(vz, -down_max, up_max)
        changed = True
    return (vx, vy, vz), changed


class SpeedLimiter:
    """Acceleration- and speed-limited "carrot" toward position targets, for one quad.

    Per step the carrot's velocity moves toward ``v_ff + u * min(v_max, sqrt(2 a d))`` (u the
    unit vector to the target, d its distance, v_ff the setpoint's velocity feed-forward) by at
    most ``a dt``: it accelerates gently, cruises at the limit, brakes to stop on the target
    and then rides a moving target with its feed-forward. The controller is given the carrot
    (position) and its velocity (feed-forward), so the vehicle's speed stays near the limit
    instead of overshooting it the way a raw far position step would. Axes with only a
    velocity setpoint pass through (clipped); the carrot then follows the vehicle so a later
    position target starts from where the vehicle is and how it moves. Axes with a position
    and a velocity (a trajectory, as a GCS streams it in OFFBOARD) pass through too, with the
    velocity clipped, as PX4 takes them: the carrot rides the trajectory.

    State: carrot position (m) and velocity (m/s), world ENU. ``reset`` at each mode start.
    """

    __slots__ = ("_ax", "_az", "_cvx", "_cvy", "_cvz", "_cx", "_cy", "_cz", "_within_limits")

    def __init__(self, accel_xy_m_s2: float = 1.0, accel_z_m_s2: float = 1.0) -> None:
        if not (accel_xy_m_s2 > 0.0 and accel_z_m_s2 > 0.0):
            raise ValueError("SpeedLimiter accelerations must be > 0 m/s^2")
        self._ax = accel_xy_m_s2
        self._az = accel_z_m_s2
        self._cx = self._cy = self._cz = 0.0
        self._cvx = self._cvy = self._cvz = 0.0
        # The last velocity-only setpoint found within the limits, and those limits: the same
        # setpoint is limited at every step until the next one arrives.
        self._within_limits: tuple[Setpoint, float, float, float] | None = None

    def reset(self, x: float, y: float, z: float,
              vx: float = 0.0, vy: float = 0.0, vz: float = 0.0) -> None:
        self._cx, self._cy, self._cz = x, y, z
        self._cvx, self._cvy, self._cvz = vx, vy, vz

    @property
    def carrot(self) -> tuple[float, float, float]:
        return self._cx, self._cy, self._cz

    def limit(
        self,
        sp: Setpoint,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
        dt: float,
        xy_max: float,
        up_max: float,
        down_max: float,
    ) -> Setpoint:
        """``sp`` limited to the speeds given (m/s); ``pos``/``vel`` are the vehicle's."""
        (px, py, pz) = sp.position
        if px is None and py is None and pz is None:
            # Velocity only (what a GCS streams by default): the general path's outcome in
            # fewer steps, as this runs every physics step. The carrot follows the vehicle.
            self._cx, self._cy, self._cz = pos
            self._cvx, self._cvy, self._cvz = vel
            within = self._within_limits
            if (within is not None and within[0] is sp and within[1] == xy_max
                    and within[2] == up_max and within[3] == down_max):
                return sp
            velocity, clipped = clip_velocity(sp.velocity, xy_max, up_max, down_max)
            if not clipped:
                self._within_limits = (sp, xy_max, up_max, down_max)
                return sp
            return trusted_setpoint(sp.position, velocity, sp.acceleration, sp.yaw, sp.yaw_rate)
        vx: float | None  # declared: mypyc, unlike mypy, infers None from the unpacking
        vy: float | None
        vz: float | None
        (vx, vy, vz), clipped = clip_velocity(sp.velocity, xy_max, up_max, down_max)
        out_x, out_y, out_z = px, py, pz
        acx, acy, acz = sp.acceleration
        passed_xy = passed_z = True  # axis groups that need no shaping this step
        # --- horizontal -------------------------------------------------------------------
        if px is None and py is None:
            self._cx, self._cy = pos[0], pos[1]
            self._cvx, self._cvy = vel[0], vel[1]
        elif px is not None and py is not None and vx is not None and vy is not None:
            # A trajectory (positions with their velocities), as a GCS streams it in OFFBOARD:
            # PX4 feeds it to its position controller unshaped, and so does this (the
            # controller's saturated position loop bounds the approach). A carrot accelerating
            # at a fraction of the airframe's limit would lag a fast reference by metres.
            self._cx, self._cy = px, py
            self._cvx, self._cvy = vx, vy
        else:
            if px is None:
                self._cx, self._cvx = pos[0], vel[0]
            if py is None:
                self._cy, self._cvy = pos[1], vel[1]
            ffx = vx or 0.0
            ffy = vy or 0.0
            dx = 0.0 if px is None else px - self._cx
            dy = 0.0 if py is None else py - self._cy
            d = math.hypot(dx, dy)
            dv = self._ax * dt
            if d <= dv * dt and math.hypot(ffx - self._cvx, ffy - self._cvy) <= dv:
                # Settled on the target (within one step's acceleration): ride it exactly.
                self._cx += dx
                self._cy += dy
                self._cvx, self._cvy = ffx, ffy
            else:
                passed_xy = False
                wx, wy = ffx, ffy
                if d > 1e-9:
                    s = min(xy_max, math.sqrt(2.0 * self._ax * d), d / dt)
                    wx += dx / d * s
                    wy += dy / d * s
                n = math.hypot(wx, wy)
                if n > xy_max:
                    wx *= xy_max / n
                    wy *= xy_max / n
                ex, ey = wx - self._cvx, wy - self._cvy
                e = math.hypot(ex, ey)
                if e > dv:
                    ex *= dv / e
                    ey *= dv / e
                self._cvx += ex
                self._cvy += ey
                self._cx += self._cvx * dt
                self._cy += self._cvy * dt
                # The carrot's own acceleration as feed-forward lets the controller keep up
                # with it instead of lagging and then overshooting the speed limit.
                if px is not None:
                    out_x, vx = self._cx, self._cvx
                    acx = ex / dt if acx is None else acx
                if py is not None:
                    out_y, vy = self._cy, self._cvy
                    acy = ey / dt if acy is None else acy
        # --- vertical ---------------------------------------------------------------------
        if pz is None:
            self._cz, self._cvz = pos[2], vel[2]
        elif vz is not None:  # a vertical trajectory: unshaped, as above
            self._cz, self._cvz = pz, vz
        else:
            dz = pz - self._cz
            ff = vz or 0.0
            d = abs(dz)
            dv = self._az * dt
            if d <= dv * dt and abs(ff - self._cvz) <= dv:
                self._cz = pz
                self._cvz = ff
            else:
                passed_z = False
                w = ff
                if d > 1e-9:
                    s = min(up_max if dz > 0.0 else down_max, math.sqrt(2.0 * self._az * d),
                            d / dt)
                    w += s if dz > 0.0 else -s
                w = _clip(w, -down_max, up_max)
                ez = _clip(w - self._cvz, -dv, dv)
                self._cvz += ez
                self._cz += self._cvz * dt
                out_z, vz = self._cz, self._cvz
                acz = ez / dt if acz is None else acz
        if passed_xy and passed_z and not clipped:
            return sp  # nothing to shape: no allocation on the steady-state hot path
        return trusted_setpoint(
            (out_x, out_y, out_z), (vx, vy, vz), (acx, acy, acz), sp.yaw, sp.yaw_rate
        )


def quad_manual_command(x: float, y: float, z: float, r: float) -> QuadCommand:
    """MANUAL mode: sticks straight to the AR.Drone's normalised command.

    The plant's conventions are the AR.Drone's (negative pitch = forward, negative roll =
    left, yaw_rate CCW positive), so forward stick x maps to -pitch, right stick y to +roll,
    z to +climb and a yaw-right stick r to a negative (clockwise) yaw rate.
    """
    return QuadCommand(pitch=-x, roll=y, climb=z, yaw_rate=-r)


def quad_stick_velocity(
    x: float, y: float, z: float, r: float, yaw: float,
    xy_max: float, up_max: float, down_max: float, yaw_rate_max: float,
) -> tuple[float, float, float, float]:
    """POSCTL: sticks as body-frame velocity demands, returned in world ENU.

    Returns (vx_east, vy_north, vz_up, yaw_rate_ccw) in m/s and rad/s; full stick = the limit.
    """
    fwd = x * xy_max
    left = -y * xy_max
    c, s = math.cos(yaw), math.sin(yaw)
    vz = z * (up_max if z > 0.0 else down_max)
    return c * fwd - s * left, s * fwd + c * left, vz, -r * yaw_rate_max
