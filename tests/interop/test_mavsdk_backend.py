"""The MAVSDK backend (`nsf_gcs.runtime.mavsdk_backend`) against the real emulator over UDP.

Two quads and a rover run in-process at SPEEDUP x real time; the GCS clock runs at the same
rate, so every timeout below is in sim seconds. Checked: telemetry in world ENU against the
emulator's start poses, arm / take-off / offboard velocity and position+velocity / hold / land,
typed errors for refused requests, the stale-stream fallback (MAVSDK re-sends setpoints by
itself; the backend must stop that), and that `VehicleProxy` and `MavsdkVehicle` report the
same telemetry through the same scenario.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import AsyncIterator, Callable, Mapping
from typing import Any

import pytest

from nsf_gcs.mavlink.decoders import LandedState
from nsf_gcs.mavlink.messages import SetpointError
from nsf_gcs.mavlink.modes import ModeIntent, ModeNotAvailable, VehicleClass
from nsf_gcs.mission.emulator import free_port_block
from nsf_gcs.runtime.backend import VehicleBackend
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.commands import (
    CommandDenied,
    CommandTemporarilyRejected,
    CommandUnsupported,
)
from nsf_gcs.runtime.mavsdk_backend import (
    MavsdkVehicle,
    SetpointPath,
    mavsdk_url,
    open_mavsdk_vehicles,
)
from nsf_gcs.runtime.setpoints import ManualSetpoint, PositionSetpoint, VelocitySetpoint
from nsf_gcs.runtime.telemetry import VehicleTelemetry
from nsf_gcs.runtime.vehicle import VehicleEndpoint, VehicleStateError, open_vehicles
from sitl.config import validate_vehicle_set
from sitl.runner import Simulation, run_vehicles

pytestmark = pytest.mark.timeout(90)

SPEEDUP = 4.0
HOST = "127.0.0.1"
STARTS = [(0.0, 0.0, 0.0), (4.0, 0.0, 0.0), (0.0, -4.0, 0.0)]  # ENU [m]
YAWS = [0.0, 0.5, math.pi / 2]  # ENU [rad]
SETPOINT_HZ = 30.0
Backends = Mapping[int, VehicleBackend]


@contextlib.asynccontextmanager
async def emulator(seed: int = 5) -> AsyncIterator[Simulation]:
    base = free_port_block(6)
    config = validate_vehicle_set({
        "vehicles": [
            {"kind": "quad", "position_enu_m": list(STARTS[0]), "yaw_rad": YAWS[0]},
            {"kind": "quad", "position_enu_m": list(STARTS[1]), "yaw_rad": YAWS[1]},
            {"kind": "rover", "profile": "fast_rover", "position_enu_m": list(STARTS[2]),
             "yaw_rad": YAWS[2]},
        ],
        "base_bind_port": base, "base_remote_port": base + 3,
    }, "mavsdk backend test")
    async with run_vehicles(config, speedup=SPEEDUP, seed=seed) as sim:
        yield sim


def endpoints(sim: Simulation) -> list[VehicleEndpoint]:
    return [VehicleEndpoint(f"udpin://{HOST}:{v.remote_port}", v.sysid) for v in sim.vehicles]


Fleet = tuple[Simulation, ScaledClock, dict[int, MavsdkVehicle]]


@contextlib.asynccontextmanager
async def mavsdk_fleet(path: SetpointPath) -> AsyncIterator[Fleet]:
    async with emulator() as sim:
        clock = ScaledClock(SPEEDUP)
        async with open_mavsdk_vehicles(endpoints(sim), clock=clock,
                                        setpoint_path=path) as vehicles:
            await asyncio.gather(*(v.wait_heartbeat(10.0 * SPEEDUP) for v in vehicles.values()))
            yield sim, clock, vehicles


@pytest.fixture
async def fleet() -> AsyncIterator[Fleet]:
    async with mavsdk_fleet(SetpointPath.OFFBOARD) as f:
        yield f


@pytest.fixture
async def direct_fleet() -> AsyncIterator[Fleet]:
    async with mavsdk_fleet(SetpointPath.MAVLINK_DIRECT) as f:
        yield f


@contextlib.asynccontextmanager
async def streaming(vehicle: VehicleBackend, clock: ScaledClock,
                    send: Callable[[VehicleBackend], None]) -> AsyncIterator[None]:
    """Call `send(vehicle)` at SETPOINT_HZ (clock) until the block exits, like the loop does."""
    async def run() -> None:
        while True:
            send(vehicle)
            await clock.sleep(1.0 / SETPOINT_HZ)

    task = asyncio.create_task(run())
    try:
        await clock.sleep(0.3)  # a few setpoints before anything relies on them
        yield
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


def ready(t: VehicleTelemetry) -> bool:
    return (t.position is not None and t.attitude is not None and t.health is not None
            and t.health.armable and t.home is not None and t.battery is not None
            and t.landed_state is LandedState.ON_GROUND)


def horizontal_distance(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


# --- telemetry -------------------------------------------------------------------------------


async def test_telemetry_is_world_enu_at_the_emulators_start_poses(fleet: Any) -> None:
    sim, clock, vehicles = fleet
    assert sorted(vehicles) == [1, 2, 3]
    for i, (sysid, v) in enumerate(sorted(vehicles.items())):
        await v.wait_until(ready, 10.0, "ready")
        t = v.telemetry
        assert isinstance(v, VehicleBackend)
        assert t.position is not None and t.attitude is not None and t.home is not None
        assert t.position.position_enu == pytest.approx(STARTS[i], abs=0.05)
        assert t.position.velocity_enu == pytest.approx((0.0, 0.0, 0.0), abs=0.05)
        assert t.home.position_enu == pytest.approx(STARTS[i], abs=0.05)
        assert t.attitude.yaw_rad == pytest.approx(YAWS[i], abs=0.02)
        assert t.flavour is not None
        expected = VehicleClass.GROUND if sysid == 3 else VehicleClass.AIR
        assert t.flavour.vehicle_class is expected
        assert t.home_alt_amsl_m == pytest.approx(sim.config.origin.alt_m, abs=0.5)
        assert t.health is not None and t.health.gyro_ok and t.health.accel_ok and t.health.gps_ok
        assert t.battery is not None and 0.9 <= t.battery.remaining_frac <= 1.0
        assert t.battery.voltage_v > 10.0
        assert not t.armed
        now = clock.now()
        # Ages behave as with the proxy: fresh streams, the 1 Hz heartbeat within ~1.5 s.
        assert t.age_s("position", now) < 0.5 and t.age_s("heartbeat", now) < 1.6
        assert t.link.received > 0


# --- flying ----------------------------------------------------------------------------------


async def fly_quad(sim: Simulation, clock: ScaledClock, v: MavsdkVehicle,
                   altitude_m: float | None, feedforward: bool) -> None:  # fmt: skip
    await v.wait_until(ready, 10.0, "ready")
    start = v.telemetry.position.position_enu  # type: ignore[union-attr]
    await v.arm()
    await v.wait_until(lambda t: t.armed, 3.0, "armed")
    await v.takeoff(altitude_m)
    target_alt = 2.5 if altitude_m is None else altitude_m  # 2.5 = emulator's MIS_TAKEOFF_ALT

    def up(t: VehicleTelemetry) -> bool:
        return (t.position is not None and t.landed_state is LandedState.IN_AIR
                and abs(t.position.position_enu[2] - target_alt) < 0.15)

    await v.wait_until(up, 20.0, "take-off altitude")
    await v.wait_mode(ModeIntent.HOLD, 10.0)

    # Offboard velocity, world ENU: 1 m/s north.
    async with streaming(v, clock, lambda b: b.send(VelocitySetpoint((0.0, 1.0, 0.0)))):
        await v.set_mode(ModeIntent.OFFBOARD)
        await v.wait_mode(ModeIntent.OFFBOARD, 3.0)
        await clock.sleep(4.0)
        vel = v.telemetry.position.velocity_enu  # type: ignore[union-attr]
        assert vel == pytest.approx((0.0, 1.0, 0.0), abs=0.2)
        assert v.telemetry.attitude is not None
    # Position + velocity: back above the start, 0.5 m higher (the loop's hold setpoint shape).
    here = v.telemetry.position.position_enu  # type: ignore[union-attr]
    goal = (start[0], start[1], here[2] + 0.5)
    def hold_goal(b: VehicleBackend) -> None:
        if feedforward:  # the control loop's shape: position + velocity + acceleration
            b.send(PositionSetpoint(goal, (0, 0, 0), (0, 0, 0)))
        else:
            b.send(PositionSetpoint(goal, (0, 0, 0)))

    async with streaming(v, clock, hold_goal):
        def at_goal(t: VehicleTelemetry) -> bool:
            p = t.position
            return p is not None and horizontal_distance(p.position_enu, goal) < 0.2 and \
                abs(p.position_enu[2] - goal[2]) < 0.2 and math.hypot(*p.velocity_enu) < 0.15

        await v.wait_until(at_goal, 20.0, "position setpoint")
        assert v.telemetry.mode_name == "OFFBOARD"
        assert v.last_setpoint_sent_at is not None
        assert clock.now() - v.last_setpoint_sent_at < 0.3
        await v.set_mode(ModeIntent.HOLD)  # Offboard.stop: ends MAVSDK's re-sending
        await v.wait_mode(ModeIntent.HOLD, 3.0)
    await clock.sleep(2.0)
    pos = v.telemetry.position
    assert pos is not None and math.hypot(*pos.velocity_enu[:2]) < 0.2
    assert horizontal_distance(pos.position_enu, goal) < 0.3
    assert v.stale_stream_stops == 0  # the HOLD was ours, not the watchdog's
    await v.land()
    await v.wait_until(lambda t: t.landed_state is LandedState.ON_GROUND, 30.0, "landed")
    with contextlib.suppress(TimeoutError):
        await v.wait_until(lambda t: not t.armed, 5.0, "auto-disarm")
    if v.telemetry.armed:
        await v.disarm()
    await v.wait_until(lambda t: not t.armed, 3.0, "disarmed")


async def drive_rover(sim: Simulation, clock: ScaledClock, v: MavsdkVehicle) -> None:
    await v.wait_until(ready, 10.0, "ready")
    await v.arm()
    async with streaming(v, clock, lambda b: b.send(VelocitySetpoint((0.0, 1.0, 0.0)))):
        await v.set_mode(ModeIntent.OFFBOARD)
        await v.wait_mode(ModeIntent.OFFBOARD, 3.0)
        await clock.sleep(5.0)
        vel = v.telemetry.position.velocity_enu  # type: ignore[union-attr]
        assert vel[:2] == pytest.approx((0.0, 1.0), abs=0.2)
    await v.set_mode(ModeIntent.HOLD)
    await v.wait_mode(ModeIntent.HOLD, 3.0)
    await v.disarm()
    await v.wait_until(lambda t: not t.armed, 3.0, "disarmed")


async def test_two_quads_and_a_rover_fly_through_the_backend(fleet: Any) -> None:
    sim, clock, vehicles = fleet
    await asyncio.gather(
        fly_quad(sim, clock, vehicles[1], 3.0, False),  # set_takeoff_altitude, then takeoff
        fly_quad(sim, clock, vehicles[2], None, True),  # the vehicle's default altitude
        drive_rover(sim, clock, vehicles[3]),
    )
    for v in vehicles.values():
        assert v.setpoint_errors == 0, v.last_setpoint_error
        assert v.setpoints_pushed > 0
    assert all(ep.counters.handler_errors == 0 for ep in sim.endpoints)
    assert all(ep.counters.bad_setpoints == 0 for ep in sim.endpoints)


async def test_a_stopped_stream_is_not_resent_and_the_vehicle_holds(fleet: Any) -> None:
    """MAVSDK re-sends the last offboard setpoint at 20 Hz by itself; when our stream stops
    the backend must end that (Offboard.stop -> HOLD) within setpoint_timeout_s."""
    sim, clock, vehicles = fleet
    rover = vehicles[3]
    counters = sim.endpoints[2].counters
    await rover.wait_until(ready, 10.0, "ready")
    await rover.arm()
    async with streaming(rover, clock, lambda b: b.send(VelocitySetpoint((1.0, 0.0, 0.0)))):
        await rover.set_mode(ModeIntent.OFFBOARD)
        await rover.wait_mode(ModeIntent.OFFBOARD, 3.0)
        await clock.sleep(2.0)
    stopped_at = clock.now()
    await rover.wait_mode(ModeIntent.HOLD, 3.0)
    assert rover.stale_stream_stops == 1
    # Setpoints of the last setpoint_timeout_s (ours and MAVSDK's re-sends) may still be in
    # flight; after that nothing more arrives, whatever the time.
    await clock.sleep(max(0.0, stopped_at + rover.setpoint_timeout_s + 0.5 - clock.now()))
    before = counters.setpoints
    await clock.sleep(3.0)
    assert counters.setpoints == before
    speed = math.hypot(*rover.telemetry.position.velocity_enu[:2])
    assert speed < 0.1
    await rover.disarm()


async def test_manual_control_drives_the_rover_in_manual_and_position_modes(fleet: Any) -> None:
    _sim, clock, vehicles = fleet
    rover = vehicles[3]  # heading north (ENU yaw pi/2): forward = +y
    await rover.wait_until(ready, 10.0, "ready")
    await rover.arm()
    for intent in (ModeIntent.MANUAL, ModeIntent.POSITION):
        async with streaming(rover, clock, lambda b: b.send(ManualSetpoint(0.5, 0.0, 0.0, 0.0))):
            await rover.set_mode(intent)
            await rover.wait_mode(intent, 3.0)
            await clock.sleep(3.0)
            vel = rover.telemetry.position.velocity_enu
            assert vel[1] > 0.3 and abs(vel[0]) < 0.15, (intent, vel)
        await rover.set_mode(ModeIntent.HOLD)
        await rover.wait_mode(ModeIntent.HOLD, 3.0)
    assert rover.setpoint_errors == 0, rover.last_setpoint_error
    await rover.disarm()


async def test_the_mavlink_direct_path_sends_exact_setpoints_and_never_resends(
    direct_fleet: Any,
) -> None:
    """Velocity + acceleration feed-forward (which Offboard cannot express) reaches the
    vehicle as one SET_POSITION_TARGET_LOCAL_NED each; when the stream stops nothing more is
    sent and the vehicle's own offboard-loss failsafe switches it to HOLD."""
    sim, clock, vehicles = direct_fleet
    quad, counters = vehicles[1], sim.endpoints[0].counters
    await quad.wait_until(ready, 10.0, "ready")
    await quad.arm()
    await quad.takeoff(2.0)
    await quad.wait_until(lambda t: t.position is not None and t.landed_state is
                          LandedState.IN_AIR and t.position.position_enu[2] > 1.85, 20.0)
    await quad.wait_mode(ModeIntent.HOLD, 10.0)
    with pytest.raises(CommandTemporarilyRejected, match="TEMPORARILY_REJECTED"):
        await quad.set_mode(ModeIntent.OFFBOARD)  # the vehicle's own refusal: no setpoints yet
    async with streaming(quad, clock, lambda b: b.send(VelocitySetpoint(
            (0.8, 0.0, 0.0), (0.0, 0.0, 0.0)))):
        await quad.set_mode(ModeIntent.OFFBOARD)
        await quad.wait_mode(ModeIntent.OFFBOARD, 3.0)
        await clock.sleep(4.0)
        vel = quad.telemetry.position.velocity_enu
        assert vel == pytest.approx((0.8, 0.0, 0.0), abs=0.2)
        assert quad.feedforward_dropped == 0
        # One message per setpoint: what the vehicle received is what the pump pushed.
        assert abs(counters.setpoints - quad.setpoints_pushed) <= 2
    pushed = quad.setpoints_pushed
    await clock.sleep(0.3)
    received = counters.setpoints
    assert received <= pushed + 1
    await quad.wait_mode(ModeIntent.HOLD, 3.0)  # COM_OF_LOSS_T (1 s), the vehicle's failsafe
    await clock.sleep(1.0)
    assert counters.setpoints == received and quad.stale_stream_stops == 0
    await quad.land()
    await quad.wait_until(lambda t: t.landed_state is LandedState.ON_GROUND, 30.0, "landed")


