"""The corner cases of issue 11 that MAVProxy and QGroundControl hit: parameters that do not
exist, STATUSTEXT longer than 50 characters, MAVProxy's `velocity` type_mask (bit 512), and
MAVFTP answered at once for every opcode."""

from __future__ import annotations

import struct
from typing import Any

import pytest
from mission_client import item, upload
from pymavlink.dialects.v20 import common

from sitl.mavlink import ftp
from sitl.mavlink.statustext import StatusTextWriter

QUAD = [{"kind": "quad"}]


async def test_parameters_that_do_not_exist_get_px4s_answers(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        count = sim.autopilots[0].params.count
        mark = len(client.messages)
        client.send(common.MAVLink_param_request_read_message(1, 1, b"", count + 5))
        note = await client.wait_for("STATUSTEXT", since=mark)
        assert (note.text, note.severity) == (f"[pm] unknown param ID: {count + 5}",
                                              common.MAV_SEVERITY_INFO)
        mark = len(client.messages)
        client.send(common.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, 9))
        note = await client.wait_for("STATUSTEXT", since=mark)
        assert note.text == "[pm] unknown param: NO_SUCH_PARAM"
        mark = len(client.messages)
        client.send(common.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
        await sitl.sim_sleep(sim, 1.0)  # PX4 answers a read of an unknown name with silence
        assert [m.get_type() for m in client.messages[mark:]
                if m.get_type() in ("PARAM_VALUE", "STATUSTEXT")] == []


def test_statustext_chunks_carry_an_id_and_their_sequence() -> None:
    writer = StatusTextWriter()
    assert [(m.id, m.chunk_seq) for m in writer.messages(6, "short")] == [(0, 0)]  # type: ignore[attr-defined]
    text = "x" * 120
    chunks = writer.messages(4, text)
    assert [(m.id, m.chunk_seq) for m in chunks] == [(1, 0), (1, 1), (1, 2)]  # type: ignore[attr-defined]
    assert "".join(m.text for m in chunks) == text  # type: ignore[attr-defined]
    exact = writer.messages(4, "y" * 100)  # fills its chunks: an empty one ends it
    assert [(m.id, m.chunk_seq, len(m.text)) for m in exact] == [  # type: ignore[attr-defined]
        (2, 0, 50), (2, 1, 50), (2, 2, 0)]


async def test_long_statustext_arrives_whole_in_chunks(sitl: Any) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        fence_item = item(sim, 0, 1, 1, 0, command=common.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                          params=(5, 0, 0, 0))
        mark = len(client.messages)
        ack, _ = await upload(client, [fence_item])  # a fence item in a mission: refused
        assert ack.type == common.MAV_MISSION_ERROR
        chunks = [m for m in client.messages[mark:] if m.get_type() == "STATUSTEXT" and m.id]
        assert len(chunks) >= 2 and len({m.id for m in chunks}) == 1
        assert [m.chunk_seq for m in chunks] == list(range(len(chunks)))
        whole = "".join(m.text for m in chunks)
        assert whole == "Mission rejected: item 0: command 5003 does not belong in a mission"


async def test_mavproxy_velocity_mask_with_bit_512_is_flown(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "rover"}]) as (sim, client):
        await client.wait_for("HEARTBEAT")
        velocity = common.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, common.MAV_FRAME_LOCAL_NED, 0xFC7, 0, 0, 0, 0.3, 0, 0, 0, 0, 0, 0, 0)

        def stream() -> None:
            client.heartbeat()
            client.send(velocity)

        async with sitl.periodic(stream, sim, 10.0):
            await sitl.sim_sleep(sim, 0.5)
            assert await client.command(1, common.MAV_CMD_DO_SET_MODE, 1, 6, 0) == 0
            assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            await sitl.sim_sleep(sim, 3.0)
        counters = sim.endpoints[0].counters
        assert counters.setpoints > 20 and counters.bad_setpoints == 0
        assert sim.autopilots[0].snapshot().position[1] > 0.5  # drove north (NED x)
        # With an acceleration as a force the target is refused, with PX4's words.
        mark = len(client.messages)
        client.send(common.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, common.MAV_FRAME_LOCAL_NED, 0xFFF & ~64, 0, 0, 0, 0, 0, 0,  # afx, force
            1.0, 0, 0, 0, 0))
        note = await client.wait_for("STATUSTEXT", lambda m: "SET_POSITION" in m.text,
                                     since=mark)
        assert note.text == "SET_POSITION_TARGET_LOCAL_NED force not supported"
        assert note.severity == common.MAV_SEVERITY_CRITICAL
        assert counters.bad_setpoints == 1


