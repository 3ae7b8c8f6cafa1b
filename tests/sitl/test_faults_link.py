"""Fault injection observed over real UDP: downlink loss rate, uplink outage window, a vehicle
that dies (falls silent and falls)."""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import common


async def test_downlink_loss_rate_observed_within_tolerance(sitl: Any) -> None:
    vehicles = [{"kind": "quad", "faults": {"downlink": {"loss_rate": 0.3}}}]
    async with sitl.sim_with_client(vehicles, speedup=10.0, seed=3) as (sim, client):
        await client.wait_for("ATTITUDE", within_s=3.0)
        t0, c0 = sim.sim_time(), client.count("ATTITUDE")
        await sitl.sim_sleep(sim, 10.0)
        received = client.count("ATTITUDE") - c0
        expected = 50.0 * (sim.sim_time() - t0)  # ATTITUDE at 50 Hz of sim time
        ratio = received / expected
        assert 0.62 <= ratio <= 0.78, f"received {received} of ~{expected:.0f}"
        link = sim.endpoints[0].downlink.counters
        assert abs(link.lost / link.offered - 0.3) < 0.05


async def test_uplink_outage_window_and_latency(sitl: Any) -> None:
    vehicles = [{"kind": "quad", "faults": {"uplink": {"outages_s": [[2.0, 4.0]],
                                                        "latency_s": 0.05}}}]
    async with sitl.sim_with_client(vehicles, speedup=5.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        await sitl.wait_until(lambda: 2.3 < sim.sim_time() < 3.2, 5.0, "inside the outage")
        client.send(common.MAVLink_ping_message(1, 500, 0, 0))
        await sitl.wait_until(lambda: sim.sim_time() > 4.2, 5.0, "after the outage")
        assert not any(m.get_type() == "PING" and m.seq == 500 for m in client.messages)
        client.send(common.MAVLink_ping_message(1, 501, 0, 0))
        await client.wait_for("PING", lambda m: m.seq == 501, within_s=3.0)
        assert sim.endpoints[0].uplink.counters.outage_dropped >= 1
        assert sim.endpoints[0].uplink.counters.delayed >= 1


async def test_dead_vehicle_stops_sending_and_falls(sitl: Any) -> None:
    vehicles = [{"kind": "quad", "faults": {"death_time_s": 12.0}}]
    async with sitl.sim_with_client(vehicles, speedup=10.0) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await sitl.arm_and_take_off(client, sim)
            assert sim.sim_time() < 11.5, "take-off too slow for this test's death time"
            assert sim.autopilots[0].snapshot().position[2] > 2.0  # hovering before death
            await sitl.wait_until(lambda: sim.endpoints[0].dead, 15.0, "death")
            died_at = sim.sim_time()
            silent_from = len(client.messages)
            # Falling, not landing: from 2.5 m a powered landing (< 1.5 m/s) would still be
            # in the air 1.5 s later; a vehicle without power is on the ground.
            await sitl.wait_until(lambda: sim.sim_time() >= died_at + 1.5, 5.0, "1.5 s")
            assert sim.autopilots[0].snapshot().position[2] < 0.3
            await sitl.sim_sleep(sim, 1.5)
            assert len(client.messages) - silent_from <= 5  # at most frames in flight
            assert not sim.autopilots[0].snapshot().alive
            assert sim.endpoints[0].counters.rx_while_dead > 0  # heartbeats went unheard
