"""Table 1 with an attacker on the network (lockstep): a MAVLink endpoint of its own beside the
emulator's vehicles, sending to the GCS's ports the frames the issue's campaign forged. Only the
vehicle speaks for its sysid: forged positions and forged "landed, disarmed" states are
dropped and counted, an early heartbeat does not capture a route, and a rival address that
keeps vouching for a vehicle makes the formations hold until it stops."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gcs_helpers import fly_lockstep, mission_text, write_mission
from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mission.emulator import HOST, PX4_REMOTE_PORT
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.runner.context import FlightPhase
from nsf_gcs.mission.runner.flight_runner import FlightRunner

PX4, QUADROTOR = mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_TYPE_QUADROTOR
OFFBOARD_ARMED = (6 << 16, 1 | 128)  # PX4 custom_mode of OFFBOARD, base_mode armed + custom
NAN_FROM_S = 30.0  # sim s: Table 1 is tracking then


class Attacker(asyncio.DatagramProtocol):
    """Sends frames as `sysid` from its own address to the GCS's port for that vehicle."""

    def __init__(self, sysid: int) -> None:
        self.codec = mavlink.MAVLink(None, sysid, 1)
        self.transport: asyncio.DatagramTransport | None = None
        self.commands_received = 0  # commands and setpoints the GCS sent the attacker
        self.gcs = (HOST, PX4_REMOTE_PORT + sysid - 1)
        self._parser = mavlink.MAVLink(None, 0, 0)
        self._parser.robust_parsing = True

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: Any) -> None:
        for msg in self._parser.parse_buffer(data) or []:
            if msg.get_type() in ("COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED"):
                self.commands_received += 1

    def send(self, msg: Any) -> None:
        assert self.transport is not None
        self.transport.sendto(msg.pack(self.codec), self.gcs)
        self.codec.seq = (self.codec.seq + 1) & 0xFF

    def heartbeat(self, custom_mode: int = OFFBOARD_ARMED[0], base_mode: int = 129) -> Any:
        return mavlink.MAVLink_heartbeat_message(QUADROTOR, PX4, base_mode, custom_mode, 4, 3)


async def attacker(sysid: int) -> Attacker:
    loop = asyncio.get_running_loop()
    _, protocol = await loop.create_datagram_endpoint(lambda: Attacker(sysid),
                                                      local_addr=(HOST, 0))  # fmt: skip
    return protocol


async def every(period_s: float, action: Callable[[], None], until: Callable[[], bool]) -> None:
    while not until():
        action()
        await asyncio.sleep(period_s)


async def fly_with(tmp_path: Path, attack: Callable[[FlightRunner], Any]) -> dict[str, Any]:
    """Fly Table 1 in lockstep with `attack(runner)` started once the links are open; returns
    the summary (the attack is cancelled when the flight ends)."""
    mission = write_mission(tmp_path, mission_text("table1_3uav"))
    tasks: list[asyncio.Task[Any]] = []

    def start(runner: FlightRunner) -> None:
        tasks.append(asyncio.get_running_loop().create_task(attack(runner)))

    try:
        outcome = await fly_lockstep([mission], tmp_path / "out", on_runner=start)
    finally:
        for task in tasks:
            task.cancel()
    summary: dict[str, Any] = json.loads((tmp_path / "out" / "summary.json").read_text())
    summary["outcome"] = outcome
    return summary


async def test_forged_positions_from_another_address_are_dropped(tmp_path: Path) -> None:
    forger = await attacker(1)
    done = False

    async def attack(_: FlightRunner) -> None:
        position = mavlink.MAVLink_local_position_ned_message
        await every(0.02, lambda: forger.send(position(0, 3.0, 1.5, -2.0, 0.0, 0.0, 0.0)),
                    lambda: done)  # 3 m north of uav1's start, 50 Hz, the whole flight

    summary = await fly_with(tmp_path, attack)
    done = True
    assert summary["outcome"].code is ExitCode.OK, summary["outcome"].reason
    link = summary["links"]["1"]
    assert link["forged"] > 1000 and link["lost"] == 0 and link["route"] == "settled"
    assert summary["network"]["forged_frames"] == link["forged"]
    assert summary["holds"] == 0
    assert forger.commands_received == 0


