"""What the console shows, as plain strings: one row per vehicle and the status line.

Pure functions of the runner's telemetry (no Textual here), so that they are tested alone and
the console's widgets only lay them out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from nsf_gcs.runtime.telemetry import VehicleTelemetry

__all__ = ["VEHICLE_COLUMNS", "status_line", "vehicle_row"]

VEHICLE_COLUMNS = ("sysid", "name", "kind", "mode", "armed", "landed", "east m", "north m",
                   "up m", "speed m/s", "battery", "position age", "frames rx")  # fmt: skip
_NONE = "-"


def _age(seconds: float) -> str:
    if math.isinf(seconds):
        return "never"
    return f"{seconds * 1e3:.0f} ms" if seconds < 10.0 else f"{seconds:.0f} s"


def vehicle_row(sysid: int, name: str, kind: str, telemetry: VehicleTelemetry,
                now: float) -> tuple[str, ...]:  # fmt: skip
    """The row of one vehicle at clock time `now` [s]; '-' for what it has not reported."""
    t = telemetry
    pos = t.position
    if pos is None:
        east = north = up = speed = _NONE
    else:
        e, n, u = pos.position_enu
        vx, vy, _ = pos.velocity_enu
        east, north, up = f"{e:7.2f}", f"{n:7.2f}", f"{u:6.2f}"
        speed = f"{math.hypot(vx, vy):5.2f}"
    battery = t.battery
    charge = _NONE if battery is None or math.isnan(battery.remaining_frac) else \
        f"{battery.remaining_frac:.0%}"  # fmt: skip
    heard = t.heartbeat is not None
    return (
        str(sysid), name, kind,
        t.mode_name if heard else _NONE,
        ("yes" if t.armed else "no") if heard else _NONE,
        t.landed_state.name.lower().replace("_", " "),
        east, north, up, speed, charge,
        _age(t.age_s("position", now)),
        str(t.link.received),
    )


def status_line(phase: str, elapsed_s: float, clock_s: float,
                errors: Mapping[str, float]) -> str:  # fmt: skip
    """Phase, wall and clock time, and while tracking the current errors."""
    line = f"phase {phase:<10} elapsed {elapsed_s:6.1f} s   clock {clock_s:7.1f} s"
    if phase == "track" and errors:
        line += (f"   t = {errors['t_mission']:5.1f} s   |e centroid| {errors['centroid_m']:.3f} m"
                 f"   |e shape| {errors['shape_m']:.3f} m   |e angle| "
                 f"{errors['angles_deg']:.2f} deg")  # fmt: skip
    return line
