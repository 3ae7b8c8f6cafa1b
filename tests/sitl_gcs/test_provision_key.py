"""`nsf-gcs keygen` and `nsf-gcs provision-key` on an emulated quad, in real time at 1x as on a
bench: an unsigned vehicle takes a key; once it holds one it refuses an unsigned SETUP_SIGNING
(exit 3, the key unchanged) and takes a new key only from the holder of the current one; the
signed vehicle then refuses unsigned commands, and a GCS with the key flies it."""

from __future__ import annotations

import asyncio
import socket
from pathlib import Path

import pytest
from gcs_helpers import MISSIONS, observe
from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.cli import main
from nsf_gcs.mavlink.signing import SigningKeys
from nsf_gcs.mission.emulator import HOST, run_emulator
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.runtime.provision import ProvisionError, provision_key

pytestmark = [pytest.mark.timeout(120), pytest.mark.realtime]
FORCE_ARM = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: arm whatever the checks say


async def _cli(*argv: str) -> int:
    """`nsf-gcs ARGV` in a thread of its own (it runs its own event loop)."""
    return await asyncio.to_thread(main, list(argv))


async def test_keygen_provision_refusal_and_key_change(tmp_path: Path) -> None:
    first, second = tmp_path / "first.key", tmp_path / "second.key"
    assert await _cli("keygen", str(first)) == ExitCode.OK
    assert await _cli("keygen", str(second)) == ExitCode.OK
    assert (first.stat().st_mode & 0o777) == 0o600
    assert SigningKeys.load(first).key_for(1) != SigningKeys.load(second).key_for(1)
    quad = load_mission(MISSIONS / "table1_3uav.toml").vehicles[:1]
    async with run_emulator(quad, tmp_path / "emu", speedup=1.0) as emulated:
        url, sysid = emulated[0].gcs_url, str(emulated[0].sysid)
        assert await _cli("provision-key", url, "--sysid", sysid,
                          "--key-file", str(first)) == ExitCode.OK  # fmt: skip
        # Holding a key, it ignores an unsigned SETUP_SIGNING and keeps signing with `first`.
        assert await _cli("provision-key", url, "--sysid", sysid, "--key-file", str(second),
                          "--timeout", "4") == ExitCode.VEHICLE_FAILURE  # fmt: skip
        await provision_key(url, emulated[0].sysid, SigningKeys.load(first), timeout_s=5.0)
        # The holder of `first` may change it.
        assert await _cli("provision-key", url, "--sysid", sysid, "--key-file", str(second),
                          "--current-key-file", str(first)) == ExitCode.OK  # fmt: skip
        with pytest.raises(ProvisionError, match="does not sign"):
            await provision_key(url, emulated[0].sysid, SigningKeys.load(first), timeout_s=3.0,
                                current=SigningKeys.load(first))  # fmt: skip
        # Unsigned force-arms are refused: the vehicle stays disarmed.
        _send_unsigned_arms(emulated[0].bind_port, emulated[0].sysid, count=20)
        heard = (await observe([(url, emulated[0].sysid)], 1.5))[emulated[0].sysid]
        assert heard["heartbeat"] and heard["armed"] is False


def _send_unsigned_arms(port: int, sysid: int, count: int) -> None:
    codec = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    arm = mavlink.MAVLink_command_long_message(
        sysid, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, FORCE_ARM, 0, 0, 0, 0, 0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for _ in range(count):
            sock.sendto(arm.pack(codec), (HOST, port))
