"""The emulator's per-step behaviour is pinned: a scripted, seeded flight of quads and rovers
through every mode, failsafe and fault the autopilot implements reproduces the trajectories,
modes and STATUSTEXTs recorded from the code before its hot paths were optimised.

The flight: noisy estimates and gusty wind (so the seeded random streams are exercised and
their order is checked), arming, takeoff, OFFBOARD with velocity (too fast, then with an
acceleration feed-forward), far position (the carrot) and position + velocity (trajectory)
setpoints, a parameter change in flight, offboard loss, POSCTL sticks with braking and
locking, MANUAL and its input loss, land and auto-disarm, idling on the ground and the
preflight auto-disarm, a denied disarm in the air, a vehicle killed in flight (it falls), low
and critical battery, GCS link loss; for rovers sticks, position, velocity, yaw-only and
yaw-rate-only setpoints, offboard and manual loss, link loss.

The recorded values live in ``step_regression.json`` next to this file; regenerate them (only
after an intended behaviour change) with
``.venv/bin/python tests/sitl/test_step_regression.py --record``. Floats are compared within
1e-9 (absolute): bit-identical on the machine that recorded them, and robust to a libm that
rounds a last bit differently elsewhere.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sitl.autopilot import Autopilot, FlightMode
from sitl.autopilot.types import VehicleSnapshot
from sitl.control.setpoint import Setpoint
from sitl.profiles import load_profile

DT = 0.005
RECORD_EVERY = 200  # steps between recorded samples (1 s of sim time)
RECORDING = Path(__file__).with_name("step_regression.json")
TOLERANCE = 1e-9

QUAD_NOISE = {"position_noise_std_m": 0.02, "velocity_noise_std_m_s": 0.03,
              "wind_east_m_s": 0.8, "wind_north_m_s": -0.4, "wind_gust_std_m_s": 0.3}
ROVER_NOISE = {"position_noise_std_m": 0.01, "velocity_noise_std_m_s": 0.02}

Script = Callable[[Autopilot, int, float], None]


def _every(step: int, hz: float) -> bool:
    return step % round(1.0 / (hz * DT)) == 0


def _between(t: float, start: float, end: float) -> bool:
    return start - 1e-9 <= t < end - 1e-9


def _at(t: float, when: float) -> bool:
    return abs(t - when) < DT / 2


def quad_script(ap: Autopilot, step: int, t: float, *, heartbeat_until: float = math.inf,
                kill_at: float | None = None, battery: tuple[tuple[float, float], ...] = ()
                ) -> None:
    """What a GCS (and the fault injector) does to one quad at ``t`` (before the step)."""
    if _every(step, 1.0) and t < heartbeat_until:
        ap.on_gcs_heartbeat(t)
    for when, fraction in battery:
        if _at(t, when):
            ap.inject_battery_fraction(fraction)
    if kill_at is not None and _at(t, kill_at):
        ap.kill(t)
    if _at(t, 0.1):
        ap.arm(t)
        ap.takeoff(t, 2.0)
    if _every(step, 30.0) and _between(t, 5.0, 19.0):
        ap.on_offboard_setpoint(t, _quad_offboard(t, ap.snapshot()))
    if _at(t, 5.2):
        ap.set_mode(t, FlightMode.OFFBOARD.custom_mode)
    if _at(t, 9.0):
        ap.disarm(t)  # denied: in the air
    if _at(t, 17.0):
        ap.params.set("MPC_XY_VEL_MAX", 2.0)
    if _at(t, 21.0):
        ap.set_mode(t, FlightMode.POSCTL.custom_mode)
    if _every(step, 20.0) and _between(t, 21.0, 24.0):
        ap.on_manual_control(t, 400, -200, 650, 300)
    if _every(step, 20.0) and _between(t, 24.0, 28.5):
        ap.on_manual_control(t, 50 if t >= 27.0 else 0, 0, 500, 0)
    if _at(t, 27.0):
        ap.set_mode(t, FlightMode.MANUAL.custom_mode)
    if _at(t, 31.0):
        ap.land(t)
    if _at(t, 33.0):
        ap.params.set("MPC_LAND_SPEED", 0.5)


def _quad_offboard(t: float, snap: VehicleSnapshot) -> Setpoint:
    if t < 6.0:  # faster than MPC_XY_VEL_MAX: clipped
        return Setpoint(velocity=(4.0, 1.0, 0.2))
    if t < 11.0:  # velocity with acceleration feed-forward, climbing to 2.5 m
        w = 0.6
        vx, vy = math.cos(w * t), math.sin(w * t)
        vz = max(-0.5, min(0.5, 2.5 - snap.position[2]))
        return Setpoint(velocity=(vx, vy, vz), acceleration=(-w * vy, w * vx, 0.0), yaw=0.5)
    if t < 15.0:  # a far position: the speed-limited carrot, and a yaw rate
        return Setpoint(position=(4.0, -3.0, 3.0), yaw_rate=0.3)
    w = 0.4  # a trajectory (positions with their velocities)
    return Setpoint(position=(2.0 * math.cos(w * t), 2.0 * math.sin(w * t), 2.0),
                    velocity=(-2.0 * w * math.sin(w * t), 2.0 * w * math.cos(w * t), None))


def idle_quad_script(ap: Autopilot, step: int, t: float) -> None:
    """Armed in OFFBOARD on the ground with a hold that does not ask for a lift-off: the
    motors idle, then the preflight auto-disarm; a forced arm after the offboard loss."""
    if _every(step, 30.0) and t < 12.0:
        ap.on_offboard_setpoint(t, Setpoint(position=(None, None, 0.05), velocity=(0.1, 0.0, None)))
    if _at(t, 0.1):
        ap.set_mode(t, FlightMode.OFFBOARD.custom_mode)
        ap.arm(t)
    if _at(t, 13.0):
        ap.arm(t, force=True)


def rover_script(ap: Autopilot, step: int, t: float, *, heartbeat_until: float = math.inf
                 ) -> None:
    if _every(step, 1.0) and t < heartbeat_until:
        ap.on_gcs_heartbeat(t)
    if _at(t, 0.1):
        ap.arm(t)
    if _every(step, 20.0) and _between(t, 0.1, 4.0):
        ap.on_manual_control(t, 500 if t < 3.0 else 0, 0, 500, 200 if t < 3.0 else 0)
    if _every(step, 30.0) and _between(t, 4.0, 15.0):
        ap.on_offboard_setpoint(t, _rover_offboard(t))
    if _at(t, 4.2):
        ap.set_mode(t, FlightMode.OFFBOARD.custom_mode)
    if _at(t, 17.0):
        ap.set_mode(t, FlightMode.MANUAL.custom_mode)  # refused: no fresh sticks yet
    if _every(step, 20.0) and _between(t, 17.0, 19.0):
        ap.on_manual_control(t, 300, 0, 500, -400)
    if _at(t, 17.5):
        ap.set_mode(t, FlightMode.MANUAL.custom_mode)
    if _at(t, 21.0):
        ap.land(t)
    if _at(t, 22.0):
        ap.disarm(t)


def _rover_offboard(t: float) -> Setpoint:
    if t < 9.0:
        return Setpoint(position=(3.0, 2.0, None))
    if t < 13.0:
        w = 0.5
        return Setpoint(velocity=(0.3 * math.cos(w * t), 0.3 * math.sin(w * t), None))
    if t < 14.0:
        return Setpoint(yaw=-2.0)
    return Setpoint(yaw_rate=0.4)


def _quad(i: int) -> Autopilot:
    return Autopilot("quad", load_profile("ardrone2", QUAD_NOISE),
                     position=(3.0 * i, 1.0 - i, 0.0), yaw=0.3 * i,
                     rng=np.random.default_rng(100 + i))


def _rover(profile: str, i: int) -> Autopilot:
    return Autopilot("rover", load_profile(profile, ROVER_NOISE), position=(-2.0 * i, -4.0, 0.0),
                     yaw=1.0 - i, rng=np.random.default_rng(200 + i))


def fleet() -> list[tuple[str, Autopilot, float, Script]]:
    """(name, autopilot, seconds to fly, script) of every vehicle of the flight."""
    return [
        ("quad0", _quad(0), 40.0, quad_script),
        ("quad1 killed", _quad(1), 20.0, lambda ap, k, t: quad_script(ap, k, t, kill_at=14.0)),
        ("quad2 battery", _quad(2), 30.0, lambda ap, k, t: quad_script(
            ap, k, t, battery=((8.0, 0.12), (16.0, 0.06)))),
        ("quad3 link loss", _quad(3), 30.0, lambda ap, k, t: quad_script(
            ap, k, t, heartbeat_until=8.0)),
        ("quad4 idle", _quad(4), 16.0, idle_quad_script),
        ("rover0", _rover("pioneer3dx", 0), 25.0, rover_script),
        ("rover1 link loss", _rover("fast_rover", 1), 25.0, lambda ap, k, t: rover_script(
            ap, k, t, heartbeat_until=3.0)),
    ]


def _sample(snap: VehicleSnapshot) -> dict[str, Any]:
    return {
        "t": snap.time_boot_s, "mode": snap.mode_name, "armed": snap.armed,
        "landed": int(snap.landed_state), "ready": snap.ready_to_arm, "alive": snap.alive,
        "pos": list(snap.position), "vel": list(snap.velocity),
        "att": [snap.roll, snap.pitch, snap.yaw, snap.roll_rate, snap.pitch_rate,
                snap.yaw_rate],
        "battery": [snap.battery_fraction, snap.battery_voltage_v, snap.battery_current_a],
        "home": list(snap.home_position),
    }


def fly(
    ap: Autopilot, seconds: float, script: Script,
    each_step: Callable[[Autopilot], None] | None = None,
) -> dict[str, Any]:
    """Fly ``ap`` under ``script``; a sample every RECORD_EVERY steps and every event."""
    samples = [_sample(ap.snapshot())]
    events: list[tuple[float, int, str]] = []
    t = 0.0
    for step in range(round(seconds / DT)):
        script(ap, step, t)
        t = (step + 1) * DT
        ap.step(t, DT)
        if each_step is not None:
            each_step(ap)
        events += [(t, sev, text) for sev, text in ap.drain_events()]
        if (step + 1) % RECORD_EVERY == 0:
            samples.append(_sample(ap.snapshot()))
    return {"samples": samples, "events": [list(e) for e in events]}


def record() -> dict[str, Any]:
    return {name: fly(ap, seconds, script) for name, ap, seconds, script in fleet()}


def _assert_close(actual: Any, expected: Any, where: str) -> None:
    if isinstance(expected, float) and isinstance(actual, float):
        assert math.isclose(actual, expected, rel_tol=0.0, abs_tol=TOLERANCE), (
            f"{where}: {actual!r} != {expected!r}")
    elif isinstance(expected, list):
        assert isinstance(actual, list) and len(actual) == len(expected), where
        for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
            _assert_close(a, e, f"{where}[{i}]")
    elif isinstance(expected, dict):
        assert isinstance(actual, dict) and actual.keys() == expected.keys(), where
        for k in expected:
            _assert_close(actual[k], expected[k], f"{where}.{k}")
    else:
        assert actual == expected, f"{where}: {actual!r} != {expected!r}"


@pytest.mark.parametrize("index", range(len(fleet())), ids=[f[0] for f in fleet()])
def test_scripted_flight_matches_the_recording(index: int) -> None:
    name, ap, seconds, script = fleet()[index]
    expected = json.loads(RECORDING.read_text(encoding="utf-8"))[name]
    actual = json.loads(json.dumps(fly(ap, seconds, script)))  # tuples -> lists, as recorded
    _assert_close(actual["events"], expected["events"], f"{name} events")
    _assert_close(actual["samples"], expected["samples"], f"{name} samples")


if __name__ == "__main__" and sys.argv[1:] == ["--record"]:
    RECORDING.write_text(json.dumps(record(), indent=None, separators=(",", ":")) + "\n",
                         encoding="utf-8")
    print(f"wrote {RECORDING}")
