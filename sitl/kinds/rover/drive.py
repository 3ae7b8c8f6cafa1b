"""The differential-drive rover's stick mapping and drive limit (pure, no I/O)."""

from __future__ import annotations


def rover_stick_command(
    x: float, r: float, speed_max: float, yaw_rate_max: float
) -> tuple[float, float]:
    """Rover MANUAL/POSCTL: forward stick to speed (m/s), yaw-right stick to a clockwise turn.

    Returns (u m/s, w rad/s CCW positive).
    """
    return x * speed_max, -r * yaw_rate_max


def limit_drive(u: float, w: float, speed_max: float, yaw_rate_max: float) -> tuple[float, float]:
    """Scale (u, w) down together so |u| <= speed_max and |w| <= yaw_rate_max (keeps the path
    curvature, as the rover controller does)."""
    # max(|u| / speed_max, |w| / yaw_rate_max, 1) without max()'s argument parsing: a rover
    # drives through this every step.
    scale = abs(u) / speed_max
    w_scale = abs(w) / yaw_rate_max
    if w_scale > scale:
        scale = w_scale
    if scale < 1.0:
        scale = 1.0
    if scale == 1.0:
        return u, w
    return u / scale, w / scale