async def test_forged_landed_and_disarmed_do_not_end_the_landing(tmp_path: Path) -> None:
    forger = await attacker(2)
    on_ground = mavlink.MAV_LANDED_STATE_ON_GROUND

    async def attack(runner: FlightRunner) -> None:
        while runner.ctx.phase is not FlightPhase.LAND:
            # Landed states all flight (no heartbeat: nothing vouches, nothing holds).
            forger.send(mavlink.MAVLink_extended_sys_state_message(0, on_ground))
            await asyncio.sleep(0.1)
        while True:  # through the landing: "disarmed, on the ground" heartbeats too
            forger.send(forger.heartbeat(custom_mode=0, base_mode=1))
            forger.send(mavlink.MAVLink_extended_sys_state_message(0, on_ground))
            await asyncio.sleep(0.05)

    summary = await fly_with(tmp_path, attack)
    assert summary["outcome"].code is ExitCode.OK, summary["outcome"].reason
    events = {e["message"]: e["t_clock"] for e in summary["events"]}
    landed_at, reference_done_at = events["landed and disarmed"], events["reference completed"]
    # From about 2 m at the land speed: seconds, not the 0.01 s a believed forgery took.
    assert landed_at - reference_done_at > 2.0, (reference_done_at, landed_at)
    link = summary["links"]["2"]
    assert link["forged"] > 100 and link["route_conflicts"] >= 1


async def test_an_early_heartbeat_does_not_capture_the_route(tmp_path: Path) -> None:
    hijacker = await attacker(1)

    async def attack(_: FlightRunner) -> None:
        hijacker.send(hijacker.heartbeat())  # as the links open, once

    summary = await fly_with(tmp_path, attack)
    assert summary["outcome"].code is ExitCode.OK, summary["outcome"].reason
    assert summary["links"]["1"]["route_conflicts"] == 1  # contested, then the vehicle's
    assert summary["links"]["1"]["route"] == "settled"
    assert hijacker.commands_received == 0


async def test_an_attacker_that_speaks_first_and_twice_gets_nothing_armed(tmp_path: Path) -> None:
    """Two heartbeats before the vehicle's first settle the attacker's route (a listening link
    trusts the first address that proves itself); the vehicle's own heartbeats then make a
    route conflict, and nothing is armed: the refusal names both addresses."""
    hijacker = await attacker(1)

    async def attack(_: FlightRunner) -> None:
        hijacker.send(hijacker.heartbeat())
        hijacker.send(hijacker.heartbeat())

    summary = await fly_with(tmp_path, attack)
    outcome = summary["outcome"]
    assert outcome.code is ExitCode.VEHICLE_FAILURE, outcome.reason
    assert "keeps vouching for sysid 1" in outcome.reason, outcome.reason
    assert str(hijacker.transport.get_extra_info("sockname")[1]) in outcome.reason
    assert "armed" not in [e["message"] for e in summary["events"]]
    assert hijacker.commands_received == 0


async def test_a_rival_that_keeps_vouching_holds_the_formation_until_it_stops(
        tmp_path: Path) -> None:  # fmt: skip
    rival = await attacker(3)

    async def attack(runner: FlightRunner) -> None:
        await every(0.1, lambda: None, lambda: runner.ctx.phase is FlightPhase.TRACK)
        await asyncio.sleep(5.0)
        for _ in range(4):  # four heartbeats at 1 Hz, then silence
            rival.send(rival.heartbeat())
            await asyncio.sleep(1.0)

    summary = await fly_with(tmp_path, attack)
    kinds = [e.get("event") for e in summary["events"]]
    assert "route_conflict" in kinds
    assert summary["holds"] == 1 and summary["hold_time_s"] > 3.0
    assert any(e["message"].startswith("resumed after holding") for e in summary["events"])
    assert summary["outcome"].code in (ExitCode.OK, ExitCode.CRITERIA), summary["outcome"].reason
    assert summary["links"]["3"]["route_conflicts"] == 1


async def test_a_nan_position_stream_does_not_stop_the_loop(tmp_path: Path) -> None:
    """Vehicle 1's estimator fails for 1.5 s of the tracking: 50 Hz of positions with x = NaN
    from its own route. Each is dropped and counted, never reaches the controller; the
    formation holds while the position is stale and flies on once it is back."""
    mission = write_mission(tmp_path, mission_text("table1_3uav"))
    faults = {0: {"nan_position_s": [(NAN_FROM_S, NAN_FROM_S + 1.5)]}}
    outcome = await fly_lockstep([mission], tmp_path / "out", faults=faults)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert outcome.code is ExitCode.OK, outcome.reason
    first = summary["links"]["1"]
    assert first["rejected_values"] >= 50, first
    assert summary["holds"] >= 1 and summary["hold_time_s"] > 1.0, summary
