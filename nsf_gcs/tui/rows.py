"""What the console shows, as plain strings: one row per vehicle and the status line.

Pure functions of the flight's status (no Textual here), so that they are tested alone and the
console's widgets only lay them out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from nsf_gcs.mission.status import VehicleState

__all__ = ["VEHICLE_COLUMNS", "status_line", "vehicle_row"]

VEHICLE_COLUMNS = ("sysid", "name", "kind", "mode", "armed", "landed", "east m", "north m",
                   "up m", "speed m/s", "battery", "position age", "frames rx")  # fmt: skip
_NONE = "-"


def _age(seconds: float) -> str:
    if math.isinf(seconds):
        return "never"
    return f"{seconds * 1e3:.0f} ms" if seconds < 10.0 else f"{seconds:.0f} s"


def vehicle_row(v: VehicleState) -> tuple[str, ...]:
    """The row of one vehicle; '-' for what it has not reported."""
    if v.position is None or v.velocity is None:
        east = north = up = speed = _NONE
    else:
        e, n, u = v.position
        vx, vy, _ = v.velocity
        east, north, up = f"{e:7.2f}", f"{n:7.2f}", f"{u:6.2f}"
        speed = f"{math.hypot(vx, vy):5.2f}"
    charge = _NONE if v.battery is None else f"{v.battery:.0%}"
    return (
        str(v.sysid), v.name, v.kind,
        v.mode if v.heard else _NONE,
        ("yes" if v.armed else "no") if v.heard else _NONE,
        v.landed,
        east, north, up, speed, charge,
        _age(v.position_age_s),
        str(v.frames),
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
