"""Signed vehicles (lockstep): Table 1 flies with the right keys; a missing key, a wrong key
and a key for an unsigned vehicle are refused before anything arms, each by name (exit 2); a
signed GCS command replayed later by someone else is refused by the vehicle."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

from gcs_helpers import fly_lockstep, mission_text, write_mission
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink.signing import SigningKeys
from nsf_gcs.mavlink.tlog import TlogWriter
from nsf_gcs.mission.emulator import HOST, PX4_BIND_PORT, run_emulator_in_loop
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.vehicle import VehicleEndpoint, open_vehicles

KEYS = SigningKeys(bytes(range(32)))
OTHER = SigningKeys(bytes(range(1, 33)))


async def fly(tmp_path: Path, signing: SigningKeys | None,
              emulator_signing: SigningKeys | None) -> tuple[Any, dict[str, Any]]:  # fmt: skip
    mission = write_mission(tmp_path, mission_text("table1_3uav"))
    outcome = await fly_lockstep([mission], tmp_path / "out", signing=signing,
                                 emulator_signing=emulator_signing)  # fmt: skip
    return outcome, json.loads((tmp_path / "out" / "summary.json").read_text())


async def test_table1_on_signed_vehicles(tmp_path: Path) -> None:
    outcome, summary = await fly(tmp_path, KEYS, None)
    assert outcome.code is ExitCode.OK, outcome.reason
    for link in summary["links"].values():
        assert link["signs"] and (link["unsigned_refused"], link["bad_signature"],
                                  link["replayed"]) == (0, 0, 0)  # fmt: skip
    # The key is in no results file.
    for path in (tmp_path / "out").rglob("*"):
        if path.is_file() and path.suffix != ".tlog":
            assert bytes(range(32)).hex() not in path.read_text(errors="replace"), path


async def test_signed_vehicles_without_a_key_are_not_armed(tmp_path: Path) -> None:
    outcome, summary = await fly(tmp_path, None, KEYS)
    assert outcome.code is ExitCode.BAD_CONFIG, outcome.reason
    assert "signs its frames and the GCS has no key" in outcome.reason
    assert "armed" not in [e["message"] for e in summary.get("events", [])]


async def test_a_wrong_key_is_named(tmp_path: Path) -> None:
    outcome, _ = await fly(tmp_path, OTHER, KEYS)
    assert outcome.code is ExitCode.BAD_CONFIG, outcome.reason
    assert "failed the signature check" in outcome.reason


async def test_a_key_for_unsigned_vehicles_is_named(tmp_path: Path) -> None:
    outcome, _ = await fly(tmp_path, KEYS, SigningKeys(by_sysid={99: bytes(32)}))
    assert outcome.code is ExitCode.BAD_CONFIG, outcome.reason
    assert "does not sign its frames" in outcome.reason


class Replayer(asyncio.DatagramProtocol):
    def __init__(self) -> None:
        self.transport: asyncio.DatagramTransport | None = None
        self.replies = 0

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.replies += 1


async def test_a_replayed_gcs_command_is_refused_by_the_vehicle(tmp_path: Path) -> None:
    mission = write_mission(tmp_path, mission_text("table1_3uav"))
    tlog_path = tmp_path / "gcs.tlog"
    async with run_emulator_in_loop(mission.vehicles, tmp_path / "emu",
                                    signing=KEYS) as emulated:  # fmt: skip
        endpoint = VehicleEndpoint(emulated[0].gcs_url, 1)
        with TlogWriter(tlog_path) as tlog:
            async with open_vehicles([endpoint], clock=ScaledClock(1.0), tlog=tlog,
                                     signing=KEYS) as proxies:  # fmt: skip
                v = proxies[1]
                await v.wait_until(lambda t: t.link.route.allows_arming, 10.0, "route")
                await v.wait_until(lambda t: t.home_alt_amsl_m is not None, 10.0, "home")
                await v.arm()
                await v.disarm()
                await v.wait_until(lambda t: not t.armed, 5.0, "disarmed")
        # The GCS's signed ARM, as it went out, sent again from another address.
        log = mavutil.mavlink_connection(str(tlog_path))
        arm = None
        while (m := log.recv_match(type="COMMAND_LONG")) is not None:
            if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and m.param1 == 1.0:
                arm = bytes(m.get_msgbuf())
                break
        assert arm is not None and arm[2] & mavlink.MAVLINK_IFLAG_SIGNED
        loop = asyncio.get_running_loop()
        transport, replayer = await loop.create_datagram_endpoint(Replayer,
                                                                  local_addr=(HOST, 0))
        try:
            async with open_vehicles([endpoint], clock=ScaledClock(1.0),
                                     signing=KEYS) as proxies:  # fmt: skip
                v = proxies[1]
                await v.wait_until(lambda t: t.heartbeat is not None, 10.0, "heartbeat")
                for _ in range(5):
                    transport.sendto(arm, (HOST, PX4_BIND_PORT))
                    await asyncio.sleep(0.5)
                assert not v.telemetry.armed
        finally:
            transport.close()
        assert replayer.replies == 0  # no ACK: refused without a word, as the spec says
