"""ParamTable and the PX4 parameter set: names, types, index order, validation, read-only."""

from __future__ import annotations

import math

import pytest

from sitl.autopilot import Autopilot, ParamError, ParamSpec, ParamTable, ParamType
from sitl.kinds.registry import vehicle_param_specs
from sitl.profiles import load_profile


def test_px4_table_names_types_and_indexes_are_consistent() -> None:
    for kind in ("quad", "rover"):
        table = ParamTable(vehicle_param_specs(kind))
        names = table.names()
        assert len(set(names)) == table.count == len(table)
        for i, entry in enumerate(table):
            assert entry.index == i and entry.count == table.count
            assert 1 <= len(entry.name) <= 16 and entry.name == entry.name.upper()
            assert entry.type in (ParamType.INT32, ParamType.REAL32)
            assert table.index_of(entry.name) == i
            assert table.entry_at(i) == table.entry(entry.name)
            if entry.type is ParamType.INT32:
                assert entry.value == math.floor(entry.value)
    assert "MIS_TAKEOFF_ALT" in ParamTable(vehicle_param_specs("quad"))
    assert "GND_SPEED_MAX" in ParamTable(vehicle_param_specs("rover"))
    assert "MIS_TAKEOFF_ALT" not in ParamTable(vehicle_param_specs("rover"))


def test_px4_defaults() -> None:
    t = ParamTable(vehicle_param_specs("quad"))
    assert t.get("MIS_TAKEOFF_ALT") == 2.5
    assert t.get("COM_OF_LOSS_T") == 1.0
    assert t.get("COM_DISARM_LAND") == 2.0
    assert t.get("COM_DISARM_PRFLT") == 10.0
    assert t.get("COM_DL_LOSS_T") == 10


def test_set_by_name_and_index_bumps_version() -> None:
    t = ParamTable(vehicle_param_specs("quad"))
    v0 = t.version
    e = t.set("MIS_TAKEOFF_ALT", 4.0)
    assert e.value == 4.0 and t.get("MIS_TAKEOFF_ALT") == 4.0 and t.version == v0 + 1
    i = t.index_of("COM_OF_LOSS_T")
    assert t.set_at(i, 0.5).name == "COM_OF_LOSS_T"
    assert t.get("COM_OF_LOSS_T") == 0.5


@pytest.mark.parametrize(
    ("name", "value", "fragment"),
    [
        ("MIS_TAKEOFF_ALT", 500.0, "MIS_TAKEOFF_ALT: 500 m out of range; allowed [0.2, 100] m"),
        ("MIS_TAKEOFF_ALT", -1.0, "out of range"),
        ("COM_OF_LOSS_T", math.nan, "not finite"),
        ("COM_DL_LOSS_T", 7.5, "not an integer"),
        ("COM_DL_LOSS_T", 1.0, "an integer in [5, 300]"),
        ("NAV_DLL_ACT", 2.0, "one of 0, 1, 3"),
        ("SYSID_THISMAV", 3.0, "read-only"),
        ("NO_SUCH_PARAM", 1.0, "unknown parameter"),
    ],
)
def test_bad_set_names_parameter_and_range(name: str, value: float, fragment: str) -> None:
    t = ParamTable(vehicle_param_specs("quad"))
    before = t.version
    with pytest.raises(ParamError) as err:
        t.set(name, value)
    assert fragment in str(err.value)
    assert name in str(err.value)
    assert t.version == before


def test_bad_index_is_refused() -> None:
    t = ParamTable(vehicle_param_specs("rover"))
    with pytest.raises(ParamError, match="index"):
        t.entry_at(t.count)
    with pytest.raises(ParamError, match="index"):
        t.set_at(-1, 1.0)


def test_overrides_at_construction_include_read_only() -> None:
    t = ParamTable(vehicle_param_specs("quad"), {"SYSID_THISMAV": 3, "MIS_TAKEOFF_ALT": 1.5})
    assert t.get("SYSID_THISMAV") == 3 and t.get("MIS_TAKEOFF_ALT") == 1.5
    with pytest.raises(ParamError, match="MIS_TAKEOFF_ALT"):
        ParamTable(vehicle_param_specs("quad"), {"MIS_TAKEOFF_ALT": 0.0})
    with pytest.raises(ParamError, match="unknown parameter 'BOGUS'"):
        Autopilot("quad", load_profile("ardrone2", {}), param_overrides={"BOGUS": 1.0})


def test_spec_validation_at_definition() -> None:
    with pytest.raises(ValueError, match="16"):
        ParamSpec("A_VERY_LONG_PARAMETER", ParamType.REAL32, 0.0, 0.0, 1.0, "", "")
    with pytest.raises(ParamError):
        ParamSpec("X", ParamType.REAL32, 2.0, 0.0, 1.0, "", "")  # default out of range
    with pytest.raises(ValueError, match="duplicate"):
        s = ParamSpec("X", ParamType.REAL32, 0.0, 0.0, 1.0, "", "")
        ParamTable([s, s])


def test_speed_defaults_come_from_the_profile() -> None:
    fast = Autopilot("rover", load_profile("fast_rover", {}))
    slow = Autopilot("rover", load_profile("pioneer3dx", {}))
    assert fast.params.get("GND_SPEED_MAX") == 2.5
    assert slow.params.get("GND_SPEED_MAX") == 0.75
    quad = Autopilot("quad", load_profile("ardrone2", {"control_vz_max_m_s": 1.0}))
    assert quad.params.get("MPC_Z_VEL_MAX_UP") == 1.0
