"""Data-aligned control ticks over real UDP: the last vehicle's fresh position triggers the
tick, a silent vehicle costs the others only the deadline, and the reference follows the
tick's actual time. Timing bounds are generous (the benchmark measures speed)."""

import asyncio
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError
from scripted_vehicle import (
    ScriptedVehicle,
    eventually,
    free_udp_port,
    start_vehicle,
    vehicle_group,
)

from nsf_gcs.mavlink.decoders import LocalPosition
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.model import RuntimeConfig
from nsf_gcs.mission.setup import build_controller, prepare_mission
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.control_loop import (
    ControlLoop,
    FormationSlot,
    ReferenceTable,
    SlotPhase,
    TickAlignment,
    TickSample,
)
from nsf_gcs.runtime.supervisor import SafetyLimits, SafetySupervisor
from nsf_gcs.runtime.telemetry import VehicleTelemetry
from nsf_gcs.runtime.vehicle import VehicleEndpoint, VehicleProxy, open_vehicles

MISSION = Path(__file__).resolve().parents[2] / "configs" / "missions" / "table1_3uav.toml"
RATE_HZ = 2.0  # a long period (0.5 s) keeps "triggered" and "deadline" far apart in time
PERIOD = 1.0 / RATE_HZ


def _limits() -> SafetyLimits:
    # Wide limits: this is about timing, not safety (a silent vehicle must not be declared lost).
    return SafetyLimits(telemetry_timeout_s=30.0, setpoint_max_age_s=30.0, min_altitude_m=-1e3,
                        abort_altitude_m=-1e3, min_separation_m=0.0,
                        abort_separation_m=0.0, speed_margin=5.0,
                        geofence_min_m=(-1e4, -1e4, -1e3), geofence_max_m=(1e4, 1e4, 1e3))


def _track_slot(proxies: list[VehicleProxy]) -> FormationSlot:
    mission = load_mission(MISSION)
    table = ReferenceTable.build(prepare_mission(mission).reference, 60.0, PERIOD)
    slot = FormationSlot("f", proxies, mission.ground, build_controller(mission), table)
    slot.phase = SlotPhase.TRACK
    return slot


async def _send_position(vehicle: ScriptedVehicle, ned: tuple[float, float, float]) -> None:
    vehicle.position_ned = ned
    vehicle.send(vehicle.heartbeat_msg())
    vehicle.send(vehicle.position_msg())


async def test_last_arrival_triggers_the_tick_and_a_silent_vehicle_only_costs_the_deadline(
) -> None:  # fmt: skip
    port = free_udp_port()
    clock = ScaledClock(1.0)
    endpoints = [VehicleEndpoint(f"udpin://127.0.0.1:{port}", s) for s in (1, 2, 3)]
    async with vehicle_group() as vs, open_vehicles(endpoints, clock=clock) as proxies:
        for s in (1, 2, 3):
            vs.append(await start_vehicle(s, gcs_port=port))
        vs[0].position_ned, vs[1].position_ned = (0.0, 0.0, -2.0), (0.0, 3.0, -2.0)
        vs[0].start_stream(rate_hz=50.0)  # R1, R2 stream; R3 speaks only when told
        vs[1].start_stream(rate_hz=50.0)
        await _send_position(vs[2], (3.0, 1.0, -2.0))
        for p in proxies.values():
            await p.wait_until(lambda t: t.position is not None, 10.0, "first position")
        samples: list[TickSample] = []
        loop = ControlLoop(clock, [_track_slot([proxies[s] for s in (1, 2, 3)])],
                           SafetySupervisor(_limits()), rate_hz=RATE_HZ,
                           on_sample=samples.append)  # fmt: skip
        assert loop.alignment is TickAlignment.DATA  # the default
        stop = asyncio.Event()
        sent_at: list[tuple[float, float]] = []  # (clock time, R3's north) per send
        async with asyncio.TaskGroup() as tg:
            tg.create_task(loop.run(stop))
            await eventually(lambda: loop.stats.ticks >= 1, 3.0)
            for j in range(5):
                # 1.4 periods apart (never two sends in one window), at drifting phases.
                await asyncio.sleep(1.4 * PERIOD)
                north = 4.0 + j
                sent_at.append((clock.now(), north))
                await _send_position(vs[2], (north, 1.0, -2.0))
            await asyncio.sleep(PERIOD)
            stop.set()
        elapsed = clock.now() - samples[0].t_clock
    assert loop.stats.missed_cycles == 0
    # Windows without R3's position ran at their deadline: R1 and R2 kept being driven.
    assert loop.stats.deadline_ticks >= 2
    assert loop.stats.ticks - loop.stats.deadline_ticks >= len(sent_at)
    assert loop.stats.ticks >= int(elapsed / PERIOD) - 1
    # Each of R3's positions was used by a tick that ran right after it arrived (generous
    # bound: the deadline could be up to half a period later, a grid tick up to a period).
    for t_sent, north in sent_at:
        used = [s for s in samples if s.x[2][1] == pytest.approx(north)]
        assert used, f"R3's position north={north} was never used"
        first = min(used, key=lambda s: s.t_clock)
        assert 0.0 <= first.t_clock - t_sent < 0.2 * PERIOD + 0.1, (t_sent, first.t_clock)
    # The reference runs on the ticks' actual times (not in whole periods).
    t_clock = np.array([s.t_clock for s in samples])
    t_mission = np.array([s.t_mission for s in samples])
    assert t_mission[0] == 0.0  # tracking starts at the reference's start
    assert np.allclose(t_mission, t_clock - t_clock[0], atol=1e-9)
    assert not np.allclose(np.diff(t_clock) % PERIOD, 0.0, atol=1e-3)