# --- refusals --------------------------------------------------------------------------------


async def test_refused_requests_raise_the_gcs_typed_errors(fleet: Any) -> None:
    _sim, clock, vehicles = fleet
    quad, rover = vehicles[1], vehicles[3]
    await rover.wait_until(ready, 10.0, "ready")
    with pytest.raises((CommandUnsupported, CommandDenied)) as refused:
        await rover.takeoff()  # NAV_TAKEOFF on a ground vehicle
    assert refused.value.target_system == 3 and refused.value.spec.command == 22
    with pytest.raises(ModeNotAvailable):
        await rover.set_mode(ModeIntent.LAND)
    with pytest.raises(CommandTemporarilyRejected, match="no setpoint"):
        await quad.set_mode(ModeIntent.OFFBOARD)  # nothing streamed: refused like PX4 does
    with pytest.raises(CommandTemporarilyRejected, match="TEMPORARILY_REJECTED"):
        await rover.arm()
        await rover.set_mode(ModeIntent.MANUAL)  # armed without stick input: PX4 refuses
    await rover.disarm()
    with pytest.raises(SetpointError, match="velocity_enu must be finite"):
        quad.send(VelocitySetpoint((math.nan, 0.0, 0.0)))
    with pytest.raises(SetpointError, match="position_enu must have 3"):
        quad.send(PositionSetpoint((0.0, 0.0), (0.0, 0.0, 0.0)))
    # MAVSDK has no velocity + acceleration setpoint: the feed-forward is dropped, counted.
    quad.send(VelocitySetpoint((0.0, 0.0, 0.0), (0.1, 0.0, 0.0)))
    assert quad.feedforward_dropped == 1
    with pytest.raises(SetpointError, match="climb"):
        quad.send(ManualSetpoint(0.0, 0.0, 1.5, 0.0))
    with pytest.raises(ValueError, match="altitude_m"):
        await quad.takeoff(-1.0)
    # A setpoint queued long ago is dropped, never sent late.
    quad.send(VelocitySetpoint((0.0, 0.0, 0.0)))
    before = quad.setpoints_pushed + quad.setpoints_dropped_stale
    await clock.sleep(0.2)
    assert quad.setpoints_pushed + quad.setpoints_dropped_stale == before + 1
    assert not quad.telemetry.armed


