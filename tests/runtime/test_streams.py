"""Stream-rate requests (runtime.streams) over loopback UDP to a scripted vehicle: the request's
content, its retries, and that a refusing or mute vehicle is reported, never raised."""

from typing import Any

from scripted_vehicle import NO_ANSWER, ScriptedVehicle, free_udp_port, start_vehicle, vehicle_group

from nsf_gcs.mavlink.decoders import MSG_ATTITUDE, MSG_GLOBAL_POSITION_INT, CommandResult
from nsf_gcs.mavlink.messages import MAV_CMD_SET_MESSAGE_INTERVAL
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.streams import (
    REQUEST_RETRIES,
    StreamRequesting,
    request_streams,
    stream_rates,
)
from nsf_gcs.runtime.vehicle import VehicleEndpoint, VehicleProxy, open_vehicles

SPEEDUP = 20.0


def interval_requests(v: ScriptedVehicle) -> list[Any]:
    return [m for m in v.received
            if m.get_type() == "COMMAND_LONG" and m.command == MAV_CMD_SET_MESSAGE_INTERVAL]


async def _requests_to(script: list[int]) -> tuple[list[str], list[Any], VehicleProxy]:
    port = free_udp_port()
    async with vehicle_group() as vs, open_vehicles(
        [VehicleEndpoint(f"udpin://127.0.0.1:{port}", 5)], clock=ScaledClock(speedup=SPEEDUP)
    ) as proxies:  # fmt: skip
        v = await start_vehicle(5, gcs_port=port)
        vs.append(v)
        v.script[MAV_CMD_SET_MESSAGE_INTERVAL] = script
        v.start_stream(rate_hz=20.0)
        proxy = proxies[5]
        await proxy.wait_heartbeat(timeout_s=10.0)
        refused = (await request_streams(proxy, stream_rates(manual_setpoints=False))).refused
        return refused, interval_requests(v), proxy


def test_rates_keep_attitude_for_manual_setpoints() -> None:
    assert set(stream_rates(manual_setpoints=False)) == {MSG_ATTITUDE, MSG_GLOBAL_POSITION_INT}
    assert set(stream_rates(manual_setpoints=True)) == {MSG_GLOBAL_POSITION_INT}


async def test_accepted_requests_name_each_stream_and_its_interval() -> None:
    refused, sent, proxy = await _requests_to([CommandResult.ACCEPTED])
    assert isinstance(proxy, StreamRequesting)
    assert refused == []
    assert [(m.param1, m.param2) for m in sent] == [
        (float(MSG_GLOBAL_POSITION_INT), 200_000.0), (float(MSG_ATTITUDE), 100_000.0)]


async def test_a_lost_request_is_sent_again() -> None:
    refused, sent, _ = await _requests_to([NO_ANSWER, CommandResult.ACCEPTED])
    assert refused == []
    assert [m.confirmation for m in sent] == [0, 1, 0, 1]


async def test_a_refusing_vehicle_is_reported_not_raised() -> None:
    refused, sent, _ = await _requests_to([CommandResult.UNSUPPORTED])
    assert len(sent) == 2  # a final answer: no retry
    assert len(refused) == 2
    assert refused[0].startswith("GLOBAL_POSITION_INT at 5 Hz") and "UNSUPPORTED" in refused[0]
    assert refused[1].startswith("ATTITUDE at 10 Hz")


async def test_a_mute_vehicle_costs_bounded_attempts_then_is_reported() -> None:
    refused, sent, _ = await _requests_to([NO_ANSWER])
    assert len(sent) == 2 * (1 + REQUEST_RETRIES)
    assert len(refused) == 2 and all("no ACK" in r for r in refused)
