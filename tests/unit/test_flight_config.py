"""Flight settings: the optional [runtime] / [flight_criteria] sections and the new [safety]
fields validate with messages naming the field; the reference table the loop uses holds
q_ref on the grid and the feed-forward at mid-period."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nsf_gcs.mission.loader import ConfigError, load_mission
from nsf_gcs.mission.setup import prepare_mission
from nsf_gcs.runtime.control_loop import ReferenceTable

MISSIONS = Path(__file__).resolve().parents[2] / "configs" / "missions"


def _with(tmp_path: Path, extra: str, name: str = "table1_3uav") -> Path:
    path = tmp_path / "m.toml"
    path.write_text((MISSIONS / f"{name}.toml").read_text() + extra)
    return path


def test_defaults_and_shipped_flight_criteria() -> None:
    mission = load_mission(MISSIONS / "table1_3uav.toml")
    assert mission.runtime.control_rate_hz == 30.0
    assert mission.runtime.setpoint == "velocity"
    assert mission.runtime.link_loss == "hold"
    assert mission.criteria_for_flight.max_rms_centroid_m == 0.10
    assert mission.criteria.max_rms_centroid_m == 0.05  # offline criteria unchanged
    assert [mission.sysid_of(v) for v in mission.vehicles] == [1, 2, 3]


@pytest.mark.parametrize(("extra", "field"), [
    ("\n[runtime]\ncontrol_rate_hz = 5\n", "runtime.control_rate_hz"),
    ("\n[runtime]\nsetpoint = \"attitude\"\n", "runtime.setpoint"),
    ("\n[runtime]\nlink_loss = \"pray\"\n", "runtime.link_loss"),
    ("\n[runtime]\ntelemetry_timeout_ms = 3\n", "runtime.telemetry_timeout_ms"),
])  # fmt: skip
def test_bad_runtime_values_name_the_field(tmp_path: Path, extra: str, field: str) -> None:
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        load_mission(_with(tmp_path, extra))


def test_safety_and_sysid_consistency(tmp_path: Path) -> None:
    text = (MISSIONS / "table1_3uav.toml").read_text()
    path = tmp_path / "s.toml"
    path.write_text(text.replace("min_separation_m = 1.0", "min_separation_m = 1.0\n"
                                 "abort_separation_m = 2.0"))  # fmt: skip
    with pytest.raises(ConfigError, match="abort_separation_m"):
        load_mission(path)
    path.write_text(text.replace("min_separation_m = 1.0", "min_separation_m = 1.0\n"
                                 "abort_altitude_m = 0.8"))  # fmt: skip
    with pytest.raises(ConfigError, match="abort_altitude_m"):
        load_mission(path)
    path.write_text(text.replace("min_separation_m = 1.0", "min_separation_m = 1.0\n"
                                 "geofence_min_m = [0, 0, 0]\ngeofence_max_m = [1, 1, 0]"))
    with pytest.raises(ConfigError, match="geofence_min_m must be below"):
        load_mission(path)
    path.write_text(text.replace('name = "uav2"\n', 'name = "uav2"\nsysid = 1\n'))
    with pytest.raises(ConfigError, match=r"duplicate sysid\(s\) \[1\]"):
        load_mission(path)


def test_reference_table_grid_and_midpoint_feedforward() -> None:
    mission = load_mission(MISSIONS / "table2_2uav_1ugv.toml")
    reference = prepare_mission(mission).reference
    dt = 1.0 / 30.0
    table = ReferenceTable.build(reference, 40.0, dt)
    assert table.steps == 1200
    for k in (0, 7, 600, 1200):
        np.testing.assert_allclose(table.q_ref[k], reference.q_ref(k * dt), atol=1e-12)
        np.testing.assert_allclose(table.q_ref_dot[k], reference.q_ref_dot(k * dt + dt / 2),
                                   atol=1e-9)  # fmt: skip
    # The mid-period rate carries q_ref from one grid point to the next to O(dt^3).
    secant = (table.q_ref[1:] - table.q_ref[:-1]) / dt
    assert np.max(np.abs(secant - table.q_ref_dot[:-1])) < 1e-3
    with pytest.raises(ValueError, match="duration_s > 0"):
        ReferenceTable.build(reference, 0.0, dt)


def test_a_bad_link_url_is_refused_naming_the_field(tmp_path: Path) -> None:
    text = (MISSIONS / "table1_3uav.toml").read_text()
    path = tmp_path / "url.toml"
    path.write_text(text.replace('name = "uav1"\n', 'name = "uav1"\nlink_url = "udpx://x:-5"\n', 1))
    with pytest.raises(ConfigError, match=r"vehicles\[0\]\.link_url: bad connection URL") as err:
        load_mission(path)
    assert str(path) in str(err.value) and "unsupported scheme 'udpx'" in str(err.value)
