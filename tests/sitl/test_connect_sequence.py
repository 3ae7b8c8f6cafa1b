"""A ground station's first connect to the emulator, as QGroundControl (InitialConnectStateMachine,
ParameterManager, PlanManager) and MAVProxy run it: every step answered with no timeout (the
sequence of tools/connect_sequence.py, in lockstep), and what the answers say."""

from __future__ import annotations

import asyncio
import importlib.util
import struct
import sys
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common, development

from sitl.mavlink.params import HASH_PARAM
from sitl.runner import run_vehicles_on_loop

_TOOL = Path(__file__).resolve().parents[2] / "tools" / "connect_sequence.py"
_spec = importlib.util.spec_from_file_location("connect_sequence", _TOOL)
assert _spec is not None and _spec.loader is not None
cs = importlib.util.module_from_spec(_spec)
sys.modules["connect_sequence"] = cs
_spec.loader.exec_module(cs)

CAPABILITIES = (common.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | common.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | common.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | common.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | common.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | common.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | common.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
#: What PX4 lists as "parameters QGC can't tolerate not finding", and what QGroundControl's
#: PX4 plug-in reads to judge a vehicle set up (airframe, sensors, power, RC/joystick, safety).
QGC_READS = ("SYS_AUTOSTART", "SYS_PARAM_VER", "MAV_SYS_ID", "COM_RC_IN_MODE", "BAT_CRIT_THR",
             "BAT_EMERGEN_THR", "BAT_LOW_THR", "BAT1_N_CELLS", "BAT1_V_CHARGED", "BAT1_V_EMPTY",
             "CAL_ACC0_ID", "CAL_GYRO0_ID", "CAL_MAG0_ID", "CAL_MAG0_ROT", "CAL_MAG1_ID",
             "CAL_MAG1_ROT", "CAL_MAG2_ID", "CAL_MAG2_ROT", "CAL_MAG3_ID", "CAL_MAG3_ROT",
             "SENS_BOARD_ROT", "SENS_BOARD_X_OFF", "SENS_BOARD_Y_OFF", "SENS_BOARD_Z_OFF",
             "SENS_DPRES_OFF", "TRIG_MODE", "UAVCAN_ENABLE", "NAV_DLL_ACT", "NAV_RCL_ACT",
             "COM_DL_LOSS_T", "GF_ACTION", "NAV_ACC_RAD")
QUAD_MODES = ["Manual", "Position", "Takeoff", "Hold", "Land", "Mission", "Return", "Offboard"]
ROVER_MODES = ["Manual", "Position", "Hold", "Mission", "Return", "Offboard"]


def qgc_hash(params: dict[str, Any]) -> int:
    """The hash QGroundControl computes over its parameter cache to compare with _HASH_CHECK:
    CRC-32 (no inversions) of each name then its 4 value bytes, names in order."""
    crc = 0
    for name in sorted(params):
        value = struct.pack("<f", params[name].param_value)  # the wire float's own bytes
        for byte in name.encode() + value:
            crc ^= byte
            for _ in range(8):
                crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


@pytest.mark.parametrize(("kind", "modes"), [("quad", QUAD_MODES), ("rover", ROVER_MODES)])
async def test_first_connect_is_answered_step_by_step(sitl: Any, kind: str,
                                                      modes: list[str]) -> None:
    async with run_vehicles_on_loop(sitl.vehicle_set([{"kind": kind}])) as sim:
        ports = sim.vehicles[0]
        # QGroundControl listens where the vehicle sends (PX4 SITL's 14540 + i).
        async with cs.peer_on(ports.bind_port, local_port=ports.remote_port) as peer:
            report = await cs.first_connect(peer, 1, step_timeout_s=1.0,
                                            wall=asyncio.get_running_loop().time)
        assert report.timed_out == [], [(s.name, s.detail) for s in report.timed_out]
        assert [s.name for s in report.steps] == [
            "heartbeat", "autopilot_version", "protocol_version", "component_metadata",
            "available_modes", "parameters", "mission", "fence", "rally", "home_position",
            "mavproxy_ftp", "mavproxy_capabilities"]
        assert report.wall_s < 0.1  # in the emulator's (lockstep) time: nothing waited for
        assert report.capabilities & CAPABILITIES == CAPABILITIES
        assert not report.capabilities & common.MAV_PROTOCOL_CAPABILITY_FTP  # serves no files
        assert report.protocol_version == 200  # MAVLink 2: QGroundControl keeps fence & rally
        assert [m.mode_name for m in report.modes] == modes
        assert {m.number_modes for m in report.modes} == {len(modes)}
        assert [m.mode_index for m in report.modes] == list(range(1, len(modes) + 1))
        table = sim.autopilots[0].params
        assert len(report.params) == table.count
        missing = [name for name in QGC_READS if name not in report.params]
        assert missing == []
        assert report.hash_check.param_type == 5 and report.hash_check.param_count == table.count
        wire_hash = struct.unpack("<I", struct.pack("<f", report.hash_check.param_value))[0]
        assert wire_hash == qgc_hash(report.params)  # a QGroundControl cache would match
        assert report.plan_counts == {0: 0, 1: 0, 2: 0}
        metadata = next(s for s in report.steps if s.name == "component_metadata")
        assert metadata.detail == "MAV_RESULT 3"  # refused with an ACK, not left unanswered
        assert next(s for s in report.steps if s.name == "mavproxy_ftp").detail == "NAK"


async def test_every_advertised_mode_is_a_mode_the_vehicle_takes(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}],
                                    client_kwargs={"dialect": development}) as (sim, client):
        await client.wait_for("HEARTBEAT")
        mark = len(client.messages)
        assert await client.command(1, common.MAV_CMD_REQUEST_MESSAGE, 435, 0) == 0
        await client.wait_for("AVAILABLE_MODES", lambda m: m.mode_index == m.number_modes,
                              since=mark)
        modes = {m.mode_index: m for m in client.messages[mark:]
                 if m.get_type() == "AVAILABLE_MODES"}
        assert await client.command(1, common.MAV_CMD_REQUEST_MESSAGE, 435, 99) == 2  # DENIED
        mark = len(client.messages)
        assert await client.command(1, common.MAV_CMD_REQUEST_MESSAGE, 435, 2) == 0
        one = await client.wait_for("AVAILABLE_MODES", since=mark)
        assert (one.mode_index, one.mode_name, one.standard_mode) == (
            2, "Position", development.MAV_STANDARD_MODE_POSITION_HOLD)
        await sitl.sim_sleep(sim, 0.5)
        assert sum(m.get_type() == "AVAILABLE_MODES" for m in client.messages[mark:]) == 1
        # Not one of them is unknown to the vehicle (some need arming or a mission first).
        for mode in modes.values():
            result = await client.command(1, common.MAV_CMD_DO_SET_MODE, 1,
                                          (mode.custom_mode >> 16) & 0xFF,
                                          (mode.custom_mode >> 24) & 0xFF)
            assert result != common.MAV_RESULT_UNSUPPORTED, mode.mode_name
        assert await client.command(1, common.MAV_CMD_DO_SET_MODE, 1, 4, 3) == 0  # Hold
        mark = len(client.messages)
        assert await client.command(1, common.MAV_CMD_REQUEST_MESSAGE, 436) == 0
        current = await client.wait_for("CURRENT_MODE", since=mark)
        hold = (4 << 16) | (3 << 24)
        assert (current.custom_mode, current.intended_custom_mode) == (hold, hold)
        # CURRENT_MODE and AVAILABLE_MODES_MONITOR stream at 1 Hz without being asked.
        n0 = client.count("CURRENT_MODE")
        await sitl.sim_sleep(sim, 3.0)
        assert 2 <= client.count("CURRENT_MODE") - n0 <= 4
        assert client.count("AVAILABLE_MODES_MONITOR") >= 3