async def test_grid_alignment_keeps_whole_periods() -> None:
    port = free_udp_port()
    clock = ScaledClock(4.0)  # sim time: 4 x faster (8 ticks per real second)
    endpoints = [VehicleEndpoint(f"udpin://127.0.0.1:{port}", s) for s in (1, 2, 3)]
    async with vehicle_group() as vs, open_vehicles(endpoints, clock=clock) as proxies:
        for s in (1, 2, 3):
            vs.append(await start_vehicle(s, gcs_port=port))
            vs[-1].position_ned = (0.0, 2.0 * s, -2.0)
            vs[-1].start_stream(rate_hz=50.0)
        for p in proxies.values():
            await p.wait_until(lambda t: t.position is not None, 10.0, "first position")
        samples: list[TickSample] = []
        loop = ControlLoop(clock, [_track_slot([proxies[s] for s in (1, 2, 3)])],
                           SafetySupervisor(_limits()), rate_hz=RATE_HZ, alignment="grid",
                           on_sample=samples.append)  # fmt: skip
        stop = asyncio.Event()
        async with asyncio.TaskGroup() as tg:
            tg.create_task(loop.run(stop))
            await eventually(lambda: len(samples) >= 4, 5.0)
            stop.set()
    assert loop.stats.deadline_ticks == 0
    periods = np.diff([s.t_mission for s in samples]) / PERIOD
    assert np.all(periods >= 1.0 - 1e-9)
    assert np.allclose(periods, np.round(periods), atol=1e-9)  # whole periods only


async def test_position_listener_announces_each_position_and_can_be_removed() -> None:
    port = free_udp_port()
    clock = ScaledClock(1.0)
    async with vehicle_group() as vs, open_vehicles(
            [VehicleEndpoint(f"udpin://127.0.0.1:{port}", 1)], clock=clock) as proxies:
        vs.append(await start_vehicle(1, gcs_port=port))
        tel = proxies[1].telemetry
        seen: list[int] = []
        remove = tel.add_position_listener(lambda: seen.append(tel.position_seq))
        for _ in range(3):
            await _send_position(vs[0], (1.0, 2.0, -3.0))
        await eventually(lambda: len(seen) == 3, 3.0)
        assert seen == [1, 2, 3]  # called after the store: the sequence already counts it
        vs[0].send(vs[0].heartbeat_msg())  # not a position: no call
        remove()
        await _send_position(vs[0], (1.0, 2.0, -3.0))
        await eventually(lambda: tel.position_seq == 4, 3.0)
        assert seen == [1, 2, 3]


def test_listener_may_remove_itself_while_called() -> None:
    tel = VehicleTelemetry()
    calls: list[str] = []
    removers: list[object] = []

    def once() -> None:
        calls.append("once")
        removers[0]()  # type: ignore[operator]

    removers.append(tel.add_position_listener(once))
    tel.add_position_listener(lambda: calls.append("always"))
    record = LocalPosition(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    tel.update(record, 1.0)
    tel.update(record, 2.0)
    assert calls == ["once", "always", "always"]


def test_reference_table_interpolates_between_rows() -> None:
    reference = prepare_mission(load_mission(MISSION)).reference
    dt = 1.0 / 30.0
    table = ReferenceTable.build(reference, 10.0, dt)
    for t in (0.0, 0.01, 1.234, 5.0 + dt / 2, 9.99):
        q, q_dot = table.at(t)
        assert np.allclose(q, reference.q_ref(t), atol=1e-3), t
        assert np.allclose(q_dot, reference.q_ref_dot(t + dt / 2), atol=1e-3), t
    assert np.array_equal(table.at(-1.0)[0], table.q_ref[0])  # clamped to the span
    assert np.array_equal(table.at(1e3)[0], table.q_ref[-1])
    with pytest.raises(ValueError, match="finite"):
        table.at(float("nan"))


def test_bad_alignment_settings_are_refused_with_the_allowed_values() -> None:
    clock = ScaledClock(1.0)
    with pytest.raises(ValueError, match=r"tick alignment must be one of \['data', 'grid'\]"):
        ControlLoop(clock, [], SafetySupervisor(_limits()), alignment="phase")
    with pytest.raises(ValueError, match=r"deadline_fraction must be in \(0, 0.5\]"):
        ControlLoop(clock, [], SafetySupervisor(_limits()), deadline_fraction=0.8)
    assert RuntimeConfig().tick_alignment == "data"
    assert RuntimeConfig(tick_alignment="grid").tick_alignment == "grid"
    with pytest.raises(ValidationError, match="tick_alignment"):
        RuntimeConfig(tick_alignment="fast")  # type: ignore[arg-type]
