"""Floods at one vehicle's port are refused at its door, before any parsing: oversized
datagrams at once, a source beyond its budget, many sources beyond their shared budget. The
flooded vehicle's own GCS keeps commanding it, and the other vehicles' telemetry keeps coming
(in lockstep: counted, not timed; and once over real sockets with a flood from another
process, counting positions)."""

from __future__ import annotations

import asyncio
import contextlib
import random
import sys
from collections.abc import AsyncIterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common

from sitl.mavlink.admission import (
    MAX_INBOUND_DATAGRAM_BYTES,
    OTHER_SOURCE_BUDGET,
    OTHER_SOURCES_TOGETHER_BUDGET,
)
from sitl.mavlink.endpoint import PARAM_LIST_MIN_INTERVAL_S

TWO_QUADS = [{"kind": "quad"}, {"kind": "quad"}]
POSITION_HZ = 50.0  # LOCAL_POSITION_NED's default rate
JUNK_BYTES = 1024


def _junk(n: int, size: int, seed: int = 7) -> list[bytes]:
    rng = random.Random(seed)
    return [rng.randbytes(size) for _ in range(n)]


@contextlib.asynccontextmanager
async def _flooding(client: Any, datagrams: list[bytes], per_second: float,
                    tick_s: float = 0.01) -> AsyncIterator[list[int]]:  # fmt: skip
    """Send `datagrams` round-robin at `per_second` (loop time) in the background; yields a
    one-item list holding the number sent so far."""
    sent = [0]
    per_tick = max(1, round(per_second * tick_s))

    async def run() -> None:
        while True:
            for _ in range(per_tick):
                client.send_raw(datagrams[sent[0] % len(datagrams)])
                sent[0] += 1
            await asyncio.sleep(tick_s)

    task = asyncio.create_task(run())
    try:
        yield sent
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


def _bucket_bound(budget: Any, seconds: float, size: int) -> int:
    """Most datagrams of `size` bytes a bucket of `budget` lets through in `seconds`."""
    by_bytes = (budget.bytes_per_s * (budget.burst_s + seconds)) // size
    by_count = budget.datagrams_per_s * (budget.burst_s + seconds)
    return int(min(by_bytes, by_count)) + 1


async def test_a_junk_flood_from_another_port_is_dropped_unparsed_and_the_gcs_keeps_flying(
        sitl: Any) -> None:
    flood_s, rate_b_s = 3.0, 1_000_000.0
    async with sitl.sim_with_client(TWO_QUADS) as (sim, gcs):
        ep = sim.endpoints[0]
        other = sim.vehicles[1]
        async with sitl.mav_client(other.bind_port, bind_port=other.remote_port) as watcher, \
                sitl.periodic(gcs.heartbeat, sim, 2.0):  # fmt: skip
            watcher.heartbeat()
            await sitl.arm_and_take_off(gcs, sim)
            setpoint = common.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, 1, 3527, 0, 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 0)
            async with sitl.periodic(lambda: gcs.send(setpoint), sim, 50.0), \
                    sitl.mav_client(sim.vehicles[0].bind_port) as attacker:  # fmt: skip
                await sitl.sim_sleep(sim, 0.5)
                before = (ep.counters.setpoints, gcs.count("LOCAL_POSITION_NED", 1),
                          watcher.count("LOCAL_POSITION_NED", 2))  # fmt: skip
                async with _flooding(attacker, _junk(16, JUNK_BYTES),
                                     rate_b_s / JUNK_BYTES) as sent:  # fmt: skip
                    t0 = sim.sim_time()
                    await sitl.sim_sleep(sim, flood_s)
                    # The flooded vehicle still answers its GCS.
                    assert await gcs.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148) == 0
                    elapsed = sim.sim_time() - t0
                    flooded = sent[0]
                after = (ep.counters.setpoints, gcs.count("LOCAL_POSITION_NED", 1),
                         watcher.count("LOCAL_POSITION_NED", 2))  # fmt: skip
        nominal = flood_s * POSITION_HZ
        setpoints, own_positions, other_positions = (b - a for a, b in zip(before, after,
                                                                           strict=True))
        assert setpoints >= 0.95 * nominal  # every setpoint of the GCS (50 Hz) got through
        assert own_positions >= 0.95 * nominal and other_positions >= 0.95 * nominal
        c = ep.counters
        dropped = c.over_budget_dropped + c.over_shared_budget_dropped
        admitted = flooded - dropped
        assert flooded >= 0.9 * rate_b_s * flood_s / JUNK_BYTES
        assert 0 < admitted <= _bucket_bound(OTHER_SOURCE_BUDGET, elapsed + 0.1, JUNK_BYTES)
        assert c.handler_errors == 0
        assert sim.autopilots[0].snapshot().armed


