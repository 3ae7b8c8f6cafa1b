"""What the console shows, as text: one row per vehicle (coloured where something is off), the
status line with the reference's progress, and the log's severity labels.

Pure functions of the flight's status (Rich text, no Textual), so that they are tested alone and
the console's widgets only lay them out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from rich.text import Text

from nsf_gcs.mission.status import FlightStatus, VehicleState

__all__ = ["VEHICLE_COLUMNS", "columns_for_width", "progress_line", "severity_label",
           "status_line", "styled_vehicle_row", "vehicle_row"]

VEHICLE_COLUMNS = ("sysid", "name", "kind", "mode", "armed", "landed", "east m", "north m",
                   "up m", "speed m/s", "battery", "position age", "link loss", "frames rx")
#: The columns kept on a narrow terminal, most important first (80 columns fit the first 9).
_PRIORITY = ("sysid", "name", "mode", "landed", "position age", "up m", "battery", "link loss",
             "speed m/s", "armed", "east m", "north m", "kind", "frames rx")
_WIDTH = {"sysid": 5, "name": 8, "kind": 5, "mode": 10, "armed": 5, "landed": 9, "east m": 7,
          "north m": 7, "up m": 6, "speed m/s": 9, "battery": 7, "position age": 12,
          "link loss": 9, "frames rx": 9}  # fmt: skip
_NONE = "-"
_LOW_BATTERY, _CRITICAL_BATTERY = 0.3, 0.2
_LOSSY = 0.05
_SEVERITY = {"info": ("INFO", "grey70"), "warning": ("WARN", "bold yellow"),
             "hold": ("HOLD", "bold yellow"), "abort": ("ABORT", "bold red")}  # fmt: skip


def columns_for_width(width: int) -> tuple[str, ...]:
    """The vehicle table's columns that fit `width` cells, dropped in reverse priority,
    shown in their usual order."""
    kept: list[str] = []
    used = 2
    for name in _PRIORITY:
        need = _WIDTH[name] + 3  # cell padding and separator
        if used + need > width:
            break
        kept.append(name)
        used += need
    return tuple(c for c in VEHICLE_COLUMNS if c in kept)


def _age(seconds: float) -> str:
    if math.isinf(seconds):
        return "never"
    return f"{seconds * 1e3:.0f} ms" if seconds < 10.0 else f"{seconds:.0f} s"


def vehicle_row(v: VehicleState) -> tuple[str, ...]:
    """Every column of one vehicle as plain text; '-' for what it has not reported."""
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
        f"{v.loss_fraction:.0%}",
        str(v.frames),
    )


def _styles(v: VehicleState, telemetry_timeout_s: float) -> dict[str, str]:
    """Per column, the colour of what is off (nothing: plain)."""
    styles: dict[str, str] = {}
    if v.position_age_s > telemetry_timeout_s:
        styles["position age"] = "bold red"
    elif v.position_age_s > telemetry_timeout_s / 2:
        styles["position age"] = "yellow"
    if v.expected_mode is not None and v.heard and v.mode != v.expected_mode:
        styles["mode"] = "bold red"  # e.g. OFFBOARD while the GCS lands it
    if v.battery is not None and v.battery < _CRITICAL_BATTERY:
        styles["battery"] = "bold red"
    elif v.battery is not None and v.battery < _LOW_BATTERY:
        styles["battery"] = "yellow"
    if v.loss_fraction > _LOSSY:
        styles["link loss"] = "yellow"
    return styles


def styled_vehicle_row(v: VehicleState, columns: Sequence[str],
                       telemetry_timeout_s: float) -> list[Text]:  # fmt: skip
    """The row of `columns`, coloured; a vehicle whose link is lost is red all along."""
    values = dict(zip(VEHICLE_COLUMNS, vehicle_row(v), strict=True))
    styles = _styles(v, telemetry_timeout_s)
    row_style = "bold white on dark_red" if v.link_lost else ""
    return [Text(values[c], style=row_style or styles.get(c, "")) for c in columns]


def _bar(fraction: float, cells: int = 20) -> str:
    filled = round(max(0.0, min(1.0, fraction)) * cells)
    return "█" * filled + "░" * (cells - filled)


def progress_line(status: FlightStatus) -> Text:
    """Phase, reference time against the duration with a bar, clock, errors while tracking."""
    duration = status.duration_s
    t = status.t_mission
    line = Text.assemble(
        (f"{status.phase:<9}", "bold"),
        f" t = {t:5.1f} / {duration:g} s ", (_bar(t / duration if duration else 0.0), "cyan"),
        f"  clock {status.clock_s:7.1f} s")
    errors = status.errors
    if status.phase == "track" and errors:
        line.append(f"\n|e centroid| {errors.get('centroid_m', math.nan):.3f} m   "
                    f"|e shape| {errors.get('shape_m', math.nan):.3f} m   "
                    f"|e angle| {errors.get('angles_deg', math.nan):.2f} deg")
    elif status.outcome is not None:
        line.append(f"\nended: exit {status.outcome.code} ({status.outcome.reason})",
                    style="bold")
    return line


def status_line(phase: str, elapsed_s: float, clock_s: float,
                errors: Mapping[str, float]) -> str:  # fmt: skip
    """Phase, wall and clock time, and while tracking the current errors (headless output)."""
    line = f"phase {phase:<10} elapsed {elapsed_s:6.1f} s   clock {clock_s:7.1f} s"
    if phase == "track" and errors:
        line += (f"   t = {errors['t_mission']:5.1f} s   |e centroid| {errors['centroid_m']:.3f} m"
                 f"   |e shape| {errors['shape_m']:.3f} m   |e angle| "
                 f"{errors['angles_deg']:.2f} deg")  # fmt: skip
    return line


def severity_label(severity: str) -> tuple[str, str]:
    """The log's severity column: label and style."""
    return _SEVERITY.get(severity, _SEVERITY["info"])
