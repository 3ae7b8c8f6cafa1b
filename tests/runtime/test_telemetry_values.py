"""Telemetry values are checked before anything reads them: positions, velocities and attitudes
that are not finite or beyond any flight's range are refused and counted, and the previous value
stays (it ages; the link-loss rules take it from there). Over loopback UDP from a scripted
vehicle: a broken or hostile sender does (the emulator sends NaN positions only as a fault,
tests/sitl_gcs/test_hostile_network.py flies through that)."""

from __future__ import annotations

import contextlib
import math
from collections.abc import AsyncIterator
from typing import Any

from pymavlink.dialects.v20 import common as mavlink
from scripted_vehicle import eventually, free_udp_port, start_vehicle, vehicle_group

from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.telemetry import MAX_ABS_POSITION_M, MAX_ABS_SPEED_M_S, REANCHOR_SAMPLES
from nsf_gcs.runtime.vehicle import VehicleEndpoint, open_vehicles

NAN, INF = math.nan, math.inf



@contextlib.asynccontextmanager
async def positioned_vehicle(clock: ScaledClock | None = None) -> AsyncIterator[tuple[Any, Any]]:
    """A scripted vehicle (sysid 1) and its proxy, once the proxy holds its first position."""
    port = free_udp_port()
    endpoints = [VehicleEndpoint(f"udpin://127.0.0.1:{port}", 1)]
    options = {} if clock is None else {"clock": clock}
    async with vehicle_group() as vs, open_vehicles(endpoints, **options) as proxies:
        v = await start_vehicle(1, gcs_port=port)
        vs.append(v)
        proxy = proxies[1]
        v.send(v.heartbeat_msg())
        await proxy.wait_heartbeat(timeout_s=5.0)
        v.send(v.position_msg())
        await proxy.wait_until(lambda t: t.position is not None, 5.0, "first position")
        yield v, proxy

async def test_non_finite_and_out_of_range_values_are_refused_and_counted() -> None:
    async with positioned_vehicle(ScaledClock(5.0)) as (v, proxy):
        good = proxy.telemetry.position
        bad_positions = [(NAN, 0.0, -1.0), (0.0, INF, -1.0), (2 * MAX_ABS_POSITION_M, 0.0, -1.0)]
        for position in bad_positions:
            v.position_ned = position
            v.send(v.position_msg())
        v.position_ned, v.velocity_ned = (1.0, 2.0, -3.0), (0.0, -INF, 0.0)
        v.send(v.position_msg())
        v.velocity_ned = (2 * MAX_ABS_SPEED_M_S, 0.0, 0.0)
        v.send(v.position_msg())
        v.send(mavlink.MAVLink_attitude_message(0, NAN, 0.0, 0.0, 0.0, 0.0, 0.0))
        await eventually(lambda: proxy.telemetry.link.rejected_values == 6)
        assert proxy.telemetry.position is good  # the last good one, aging
        assert proxy.telemetry.attitude is None
        v.position_ned, v.velocity_ned = (1.25, 2.5, -3.0), (0.5, 0.0, 0.0)  # within reach
        v.send(v.position_msg())
        v.send(mavlink.MAVLink_attitude_message(0, 0.1, -0.1, 3.0, 0.0, 0.0, 0.2))
        await eventually(lambda: proxy.telemetry.attitude is not None)
        position = proxy.telemetry.position
        assert position is not None and position.position_enu == (2.5, 1.25, 3.0)  # NED -> ENU
        assert proxy.telemetry.link.rejected_values == 6
        # NaN body rates mean "not reported" (nothing steers on them): stored, not refused.
        v.send(mavlink.MAVLink_attitude_message(0, 0.2, 0.0, 1.0, NAN, NAN, NAN))
        await eventually(lambda: proxy.telemetry.attitude is not None
                         and math.isnan(proxy.telemetry.attitude.rates_rad_s[0]))  # fmt: skip
        assert proxy.telemetry.link.rejected_values == 6


async def test_a_position_jump_no_vehicle_can_make_is_refused_until_it_persists() -> None:
    async with positioned_vehicle() as (v, proxy):
        good = proxy.telemetry.position
        # Frames sent back to back (vehicle time 0 in all): 30 m away is out of reach (at
        # 50 m/s for the arrival times between them, under half a second even when busy).
        v.position_ned = (31.0, 2.0, -3.0)
        for n in range(1, REANCHOR_SAMPLES):
            v.send(v.position_msg())
            await eventually(lambda n=n: proxy.telemetry.link.implausible_jumps == n)  # type: ignore[misc]
            assert proxy.telemetry.position is good
        # It persists: an estimator reset, taken as the new estimate (with a warning).
        v.send(v.position_msg())
        await eventually(lambda: proxy.telemetry.position is not good)
        position = proxy.telemetry.position
        assert position is not None and position.position_enu == (2.0, 31.0, 3.0)
        assert proxy.telemetry.link.implausible_jumps == REANCHOR_SAMPLES - 1
