"""The console's rows and status line: what an operator reads, from the flight's status."""

from __future__ import annotations

import math

from nsf_gcs.mission.status import VehicleState
from nsf_gcs.tui.rows import VEHICLE_COLUMNS, status_line, vehicle_row


def _state(**changes: object) -> VehicleState:
    base: dict[str, object] = dict(
        sysid=1, name="uav1", kind="quad", formation="f", heard=True, mode="OFFBOARD",
        expected_mode="OFFBOARD", armed=True, landed="in air", position=(1.5, -2.25, 2.0),
        velocity=(3.0, 4.0, 0.1), battery=0.82, position_age_s=0.05, frames=1234,
        loss_fraction=0.0, link_lost=False)
    return VehicleState(**(base | changes))  # type: ignore[arg-type]


def test_a_vehicle_never_heard_shows_placeholders_not_zeros() -> None:
    never = _state(sysid=3, name="uav3", heard=False, position=None, velocity=None,
                   battery=None, position_age_s=math.inf, frames=0)
    row = dict(zip(VEHICLE_COLUMNS, vehicle_row(never), strict=True))
    assert row["sysid"] == "3" and row["name"] == "uav3"
    assert row["mode"] == row["armed"] == row["east m"] == row["battery"] == "-"
    assert row["position age"] == "never" and row["frames rx"] == "0"


def test_a_flying_vehicle_row_has_its_state_in_world_enu() -> None:
    row = dict(zip(VEHICLE_COLUMNS, vehicle_row(_state()), strict=True))
    assert row["mode"] == "OFFBOARD" and row["armed"] == "yes" and row["landed"] == "in air"
    assert (float(row["east m"]), float(row["north m"]), float(row["up m"])) == (1.5, -2.25, 2.0)
    assert float(row["speed m/s"]) == 5.0  # horizontal
    assert row["battery"] == "82%" and row["position age"] == "50 ms"


def test_an_unreported_charge_and_an_old_position_read_as_such() -> None:
    row = dict(zip(VEHICLE_COLUMNS, vehicle_row(_state(battery=None, position_age_s=42.0)),
                   strict=True))  # fmt: skip
    assert row["battery"] == "-" and row["position age"] == "42 s"


def test_status_line_shows_errors_only_while_tracking() -> None:
    errors = {"t_mission": 12.5, "centroid_m": 0.0123, "shape_m": 0.004, "angles_deg": 1.25}
    assert "e centroid" not in status_line("formup", 3.0, 12.0, errors)
    line = status_line("track", 10.0, 40.0, errors)
    assert "t =  12.5 s" in line and "0.012 m" in line and "1.25 deg" in line