async def test_oversized_datagrams_are_refused_without_parsing(sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}]) as (sim, client):
        ep = sim.endpoints[0]
        await client.wait_for("HEARTBEAT", within_s=3.0)
        frame = bytes(common.MAVLink_ping_message(1, 77, 0, 0).pack(client.mav))
        # Valid frames inside: parsed, they would be answered. Refused, nothing is.
        oversized = frame * (MAX_INBOUND_DATAGRAM_BYTES // len(frame) + 1)
        bad_before, rx_before = ep.counters.bad_data, ep.counters.rx_messages
        for _ in range(20):
            client.send_raw(oversized)
            client.send_raw(bytes(60_000))
        await sitl.wait_until(lambda: ep.counters.oversized_dropped == 40, 3.0,
                              "40 oversized datagrams refused")
        client.send_raw(oversized[:MAX_INBOUND_DATAGRAM_BYTES])  # at the limit: parsed
        await client.wait_for("PING", lambda m: m.seq == 77, within_s=3.0)
        assert ep.counters.bad_data - bad_before <= 1  # at most the cut frame at the end
        assert ep.counters.rx_messages - rx_before == MAX_INBOUND_DATAGRAM_BYTES // len(frame)


async def test_many_sources_together_stay_within_their_shared_budget(sitl: Any) -> None:
    """One junk datagram after another from each of 300 ports: every source is within its own
    budget, their sum is not; the vehicle's GCS is outside the shared budget."""
    async with sitl.sim_with_client([{"kind": "quad"}]) as (sim, gcs):
        ep = sim.endpoints[0]
        await gcs.wait_for("HEARTBEAT", within_s=3.0)
        junk = _junk(4, JUNK_BYTES)
        async with contextlib.AsyncExitStack() as stack:
            sources = [await stack.enter_async_context(sitl.mav_client(sim.vehicles[0].bind_port))
                       for _ in range(300)]  # fmt: skip
            t0 = sim.sim_time()
            for round_ in range(4):
                for source in sources:
                    source.send_raw(junk[round_])
                await asyncio.sleep(0.01)
            assert await gcs.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148) == 0
            elapsed = sim.sim_time() - t0
        c = ep.counters
        admitted = 4 * len(sources) - c.over_budget_dropped - c.over_shared_budget_dropped
        assert c.over_budget_dropped == 0
        assert admitted <= _bucket_bound(OTHER_SOURCES_TOGETHER_BUDGET, elapsed, JUNK_BYTES)
        assert c.over_shared_budget_dropped >= 4 * len(sources) - admitted > 0


_FLOODER = """
import socket, sys, time
port, rate, seconds = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
data = bytes(range(256)) * 234  # 59 904 bytes
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
start = time.monotonic()
sent = 0
while (elapsed := time.monotonic() - start) < seconds:
    while sent < rate * elapsed:
        sock.sendto(data, ("127.0.0.1", port))
        sent += len(data)
    time.sleep(0.002)
"""


@pytest.mark.realtime  # a flood from another process over real sockets, on the wall clock
async def test_an_oversized_flood_at_one_vehicle_does_not_stop_the_others_telemetry(
        sitl: Any) -> None:
    """30 MB/s of 60 kB datagrams: parsing them took ~2.5 s a second, and every vehicle's
    telemetry stopped. Counted, not timed: at least half of the nominal positions arrive."""
    window_s = 3.0
    async with sitl.sim_with_client(TWO_QUADS, speedup=1.0) as (sim, gcs):
        ep = sim.endpoints[0]
        other = sim.vehicles[1]
        async with sitl.mav_client(other.bind_port, bind_port=other.remote_port) as watcher:
            watcher.heartbeat()
            gcs.heartbeat()
            await watcher.wait_for("LOCAL_POSITION_NED", within_s=5.0)
            flooder = await asyncio.create_subprocess_exec(
                sys.executable, "-c", _FLOODER, str(sim.vehicles[0].bind_port), "30e6",
                str(window_s + 10.0))
            try:
                await sitl.wait_until(lambda: ep.counters.oversized_dropped > 0, 10.0,
                                      "the flood arriving")
                before = (gcs.count("LOCAL_POSITION_NED", 1),
                          watcher.count("LOCAL_POSITION_NED", 2))
                drops_before = ep.counters.oversized_dropped
                t0 = sim.sim_time()
                await sitl.sim_sleep(sim, window_s)
                assert await gcs.command(1, common.MAV_CMD_REQUEST_MESSAGE, 148) == 0
                elapsed = sim.sim_time() - t0
                after = (gcs.count("LOCAL_POSITION_NED", 1),
                         watcher.count("LOCAL_POSITION_NED", 2))
                drops = ep.counters.oversized_dropped - drops_before
            finally:
                flooder.kill()
                async with asyncio.timeout(10.0):
                    await flooder.wait()
    nominal = POSITION_HZ * elapsed
    assert after[0] - before[0] >= 0.5 * nominal, "the flooded vehicle's own telemetry"
    assert after[1] - before[1] >= 0.5 * nominal, "the other vehicle's telemetry"
    assert drops >= 100  # the flood was on: ~500 datagrams a second


async def test_parameter_list_requests_in_a_burst_get_one_list_not_one_each(sitl: Any) -> None:
    """PARAM_REQUEST_LIST turns 14 bytes into a whole list: answered at most every
    PARAM_LIST_MIN_INTERVAL_S, so a stream of requests is not amplified."""
    async with sitl.sim_with_client([{"kind": "quad"}]) as (sim, client):
        ep = sim.endpoints[0]
        await client.wait_for("HEARTBEAT", within_s=3.0)
        request = common.MAVLink_param_request_list_message(1, 1)
        client.send(request)
        first = await client.wait_for("PARAM_VALUE", within_s=2.0)
        per_list = first.param_count + 1  # _HASH_CHECK first, then every parameter
        t0 = sim.sim_time()
        for _ in range(100):  # 100 requests a sim second for one second
            client.send(request)
            await asyncio.sleep(0.01)
        elapsed = sim.sim_time() - t0
        await sitl.sim_sleep(sim, PARAM_LIST_MIN_INTERVAL_S)
        lists = client.count("PARAM_VALUE") / per_list
        assert lists <= 1 + elapsed / PARAM_LIST_MIN_INTERVAL_S + 1
        assert ep.counters.param_lists_ignored >= 100 - elapsed / PARAM_LIST_MIN_INTERVAL_S - 1
        before = client.count("PARAM_VALUE")
        client.send(request)  # after a quiet interval: answered in full
        await sitl.wait_until(lambda: client.count("PARAM_VALUE") - before == per_list,
                              3.0, "a whole parameter list")