async def test_a_vehicle_that_never_appears_times_out_cleanly() -> None:
    async with emulator() as sim:
        clock = ScaledClock(SPEEDUP)
        ghost_port = free_port_block(1)
        eps = [*endpoints(sim)[:1], VehicleEndpoint(f"udpin://{HOST}:{ghost_port}", 9)]
        async with open_mavsdk_vehicles(eps, clock=clock) as vehicles:
            await vehicles[1].wait_heartbeat(10.0 * SPEEDUP)
            with pytest.raises(TimeoutError, match="vehicle 9: heartbeat"):
                await vehicles[9].wait_heartbeat(2.0)
            with pytest.raises(VehicleStateError, match="not discovered"):
                await vehicles[9].arm()


async def test_mavsdk_log_lines_go_to_python_logging(
    caplog: pytest.LogCaptureFixture, capfd: pytest.CaptureFixture[str]
) -> None:
    """MAVSDK's own lines (discovery, its debug chatter) reach the GCS's logging, named
    ``nsf_gcs.mavsdk``, and MAVSDK prints nothing to the terminal by itself."""
    caplog.set_level(logging.DEBUG, logger="nsf_gcs.mavsdk")
    clock = ScaledClock(SPEEDUP)
    async with emulator() as sim, open_mavsdk_vehicles(endpoints(sim)[:1], clock=clock) as v:
        await v[1].wait_heartbeat(10.0 * SPEEDUP)
    messages = [r.getMessage() for r in caplog.records if r.name == "nsf_gcs.mavsdk"]
    assert any("New system on" in m for m in messages), messages
    out, err = capfd.readouterr()
    assert "New system on" not in out + err


