"""The console's rows and status line: what an operator reads, from telemetry alone."""

from __future__ import annotations

import math

from nsf_gcs.mavlink.decoders import (
    Battery,
    ExtendedState,
    Heartbeat,
    LandedState,
    LocalPosition,
)
from nsf_gcs.runtime.telemetry import VehicleTelemetry
from nsf_gcs.tui.rows import VEHICLE_COLUMNS, status_line, vehicle_row

PX4, QUADROTOR, ARMED = 12, 2, 128
OFFBOARD = 6 << 16


def test_a_vehicle_never_heard_shows_placeholders_not_zeros() -> None:
    row = dict(zip(VEHICLE_COLUMNS, vehicle_row(3, "uav3", "quad", VehicleTelemetry(), 5.0),
                   strict=True))  # fmt: skip
    assert row["sysid"] == "3" and row["name"] == "uav3"
    assert row["mode"] == row["armed"] == row["east m"] == row["battery"] == "-"
    assert row["position age"] == "never" and row["frames rx"] == "0"


def test_a_flying_vehicle_row_has_its_state_in_world_enu() -> None:
    t = VehicleTelemetry()
    t.update(Heartbeat(PX4, QUADROTOR, ARMED | 1, OFFBOARD, 4), 9.9)
    t.update(ExtendedState(LandedState.IN_AIR), 9.9)
    t.update(Battery(0, 11.1, 2.0, 0.82), 9.9)
    t.update(LocalPosition(1000, (1.5, -2.25, 2.0), (3.0, 4.0, 0.1)), 9.95)
    row = dict(zip(VEHICLE_COLUMNS, vehicle_row(1, "uav1", "quad", t, 10.0), strict=True))
    assert row["mode"] == "OFFBOARD" and row["armed"] == "yes" and row["landed"] == "in air"
    assert (float(row["east m"]), float(row["north m"]), float(row["up m"])) == (1.5, -2.25, 2.0)
    assert float(row["speed m/s"]) == 5.0  # horizontal
    assert row["battery"] == "82%" and row["position age"] == "50 ms"


def test_an_unreported_charge_and_an_old_position_read_as_such() -> None:
    t = VehicleTelemetry()
    t.update(Battery(0, math.nan, math.nan, math.nan), 0.0)
    t.update(LocalPosition(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), 0.0)
    row = dict(zip(VEHICLE_COLUMNS, vehicle_row(2, "ugv", "rover", t, 42.0), strict=True))
    assert row["battery"] == "-" and row["position age"] == "42 s"


def test_status_line_shows_errors_only_while_tracking() -> None:
    errors = {"t_mission": 12.5, "centroid_m": 0.0123, "shape_m": 0.004, "angles_deg": 1.25}
    assert "e centroid" not in status_line("formup", 3.0, 12.0, errors)
    line = status_line("track", 10.0, 40.0, errors)
    assert "t =  12.5 s" in line and "0.012 m" in line and "1.25 deg" in line