def _request(opcode: int, seq: int = 7, session: int = 0, data: bytes = b"") -> Any:
    payload = struct.pack("<HBBBBBxI", seq, session, opcode, len(data), 0, 0, 0) + data
    return common.MAVLink_file_transfer_protocol_message(0, 1, 1,
                                                         list(payload.ljust(251, b"\0")))


@pytest.mark.parametrize(("opcode", "reply", "error"), [
    (ftp.OP_RESET_SESSIONS, ftp.OP_ACK, None),
    (ftp.OP_LIST_DIRECTORY, ftp.OP_NAK, ftp.ERR_FILE_NOT_FOUND),
    (ftp.OP_OPEN_FILE_RO, ftp.OP_NAK, ftp.ERR_FILE_NOT_FOUND),
    (ftp.OP_CALC_FILE_CRC32, ftp.OP_NAK, ftp.ERR_FILE_NOT_FOUND),
    (ftp.OP_READ_FILE, ftp.OP_NAK, ftp.ERR_INVALID_SESSION),
    (ftp.OP_BURST_READ_FILE, ftp.OP_NAK, ftp.ERR_INVALID_SESSION),
    (ftp.OP_WRITE_FILE, ftp.OP_NAK, ftp.ERR_INVALID_SESSION),
    (ftp.OP_TERMINATE_SESSION, ftp.OP_NAK, ftp.ERR_INVALID_SESSION),
    (ftp.OP_CREATE_FILE, ftp.OP_NAK, ftp.ERR_FILE_PROTECTED),
    (ftp.OP_OPEN_FILE_WO, ftp.OP_NAK, ftp.ERR_FILE_PROTECTED),
    (ftp.OP_REMOVE_FILE, ftp.OP_NAK, ftp.ERR_FILE_PROTECTED),
    (ftp.OP_CREATE_DIRECTORY, ftp.OP_NAK, ftp.ERR_FILE_PROTECTED),
    (ftp.OP_REMOVE_DIRECTORY, ftp.OP_NAK, ftp.ERR_FILE_PROTECTED),
    (ftp.OP_TRUNCATE_FILE, ftp.OP_NAK, ftp.ERR_FILE_PROTECTED),
    (ftp.OP_RENAME, ftp.OP_NAK, ftp.ERR_FILE_PROTECTED),
    (99, ftp.OP_NAK, ftp.ERR_UNKNOWN_COMMAND),
])
async def test_every_ftp_opcode_is_answered_at_once(sitl: Any, opcode: int, reply: int,
                                                    error: int | None) -> None:
    async with sitl.sim_with_client(QUAD) as (sim, client):
        await client.wait_for("HEARTBEAT")
        t0 = sim.sim_time()
        client.send(_request(opcode, seq=41, session=3, data=b"@PARAM/param.pck"))
        answer = await client.wait_for("FILE_TRANSFER_PROTOCOL")
        assert sim.sim_time() - t0 < 0.05
        seq, session, op, size, req_opcode = struct.unpack_from("<HBBBB", bytes(answer.payload))
        assert (seq, session, op, req_opcode) == (42, 3, reply, opcode)
        assert (answer.target_system, answer.target_component) == (255, 190)
        if error is not None:
            assert size == 1 and answer.payload[12] == error
        # A reply sent back (or reflected) is never answered: no FTP ping-pong.
        client.send(common.MAVLink_file_transfer_protocol_message(0, 1, 1, answer.payload))
        await sitl.sim_sleep(sim, 0.2)
        assert client.count("FILE_TRANSFER_PROTOCOL") == 1