async def test_request_protocol_version_command(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "rover"}]) as (_sim, client):
        await client.wait_for("HEARTBEAT")
        mark = len(client.messages)
        assert await client.command(1, common.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1) == 0
        await client.wait_for("UNKNOWN_300", since=mark)
        reply = next(m for m in client.messages[mark:] if m.get_type() == "UNKNOWN_300")
        assert cs.protocol_version_of(reply, 1) == 200


async def test_hash_check_read_by_name_and_set_to_stop(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}]) as (sim, client):
        await client.wait_for("HEARTBEAT")
        mark = len(client.messages)
        client.send(common.MAVLink_param_request_read_message(1, 1, HASH_PARAM.encode(), -1))
        got = await client.wait_for("PARAM_VALUE", since=mark)
        assert got.param_id == HASH_PARAM and got.param_index == 65535
        before = struct.unpack("<I", struct.pack("<f", got.param_value))[0]
        client.send(common.MAVLink_param_set_message(1, 1, HASH_PARAM.encode(), 0.0, 5))
        client.send(common.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 3.0, 9))
        await client.wait_for("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT",
                              since=mark)
        assert client.count("PARAM_VALUE") == 2  # nothing for the _HASH_CHECK set
        mark = len(client.messages)
        client.send(common.MAVLink_param_request_read_message(1, 1, HASH_PARAM.encode(), -1))
        after = await client.wait_for("PARAM_VALUE", since=mark)
        assert struct.unpack("<I", struct.pack("<f", after.param_value))[0] != before
        assert sim.autopilots[0].params.get("MIS_TAKEOFF_ALT") == 3.0