async def test_bad_configuration_is_refused_with_a_clear_message() -> None:
    with pytest.raises(ValueError, match="duplicated"):
        async with open_mavsdk_vehicles([VehicleEndpoint("udpin://127.0.0.1:1", 1)] * 2):
            pass
    with pytest.raises(ValueError, match="compid 5"):
        async with open_mavsdk_vehicles([VehicleEndpoint("udpin://127.0.0.1:1", 1, 5)]):
            pass
    with pytest.raises(ValueError, match="allowed forms"):
        mavsdk_url("serial:///dev/ttyUSB0")
    assert mavsdk_url("udp://:14540") == "udpin://0.0.0.0:14540"
    assert mavsdk_url("tcp://127.0.0.1:5760") == "tcpout://127.0.0.1:5760"


# --- the two backends are interchangeable ----------------------------------------------------


async def scenario(vehicles: Backends, clock: ScaledClock) -> dict[str, Any]:
    """The same small flight through any VehicleBackend; returns what its telemetry said."""
    quad, rover = vehicles[1], vehicles[3]
    record: dict[str, Any] = {}
    await asyncio.gather(*(v.wait_until(ready, 10.0, "ready") for v in (quad, rover)))
    record["rest"] = {s: v.telemetry.position.position_enu  # type: ignore[union-attr]
                      for s, v in vehicles.items()}  # fmt: skip
    record["yaw"] = {s: v.telemetry.attitude.yaw_rad  # type: ignore[union-attr]
                     for s, v in vehicles.items()}  # fmt: skip
    record["flavour"] = {s: v.telemetry.flavour for s, v in vehicles.items()}
    record["global"] = {s: v.telemetry.global_position for s, v in vehicles.items()}
    record["modes"] = {s: [v.telemetry.mode_name] for s, v in vehicles.items()}

    async def quad_part() -> None:
        await quad.arm()
        await quad.takeoff(2.0)
        await quad.wait_until(lambda t: t.position is not None and t.landed_state is
                              LandedState.IN_AIR and t.position.position_enu[2] > 1.85, 20.0)
        await quad.wait_mode(ModeIntent.HOLD, 10.0)
        record["modes"][1].append(quad.telemetry.mode_name)
        goal = (STARTS[0][0] + 1.0, STARTS[0][1] + 1.0, 2.5)
        async with streaming(quad, clock,
                             lambda b: b.send(PositionSetpoint(goal, (0, 0, 0)))):
            await quad.set_mode(ModeIntent.OFFBOARD)
            await quad.wait_mode(ModeIntent.OFFBOARD, 3.0)
            record["modes"][1].append(quad.telemetry.mode_name)
            await clock.sleep(6.0)
            record["quad_goal"] = quad.telemetry.position.position_enu  # type: ignore[union-attr]
        await quad.land()
        await quad.wait_until(lambda t: t.landed_state is LandedState.ON_GROUND, 30.0, "landed")
        record["modes"][1].append(quad.telemetry.mode_name)
        record["quad_landed"] = quad.telemetry.position.position_enu  # type: ignore[union-attr]

    async def rover_part() -> None:
        await rover.arm()
        async with streaming(rover, clock, lambda b: b.send(VelocitySetpoint((0.0, 0.5, 0.0)))):
            await rover.set_mode(ModeIntent.OFFBOARD)
            await rover.wait_mode(ModeIntent.OFFBOARD, 3.0)
            record["modes"][3].append(rover.telemetry.mode_name)
            await clock.sleep(4.0)
            record["rover_velocity"] = rover.telemetry.position.velocity_enu  # type: ignore[union-attr]
        await rover.set_mode(ModeIntent.HOLD)
        await rover.wait_mode(ModeIntent.HOLD, 3.0)
        record["modes"][3].append(rover.telemetry.mode_name)
        await rover.disarm()

    await asyncio.gather(quad_part(), rover_part())
    return record


