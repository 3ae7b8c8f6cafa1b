"""MAVLink 2 signing: with a key, unsigned/wrongly signed commands and setpoints are refused and
counted; read-only traffic is allowed unsigned; telemetry is signed."""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import common

KEY = bytes(range(32))
WRONG = bytes(32)


async def test_signed_telemetry_and_command_policy(sitl: Any) -> None:
    vehicles = [{"kind": "quad", "signing_key_hex": KEY.hex()}]
    async with sitl.sim_with_client(vehicles, speedup=10.0) as (sim, unsigned):
        ep = sim.endpoints[0]
        hb = await unsigned.wait_for("HEARTBEAT", within_s=3.0)
        assert hb.get_msgbuf()[2] & 0x01  # incompat flag: signed
        # Unsigned read-only traffic works.
        assert await unsigned.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148) == 0
        unsigned.send(common.MAVLink_param_request_read_message(1, 1, b"MIS_TAKEOFF_ALT", -1))
        await unsigned.wait_for("PARAM_VALUE", within_s=2.0)
        # Unsigned arm / setpoint / param set: dropped without an answer, counted.
        before = ep.counters.signing_rejected
        unsigned.send(common.MAVLink_command_long_message(
            1, 1, common.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0))
        unsigned.send(common.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 2503, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0))
        unsigned.send(common.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 5.0, 9))
        await sitl.wait_until(lambda: ep.counters.signing_rejected >= before + 3, 3.0,
                              "3 refusals")
        assert not sim.autopilots[0].snapshot().armed
        assert sim.autopilots[0].params.get("MIS_TAKEOFF_ALT") == 2.5
        assert not any(m.get_type() == "COMMAND_ACK" and m.command == 400
                       for m in unsigned.messages)

        port = sim.vehicles[0].bind_port
        async with sitl.mav_client(port, key=WRONG) as wrong:
            wrong.send(common.MAVLink_command_long_message(
                1, 1, common.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0))
            await sitl.wait_until(lambda: ep.counters.signing_rejected >= before + 4, 3.0,
                                  "wrongly signed refusal")
            assert not sim.autopilots[0].snapshot().armed

        async with sitl.mav_client(port, key=KEY) as signed:
            assert await signed.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1,
                                        21196) == 0
            assert sim.autopilots[0].snapshot().armed
            nan = math.nan
            assert await signed.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196,
                                        nan, nan, nan, nan, nan) == 0


async def test_no_key_means_no_checks(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}], speedup=10.0) as (sim, client):
        hb = await client.wait_for("HEARTBEAT", within_s=3.0)
        assert not hb.get_msgbuf()[2] & 0x01
        assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196) == 0
        assert sim.endpoints[0].counters.signing_rejected == 0
