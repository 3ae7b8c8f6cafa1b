"""The quad autopilot in flight: arming, takeoff, offboard, POSCTL, MANUAL, land, disarm.

Pure and fast: the Autopilot is driven with explicit sim times at 200 Hz, no sockets.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from sitl.autopilot import Autopilot, CommandResult, FlightMode, LandedState
from sitl.control.setpoint import Setpoint
from sitl.profiles import load_profile

DT = 0.005
OFFBOARD = FlightMode.OFFBOARD.custom_mode


def make_quad(seed: int = 1, **overrides: float) -> Autopilot:
    return Autopilot("quad", load_profile("ardrone2", overrides), rng=np.random.default_rng(seed))


def run(ap: Autopilot, t: float, seconds: float,
        each: Callable[[float], None] | None = None) -> float:
    """Step ``ap`` for ``seconds`` from sim time ``t``; ``each(t)`` runs before every step."""
    for _ in range(round(seconds / DT)):
        if each is not None:
            each(t)
        t += DT
        ap.step(t, DT)
    return t


def airborne(ap: Autopilot) -> float:
    """Arm and take off to MIS_TAKEOFF_ALT; returns the sim time when hovering there."""
    assert ap.arm(0.0) is CommandResult.ACCEPTED
    assert ap.takeoff(0.0, None) is CommandResult.ACCEPTED
    t = 0.0
    while ap.mode is FlightMode.AUTO_TAKEOFF:
        t = run(ap, t, 0.1)
        assert t < 20.0, "takeoff did not complete"
    return run(ap, t, 3.0)


def streamer(ap: Autopilot, sp: Setpoint, rate_hz: float = 20.0) -> Callable[[float], None]:
    """A MAVSDK-like setpoint stream at ``rate_hz`` of sim time."""
    period = 1.0 / rate_hz
    next_t = [0.0]

    def each(t: float) -> None:
        if t >= next_t[0] - 1e-9:
            ap.on_offboard_setpoint(t, sp)
            next_t[0] = t + period

    return each


def test_arm_takeoff_reaches_mis_takeoff_alt_then_holds() -> None:
    ap = make_quad()
    snap = ap.snapshot()
    assert snap.ready_to_arm and not snap.armed and snap.mode_name == "POSCTL"
    assert snap.landed_state is LandedState.ON_GROUND
    assert ap.arm(0.0) is CommandResult.ACCEPTED
    assert ap.takeoff(0.0, None) is CommandResult.ACCEPTED
    assert ap.snapshot().landed_state is LandedState.TAKEOFF
    assert ap.snapshot().custom_mode == FlightMode.AUTO_TAKEOFF.custom_mode
    t = run(ap, 0.0, 12.0)
    snap = ap.snapshot()
    assert snap.mode_name == "AUTO.LOITER"
    assert snap.landed_state is LandedState.IN_AIR
    assert snap.position[2] == pytest.approx(2.5, abs=0.15)
    assert math.hypot(snap.position[0], snap.position[1]) < 0.1
    texts = [text for _, text in ap.drain_events()]
    assert "Takeoff complete: holding" in texts
    assert t > 0


def test_mis_takeoff_alt_change_takes_effect_and_explicit_altitude_wins() -> None:
    ap = make_quad()
    ap.params.set("MIS_TAKEOFF_ALT", 1.2)
    ap.arm(0.0)
    ap.takeoff(0.0, float("nan"))
    run(ap, 0.0, 10.0)
    assert ap.snapshot().position[2] == pytest.approx(1.2, abs=0.15)
    ap2 = make_quad()
    ap2.arm(0.0)
    ap2.takeoff(0.0, 1.8)
    run(ap2, 0.0, 10.0)
    assert ap2.snapshot().position[2] == pytest.approx(1.8, abs=0.15)


def test_takeoff_refusals() -> None:
    ap = make_quad()
    assert ap.takeoff(0.0, None) is CommandResult.DENIED  # not armed
    ap.arm(0.0)
    assert ap.takeoff(0.0, -1.0) is CommandResult.DENIED
    assert ap.takeoff(0.0, 50.0) is CommandResult.DENIED  # above the 5 m firmware ceiling
    assert ap.snapshot().mode_name == "POSCTL"


def test_offboard_accepted_only_with_fresh_setpoints() -> None:
    ap = make_quad()
    assert ap.set_mode(0.0, OFFBOARD) is CommandResult.TEMPORARILY_REJECTED
    ap.on_offboard_setpoint(1.0, Setpoint(velocity=(0.0, 0.0, 0.0)))
    assert ap.set_mode(2.5, OFFBOARD) is CommandResult.TEMPORARILY_REJECTED  # 1.5 s old
    ap.params.set("COM_OF_LOSS_T", 2.0)  # the parameter decides what "fresh" means
    assert ap.set_mode(2.5, OFFBOARD) is CommandResult.ACCEPTED
    snap = ap.snapshot()
    assert snap.mode_name == "OFFBOARD" and snap.custom_mode == OFFBOARD


def test_arming_in_offboard_needs_fresh_setpoints_and_sets_home() -> None:
    ap = make_quad()
    ap.on_offboard_setpoint(0.0, Setpoint(position=(0.0, 0.0, 1.0)))
    assert ap.set_mode(0.0, OFFBOARD) is CommandResult.ACCEPTED
    assert ap.arm(0.5) is CommandResult.ACCEPTED
    assert ap.snapshot().home_position == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    ap2 = Autopilot("quad", load_profile("ardrone2", {}), position=(3.0, -1.0, 0.0))
    ap2.on_offboard_setpoint(0.0, Setpoint(position=(3.0, -1.0, 1.0)))
    ap2.set_mode(0.0, OFFBOARD)
    # Setpoints went stale before arming: refused, and the vehicle holds instead of arming.
    assert ap2.arm(1.5) is CommandResult.TEMPORARILY_REJECTED
    assert not ap2.snapshot().armed
    assert ap2.snapshot().home_position == pytest.approx((3.0, -1.0, 0.0))


def test_offboard_takeoff_from_ground_and_position_setpoint_followed() -> None:
    ap = make_quad()
    target = Setpoint(position=(2.0, -1.5, 1.5), yaw=0.5)
    ap.on_offboard_setpoint(0.0, target)
    assert ap.set_mode(0.0, OFFBOARD) is CommandResult.ACCEPTED
    assert ap.arm(0.0) is CommandResult.ACCEPTED
    run(ap, 0.0, 15.0, streamer(ap, target))
    snap = ap.snapshot()
    assert snap.mode_name == "OFFBOARD" and snap.armed
    assert snap.position == pytest.approx((2.0, -1.5, 1.5), abs=0.1)
    assert snap.yaw == pytest.approx(0.5, abs=0.05)
    assert snap.landed_state is LandedState.IN_AIR


def test_offboard_velocity_setpoint_followed() -> None:
    ap = make_quad()
    t = airborne(ap)
    sp = Setpoint(velocity=(0.8, -0.4, 0.0))
    ap.on_offboard_setpoint(t, sp)
    assert ap.set_mode(t, OFFBOARD) is CommandResult.ACCEPTED
    t = run(ap, t, 6.0, streamer(ap, sp))
    snap = ap.snapshot()
    assert snap.velocity == pytest.approx((0.8, -0.4, 0.0), abs=0.08)
    assert snap.position[2] == pytest.approx(2.5, abs=0.2)


def _max_speed_to_far_target(xy_vel_max: float | None) -> float:
    ap = make_quad()
    if xy_vel_max is not None:
        ap.params.set("MPC_XY_VEL_MAX", xy_vel_max)
    t = airborne(ap)
    sp = Setpoint(position=(8.0, 0.0, 2.5))
    ap.on_offboard_setpoint(t, sp)
    ap.set_mode(t, OFFBOARD)
    top = [0.0]

    def each(now: float) -> None:
        stream(now)
        top[0] = max(top[0], math.hypot(*ap.snapshot().velocity[:2]))

    stream = streamer(ap, sp)
    run(ap, t, 8.0, each)
    return top[0]


def test_mpc_xy_vel_max_limits_position_moves() -> None:
    assert _max_speed_to_far_target(None) > 1.5
    assert _max_speed_to_far_target(0.5) == pytest.approx(0.5, abs=0.1)


#: MANUAL_CONTROL z is PX4's throttle: 500 is centred (hold altitude), 1000 full climb.
CENTRE = 500


def test_posctl_holds_without_sticks_and_flies_with_them() -> None:
    ap = make_quad()
    t = airborne(ap)
    assert ap.set_mode(t, FlightMode.POSCTL.custom_mode) is CommandResult.ACCEPTED
    start = ap.snapshot().position
    t = run(ap, t, 3.0)
    assert ap.snapshot().position == pytest.approx(start, abs=0.1)
    t = run(ap, t, 3.0, lambda now: ap.on_manual_control(now, 600, 0, CENTRE, 0))
    moved = ap.snapshot().position
    assert moved[0] - start[0] > 1.0  # forward = east at yaw 0
    t = run(ap, t, 4.0, lambda now: ap.on_manual_control(now, 0, 0, CENTRE, 0))
    stopped = ap.snapshot().position
    run(ap, t, 3.0, lambda now: ap.on_manual_control(now, 0, 0, CENTRE, 0))
    assert ap.snapshot().position == pytest.approx(stopped, abs=0.1)
    assert ap.snapshot().mode_name == "POSCTL"


def test_manual_control_drives_the_quad_with_px4_stick_signs() -> None:
    ap = make_quad()
    assert ap.set_mode(0.0, FlightMode.MANUAL.custom_mode) is CommandResult.ACCEPTED
    assert ap.arm(0.0) is CommandResult.TEMPORARILY_REJECTED  # no stick input yet
    ap.on_manual_control(0.0, 0, 0, CENTRE, 0)
    assert ap.arm(0.0) is CommandResult.ACCEPTED
    t = run(ap, 0.0, 3.0, lambda now: ap.on_manual_control(now, 0, 0, 1000, 0))
    climbed = ap.snapshot()
    assert climbed.position[2] > 1.0 and climbed.landed_state is LandedState.IN_AIR
    # Forward stick: nose down (negative pitch, AR.Drone), moving along body x = east at yaw 0.
    t = run(ap, t, 2.0, lambda now: ap.on_manual_control(now, 500, 0, CENTRE, 0))
    fwd = ap.snapshot()
    assert fwd.pitch < -0.05 and fwd.velocity[0] > 0.5 and abs(fwd.velocity[1]) < 0.2
    # Right stick: roll right, moving to body right = south (-y) at yaw 0.
    t = run(ap, t, 2.0, lambda now: ap.on_manual_control(now, 0, 500, CENTRE, 0))
    right = ap.snapshot()
    assert right.roll > 0.05 and right.velocity[1] < -0.3
    # Yaw-right stick: clockwise, i.e. the ENU yaw decreases.
    yaw0 = right.yaw
    run(ap, t, 0.5, lambda now: ap.on_manual_control(now, 0, 0, CENTRE, 500))
    assert ap.snapshot().yaw < yaw0 - 0.1
    assert ap.snapshot().mode_name == "MANUAL"


def test_land_touchdown_then_auto_disarm_after_com_disarm_land() -> None:
    ap = make_quad()
    t = airborne(ap)
    assert ap.land(t) is CommandResult.ACCEPTED
    assert ap.snapshot().landed_state is LandedState.LANDING
    touchdown = None
    disarmed = None
    while disarmed is None:
        t = run(ap, t, DT)
        snap = ap.snapshot()
        if touchdown is None and snap.landed_state is LandedState.ON_GROUND:
            touchdown = t
            assert snap.armed and snap.position[2] == 0.0
        if not snap.armed:
            disarmed = t
        assert t < 60.0
    assert touchdown is not None
    assert disarmed - touchdown == pytest.approx(2.0, abs=2 * DT)
    snap = ap.snapshot()
    assert snap.landed_state is LandedState.ON_GROUND and snap.ready_to_arm
    texts = [text for _, text in ap.drain_events()]
    assert "Auto-disarmed after landing" in texts


def test_preflight_auto_disarm_after_10_s_and_can_be_disabled() -> None:
    ap = make_quad()
    ap.arm(0.0)
    run(ap, 0.0, 9.9)
    assert ap.snapshot().armed
    run(ap, 9.9, 0.2)
    assert not ap.snapshot().armed
    assert "Auto-disarmed: no takeoff" in [text for _, text in ap.drain_events()]
    ap2 = make_quad()
    ap2.params.set("COM_DISARM_PRFLT", -1.0)
    ap2.arm(0.0)
    run(ap2, 0.0, 15.0)
    assert ap2.snapshot().armed


def test_disarm_in_air_refused_without_force_and_kills_motors_with_force() -> None:
    ap = make_quad()
    t = airborne(ap)
    assert ap.disarm(t) is CommandResult.TEMPORARILY_REJECTED
    assert ap.snapshot().armed
    assert ap.disarm(t, force=True) is CommandResult.ACCEPTED
    snap = ap.snapshot()
    assert not snap.armed and snap.alive
    t = run(ap, t, 0.3)
    assert ap.snapshot().velocity[2] < -1.0  # falling, motors off
    run(ap, t, 2.0)
    assert ap.snapshot().position[2] == 0.0
    assert ap.snapshot().landed_state is LandedState.ON_GROUND


def test_kill_makes_the_vehicle_fall_and_die() -> None:
    ap = make_quad()
    t = airborne(ap)
    ap.kill(t)
    snap = ap.snapshot()
    assert not snap.alive and not snap.armed and not snap.ready_to_arm
    run(ap, t, 2.0)
    assert ap.snapshot().position[2] == 0.0
    assert ap.arm(t) is CommandResult.DENIED
    assert ap.set_mode(t, FlightMode.AUTO_LOITER.custom_mode) is CommandResult.DENIED
    assert ap.takeoff(t, None) is CommandResult.DENIED


def test_unknown_mode_unsupported_and_bad_kind_rejected() -> None:
    ap = make_quad()
    ready = (4 << 16) | (1 << 24)  # AUTO.READY: not emulated
    assert ap.set_mode(0.0, ready) is CommandResult.UNSUPPORTED
    assert ap.snapshot().mode_name == "POSCTL"
    with pytest.raises(ValueError, match="kind"):
        Autopilot("boat", load_profile("ardrone2", {}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="QuadParams"):
        Autopilot("quad", load_profile("pioneer3dx", {}))


def test_same_seed_same_flight_and_noise_makes_seeds_differ() -> None:
    def flight(seed: int) -> tuple[float, ...]:
        ap = make_quad(seed, position_noise_std_m=0.02, wind_gust_std_m_s=0.5)
        airborne(ap)
        s = ap.snapshot()
        return (*s.position, *s.velocity, s.yaw)

    assert flight(7) == flight(7)
    assert flight(7) != flight(8)


def test_statustext_events_are_short_and_bounded() -> None:
    ap = make_quad()
    for i in range(200):
        ap.set_mode(float(i), OFFBOARD)  # refused each time: one event each
    events = ap.drain_events()
    assert 0 < len(events) <= 64
    assert ap.drain_events() == []
    t = airborne(ap)
    ap.land(t)
    run(ap, t, 15.0)
    for severity, text in ap.drain_events():
        assert 0 <= severity <= 7 and 0 < len(text) <= 50
