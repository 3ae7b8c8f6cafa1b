"""The command protocol against a scripted vehicle over loopback UDP."""

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import pytest
from scripted_vehicle import (
    IN_PROGRESS_THEN_ACCEPT,
    NO_ANSWER,
    ScriptedVehicle,
    eventually,
    free_udp_port,
    start_vehicle,
)

from nsf_gcs.mavlink import messages
from nsf_gcs.mavlink.decoders import CommandAck, CommandResult, decode
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.commands import (
    CommandChannel,
    CommandDenied,
    CommandTemporarilyRejected,
    CommandTimeout,
    CommandUnsupported,
)
from nsf_gcs.runtime.link import MavlinkLink

# Clock seconds run 5x faster than real ones: the 0.5 s ACK timeout lasts 0.1 s real.
CLOCK = ScaledClock(speedup=5.0)
ARM = messages.arm_disarm(arm=True)


@asynccontextmanager
async def channel_to(sysid: int = 1, compid: int = 1) -> AsyncIterator[
        tuple[CommandChannel, ScriptedVehicle]]:  # fmt: skip
    port = free_udp_port()
    async with MavlinkLink(f"udpin://127.0.0.1:{port}", clock=CLOCK,
                           heartbeat_rate_hz=0) as link:  # fmt: skip
        vehicle = await start_vehicle(sysid, gcs_port=port, compid=compid)
        try:
            channel = CommandChannel(lambda m: link.send(m, sysid), target_system=sysid,
                                     target_component=1, clock=CLOCK, timeout_s=0.5,
                                     retries=3, in_progress_timeout_s=3.0)  # fmt: skip

            def on_message(msg: Any) -> None:
                record = decode(msg)
                if isinstance(record, CommandAck):
                    channel.handle_ack(msg.get_srcSystem(), msg.get_srcComponent(), record)

            link.subscribe(sysid, on_message)
            vehicle.send(vehicle.heartbeat_msg())  # so the listening link learns the route
            await eventually(lambda: link.known_sysids() == [sysid])
            yield channel, vehicle
        finally:
            vehicle.close()


def commands_seen(vehicle: ScriptedVehicle) -> list[tuple[int, int]]:
    return [(m.command, m.confirmation) for m in vehicle.received if m.get_type() == "COMMAND_LONG"]


async def test_accepted_returns_the_ack() -> None:
    async with channel_to() as (channel, vehicle):
        ack = await channel.send(ARM)
        assert (ack.command, ack.result) == (400, CommandResult.ACCEPTED)
        assert commands_seen(vehicle)[0] == (400, 0)
        assert vehicle.armed


@pytest.mark.parametrize(
    ("result", "error"),
    [
        (CommandResult.DENIED, CommandDenied),
        (CommandResult.FAILED, CommandDenied),
        (CommandResult.UNSUPPORTED, CommandUnsupported),
        (CommandResult.TEMPORARILY_REJECTED, CommandTemporarilyRejected),
    ],
)
async def test_refusals_raise_typed_errors(result: int, error: type[CommandDenied]) -> None:
    async with channel_to() as (channel, vehicle):
        vehicle.script[400] = [result]
        with pytest.raises(error, match=r"arm \(MAV_CMD 400\) to sysid 1") as info:
            await channel.send(ARM)
        assert info.value.result == result
        assert len(commands_seen(vehicle)) == 1  # a final answer is never retried


async def test_no_answer_retries_with_confirmation_then_times_out() -> None:
    async with channel_to() as (channel, vehicle):
        vehicle.script[400] = [NO_ANSWER]
        with pytest.raises(CommandTimeout, match="no ACK after 4 attempt") as info:
            await channel.send(ARM)
        assert info.value.attempts == 4
        await eventually(lambda: len(commands_seen(vehicle)) == 4)
        assert commands_seen(vehicle) == [(400, 0), (400, 1), (400, 2), (400, 3)]


async def test_a_lost_first_attempt_is_recovered_by_the_retry() -> None:
    async with channel_to() as (channel, vehicle):
        vehicle.script[400] = [NO_ANSWER, CommandResult.ACCEPTED]
        ack = await channel.send(ARM)
        assert ack.result == CommandResult.ACCEPTED
        assert commands_seen(vehicle) == [(400, 0), (400, 1)]


async def test_in_progress_extends_the_wait_without_resending() -> None:
    async with channel_to() as (channel, vehicle):
        vehicle.script[22] = [IN_PROGRESS_THEN_ACCEPT]
        vehicle.slow_ack_s = 0.3  # real seconds: three times the per-attempt timeout
        ack = await channel.send(messages.nav_takeoff(None))
        assert ack.result == CommandResult.ACCEPTED
        assert commands_seen(vehicle) == [(22, 0)]


async def test_acks_from_another_component_or_for_another_command_do_not_count() -> None:
    async with channel_to() as (channel, vehicle):
        vehicle.script[400] = [NO_ANSWER]

        def wrong_answers(msg: Any) -> None:
            if msg.get_type() == "COMMAND_LONG":
                vehicle.ack(21, 0)  # another command
                other = vehicle.mav.srcComponent
                vehicle.mav.srcComponent = 100  # another component (a camera, say)
                vehicle.ack(400, 0)
                vehicle.mav.srcComponent = other

        vehicle.on_message = wrong_answers
        with pytest.raises(CommandTimeout):
            await channel.send(ARM, retries=1)
        assert channel.ignored_acks >= 4


async def test_one_command_in_flight_per_vehicle() -> None:
    async with channel_to() as (channel, vehicle):
        vehicle.script[400] = [IN_PROGRESS_THEN_ACCEPT]
        vehicle.slow_ack_s = 0.2
        first = asyncio.create_task(channel.send(ARM))
        second = asyncio.create_task(channel.send(messages.nav_land()))
        await eventually(lambda: len(commands_seen(vehicle)) >= 1)
        await asyncio.sleep(0.1)
        assert channel.busy and commands_seen(vehicle) == [(400, 0)]  # land waits its turn
        await asyncio.wait_for(asyncio.gather(first, second), timeout=5.0)
        assert commands_seen(vehicle) == [(400, 0), (21, 0)]


def test_bad_settings_are_rejected() -> None:
    with pytest.raises(ValueError, match=r"retries must be in 0\.\.10"):
        CommandChannel(lambda m: None, target_system=1, clock=CLOCK, retries=11)
    with pytest.raises(ValueError, match=r"timeout_s must be in \(0, 60\]"):
        CommandChannel(lambda m: None, target_system=1, clock=CLOCK, timeout_s=0)