async def test_proxy_and_mavsdk_backends_report_the_same_flight() -> None:
    records = {}
    for name, opener in (("proxy", open_vehicles), ("mavsdk", open_mavsdk_vehicles)):
        async with emulator(seed=21) as sim:
            clock = ScaledClock(SPEEDUP)
            async with opener(endpoints(sim), clock=clock) as vehicles:
                await asyncio.gather(*(v.wait_heartbeat(10.0 * SPEEDUP)
                                       for v in vehicles.values()))  # fmt: skip
                records[name] = await scenario(vehicles, clock)
    proxy, mav = records["proxy"], records["mavsdk"]
    assert proxy["flavour"] == mav["flavour"]
    assert proxy["modes"] == mav["modes"]
    assert mav["modes"][1] == ["POSCTL", "AUTO.LOITER", "OFFBOARD", "AUTO.LAND"]
    for sysid in (1, 2, 3):
        assert mav["rest"][sysid] == pytest.approx(proxy["rest"][sysid], abs=0.05)
        assert mav["yaw"][sysid] == pytest.approx(proxy["yaw"][sysid], abs=0.02)
        g_mav, g_proxy = mav["global"][sysid], proxy["global"][sysid]
        assert g_mav.lat_deg == pytest.approx(g_proxy.lat_deg, abs=1e-6)  # ~0.1 m
        assert g_mav.lon_deg == pytest.approx(g_proxy.lon_deg, abs=1e-6)
        assert g_mav.alt_amsl_m == pytest.approx(g_proxy.alt_amsl_m, abs=0.05)
        assert g_mav.relative_alt_m == pytest.approx(g_proxy.relative_alt_m, abs=0.05)
    assert mav["quad_goal"] == pytest.approx(proxy["quad_goal"], abs=0.25)
    assert mav["quad_goal"] == pytest.approx((1.0, 1.0, 2.5), abs=0.25)
    assert mav["quad_landed"][:2] == pytest.approx(proxy["quad_landed"][:2], abs=0.3)
    assert mav["rover_velocity"] == pytest.approx(proxy["rover_velocity"], abs=0.15)


# The whole paper missions through the MAVSDK backend (mission runner, control loop, pass
# criteria) are flown by tests/sitl_gcs/test_fly_missions.py, parametrized over both backends.
