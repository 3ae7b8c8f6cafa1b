"""The emulator's hot-path shortcuts give exactly what the general code gives.

- sitl.mavlink.framing frames flat telemetry byte for byte as pymavlink's pack does;
- the plain-float estimates of the plants carry the same values (and noise draws) as the
  numpy states, and the controllers command the same from either.
"""

from __future__ import annotations

import asyncio
import math
import random
from typing import Any

import numpy as np
import pytest
from build_under_test import needs_plain
from pymavlink.dialects.v20 import common

from sitl.autopilot import Autopilot
from sitl.autopilot.types import CommandResult, LandedState, VehicleSnapshot
from sitl.clock import SimClock
from sitl.control.setpoint import Setpoint
from sitl.faults import VehicleFaultSpec
from sitl.kinds.quad.control import QuadOnboardController
from sitl.kinds.quad.guidance import SpeedLimiter
from sitl.kinds.quad.plant import QuadCommand, QuadEstimate, QuadrotorPlant
from sitl.kinds.quad.profile import QuadParams
from sitl.kinds.rover.control import RoverOnboardController
from sitl.kinds.rover.plant import RoverEstimate, RoverPlant
from sitl.kinds.rover.profile import RoverParams
from sitl.mavlink import endpoint as endpoint_module
from sitl.mavlink import framing
from sitl.mavlink import telemetry as tm
from sitl.mavlink.endpoint import VehicleEndpoint
from sitl.mavlink.framing import FlatCodec, FramingError
from sitl.mavlink.lean_decode import LeanCodec
from sitl.mavlink.setpoints import PositionTarget, SetpointError, decode_position_target
from sitl.profiles import load_profile

CTX = tm.TelemetryContext(7, 47.397742, 8.545594, 488.0, lambda t: int(1.7e15 + t * 1e6))


def random_snapshot(rnd: random.Random, k: int) -> VehicleSnapshot:
    def r(scale: float) -> float:
        return rnd.uniform(-scale, scale)

    return VehicleSnapshot(
        time_boot_s=rnd.uniform(0.0, 5e6), kind=rnd.choice(["quad", "rover"]),
        mav_type=rnd.choice([2, 10]),
        armed=rnd.random() < 0.5, custom_mode=rnd.choice([0, 196608, 393216, 0x04040000]),
        mode_name="X", landed_state=LandedState(rnd.randint(0, 4)),
        # Zeros make trailing payload bytes zero: the MAVLink 2 truncation must match too.
        position=(r(500), r(500), r(50)) if k % 4 else (0.0, 0.0, 0.0),
        velocity=(r(5), r(5), r(2)) if k % 3 else (0.0, 0.0, 0.0),
        roll=r(1), pitch=r(1), yaw=r(7), roll_rate=r(2), pitch_rate=r(2),
        yaw_rate=r(2) if k % 2 else 0.0, battery_fraction=rnd.random(),
        battery_voltage_v=rnd.uniform(9, 13), battery_current_a=rnd.uniform(0, 6),
        home_position=(r(10), r(10), 0.0), ready_to_arm=rnd.random() < 0.5, alive=True,
    )


def test_flat_frames_are_byte_identical_to_pymavlink() -> None:
    codec = FlatCodec(tm.FLAT_CLASSES)
    mav = common.MAVLink(None, CTX.sysid, 1)
    rnd = random.Random(7)
    weird = random_snapshot(rnd, 1)._replace(
        position=(1e12, -1e12, math.nan), velocity=(math.inf, 0.0, 0.0),
        battery_voltage_v=math.nan, battery_fraction=7.0, yaw=1e9)
    snaps = [random_snapshot(rnd, k) for k in range(400)] + [weird]
    for snap in snaps:
        for msg_id, fields in tm.FLAT_FIELDS.items():
            expected = tm.BUILDERS[msg_id](snap, CTX).pack(mav)  # type: ignore[attr-defined]
            assert codec.frame(msg_id, fields(snap, CTX), mav.seq, CTX.sysid, 1) == expected
            mav.seq = (mav.seq + 1) & 0xFF


def test_frame_crc_is_pymavlinks_with_or_without_fastcrc() -> None:
    rnd = random.Random(5)
    for n in range(0, 300, 7):
        data = bytes(rnd.randrange(256) for _ in range(n))
        start = framing._CRC_INIT
        assert framing.crc16(data, start) == framing._x25crc(data, start) == (
            common.x25crc(data).crc)
        head, tail = data[: n // 3], data[n // 3:]  # continued, as frame() does
        assert framing.crc16(tail, framing.crc16(head, start)) == common.x25crc(data).crc
        assert framing._x25crc(tail, framing._x25crc(head, start)) == common.x25crc(data).crc


def test_flat_frames_parse_back_with_the_fields_given() -> None:
    codec = FlatCodec(tm.FLAT_CLASSES)
    frame = codec.frame(common.MAVLINK_MSG_ID_ATTITUDE, (1234, 0.5, -0.25, 3.0, 0.0, 0.0, 0.0),
                        9, 7, 1)
    msgs = common.MAVLink(None, 255, 190).parse_buffer(frame)
    assert msgs is not None and len(msgs) == 1
    m = msgs[0]
    assert (m.get_srcSystem(), m.get_srcComponent(), m.get_seq()) == (7, 1, 9)
    assert (m.time_boot_ms, m.roll, m.pitch, m.yaw) == (1234, 0.5, -0.25, 3.0)


def test_flat_codec_refuses_messages_with_arrays_or_strings() -> None:
    with pytest.raises(FramingError, match="BATTERY_STATUS"):
        FlatCodec([common.MAVLink_battery_status_message])
    with pytest.raises(FramingError, match="STATUSTEXT"):
        FlatCodec([common.MAVLink_statustext_message])
    with pytest.raises(KeyError):
        FlatCodec([common.MAVLink_attitude_message]).frame(
            common.MAVLINK_MSG_ID_HEARTBEAT, (2, 12, 0, 0, 3, 3), 0, 1, 1)


def noisy_quad_params() -> QuadParams:
    p = load_profile("ardrone2", {"position_noise_std_m": 0.05, "velocity_noise_std_m_s": 0.05,
                                  "wind_gust_std_m_s": 0.5})
    assert isinstance(p, QuadParams)
    return p


def test_quad_estimate_equals_measured_state_and_draws_the_same_noise() -> None:
    params = noisy_quad_params()
    a = QuadrotorPlant(params, (1.0, 2.0, 0.0), 0.3, np.random.default_rng(4))
    b = QuadrotorPlant(params, (1.0, 2.0, 0.0), 0.3, np.random.default_rng(4))
    cmd = QuadCommand(pitch=-0.3, roll=0.2, climb=0.8, yaw_rate=0.1)
    for _ in range(300):
        a.step(0.005, cmd, True)
        b.step(0.005, cmd, True)
        est, state = a.estimate(), b.measured()
        assert est.to_state().position.tolist() == state.position.tolist()
        assert (est.vx, est.vy, est.vz) == tuple(state.velocity.tolist())
        assert (est.ax, est.ay, est.az) == tuple(state.acceleration.tolist())
        assert (est.roll, est.pitch, est.yaw, est.yaw_rate, est.on_ground) == (
            state.roll, state.pitch, state.yaw, state.yaw_rate, state.on_ground)
    assert not a.on_ground


def test_quad_controller_commands_the_same_from_estimate_or_state() -> None:
    params = noisy_quad_params()
    plant = QuadrotorPlant(params, (0.0, 0.0, 1.0), 0.0, np.random.default_rng(2))
    c1, c2 = QuadOnboardController(params), QuadOnboardController(params)
    sp = Setpoint(position=(2.0, -1.0, 1.5), velocity=(0.1, None, None), yaw=0.5)
    for _ in range(200):
        state = plant.measured()
        cmd = c1.command(state, sp, 0.005)
        assert c2.command_estimate(QuadEstimate.from_state(state), sp, 0.005) == cmd
        plant.step(0.005, cmd, True)


QUAD_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "roll", "pitch", "yaw",
               "roll_rate", "pitch_rate", "yaw_rate", "on_ground", "landed_time_s", "time_s",
               "cos_yaw", "sin_yaw", "tan_roll", "tan_pitch")
ROVER_FIELDS = ("x", "y", "vx", "vy", "heading", "yaw_rate", "linear_m_s", "axle_x", "axle_y",
                "time_s")


def fields(est: object, names: tuple[str, ...]) -> tuple[object, ...]:
    return tuple(getattr(est, n) for n in names)


def quad_commands() -> list[tuple[QuadCommand, bool]]:
    """Climb, fly and turn, motors off in the air (a fall to the ground), rest, climb again."""
    fly = QuadCommand(pitch=-0.4, roll=0.3, climb=0.9, yaw_rate=0.6)
    return ([(fly, True)] * 400 + [(QuadCommand(pitch=0.5, yaw_rate=-1.0), False)] * 300
            + [(QuadCommand(climb=0.05), True)] * 50 + [(fly, True)] * 100)


@pytest.mark.parametrize("noisy", [False, True])
def test_quad_live_estimate_is_the_estimate_in_a_record_refreshed_in_place(noisy: bool) -> None:
    params = noisy_quad_params() if noisy else load_profile("ardrone2", {})
    assert isinstance(params, QuadParams)
    a = QuadrotorPlant(params, (1.0, 2.0, 0.0), 0.3, np.random.default_rng(4))
    b = QuadrotorPlant(params, (1.0, 2.0, 0.0), 0.3, np.random.default_rng(4))
    record = a.live_estimate()
    assert fields(record, QUAD_FIELDS) == fields(b.estimate(), QUAD_FIELDS)
    touched_down = False
    for cmd, motors in quad_commands():
        a.step(0.005, cmd, motors)
        b.step(0.005, cmd, motors)
        live = a.live_estimate()
        assert live is record  # no new object per step
        assert fields(live, QUAD_FIELDS) == fields(b.estimate(), QUAD_FIELDS)  # same draws
        # The attitude's trigonometry is the angles' own, through touchdown and ground rest.
        assert (live.cos_yaw, live.sin_yaw) == (math.cos(live.yaw), math.sin(live.yaw))
        assert (live.tan_roll, live.tan_pitch) == (math.tan(live.roll), math.tan(live.pitch))
        touched_down |= live.on_ground
    assert touched_down and not a.on_ground


def test_rover_live_estimate_is_the_estimate_in_a_record_refreshed_in_place() -> None:
    for overrides in ({}, {"position_noise_std_m": 0.02, "velocity_noise_std_m_s": 0.02}):
        params = load_profile("pioneer3dx", overrides)
        assert isinstance(params, RoverParams)
        a = RoverPlant(params, (0.0, 1.0), 0.4, np.random.default_rng(9))
        b = RoverPlant(params, (0.0, 1.0), 0.4, np.random.default_rng(9))
        record = a.live_estimate()
        assert fields(record, ROVER_FIELDS) == fields(b.estimate(), ROVER_FIELDS)
        for k in range(300):
            u, w, motors = (0.5, 0.8, True) if k < 250 else (0.5, 0.8, False)
            a.step(0.005, u, w, motors)
            b.step(0.005, u, w, motors)
            assert a.live_estimate() is record
            assert fields(record, ROVER_FIELDS) == fields(b.estimate(), ROVER_FIELDS)


def test_quad_controller_and_limiter_give_the_same_for_a_kept_or_a_fresh_setpoint() -> None:
    """Both keep what they derived from the last velocity-only setpoint while it is the same
    object: a new object with the same values each step must command exactly the same."""
    params = load_profile("ardrone2", {})
    assert isinstance(params, QuadParams)
    plant = QuadrotorPlant(params, (0.0, 0.0, 1.0), 0.0, np.random.default_rng(2))
    kept_ctrl, fresh_ctrl = QuadOnboardController(params), QuadOnboardController(params)
    kept_lim, fresh_lim = SpeedLimiter(0.5, 1.0), SpeedLimiter(0.5, 1.0)
    phases: list[dict[str, object]] = [
        {"velocity": (1.0, -0.5, 0.3), "acceleration": (0.1, 0.0, None)},
        {"velocity": (4.0, 0.0, 0.0)},  # clipped by the limiter
        {"position": (2.0, 1.0, 2.0), "yaw": 1.0},  # position and yaw: nothing kept
        {"velocity": (1.0, -0.5, 0.3), "yaw_rate": 0.4},
        {"velocity": (0.5, 0.2, 0.0), "yaw": 2.0},  # a yaw target: nothing kept either
    ]
    kept = Setpoint()
    for k in range(1000):
        phase = phases[k // 200]
        if k % 200 == 0:
            kept = Setpoint(**phase)  # type: ignore[arg-type]
        fresh = Setpoint(**phase)  # type: ignore[arg-type]
        # MPC_XY_VEL_MAX lowered for a while: the kept setpoint is clipped then, not after.
        xy_max = 0.8 if 100 <= k < 150 or 700 <= k < 800 else 3.0
        st = plant.live_estimate()
        pos, vel = (st.x, st.y, st.z), (st.vx, st.vy, st.vz)
        a = kept_lim.limit(kept, pos, vel, 0.005, xy_max, 1.0, 1.0)
        b = fresh_lim.limit(fresh, pos, vel, 0.005, xy_max, 1.0, 1.0)
        assert (a.position, a.velocity, a.acceleration, a.yaw, a.yaw_rate) == (
            b.position, b.velocity, b.acceleration, b.yaw, b.yaw_rate)
        assert kept_lim.carrot == fresh_lim.carrot
        cmd = kept_ctrl.normalized_command(st, a, 0.005)
        assert cmd == fresh_ctrl.normalized_command(st, b, 0.005)
        plant.step_normalized(0.005, *cmd, True)
    assert plant.state.position[2] > 1.5


def test_rover_estimate_and_controller_match_the_state_path() -> None:
    params = load_profile("pioneer3dx", {"position_noise_std_m": 0.02,
                                         "velocity_noise_std_m_s": 0.02})
    assert isinstance(params, RoverParams)
    a = RoverPlant(params, (0.0, 1.0), 0.4, np.random.default_rng(9))
    b = RoverPlant(params, (0.0, 1.0), 0.4, np.random.default_rng(9))
    ctrl = RoverOnboardController(params)
    sp = Setpoint(position=(3.0, 2.0, None))
    for _ in range(200):
        est, state = a.estimate(), b.measured()
        assert (est.x, est.y, 0.0) == tuple(state.position.tolist())
        assert (est.vx, est.vy, 0.0) == tuple(state.velocity.tolist())
        assert (est.axle_x, est.axle_y, 0.0) == tuple(state.axle_position.tolist())
        u, w = ctrl.command(state, sp, 0.005)
        assert ctrl.command_estimate(RoverEstimate.from_state(state), sp, 0.005) == (u, w)
        a.step(0.005, u, w, True)
        b.step(0.005, u, w, True)
    assert a.state.position[0] > 0.1


def test_decoded_setpoints_are_valid_and_the_same_from_message_or_position_target() -> None:
    rnd = random.Random(3)
    mav = common.MAVLink(None, 255, 190)
    decoded = 0
    for _ in range(2000):
        mask = rnd.randrange(0, 4096) & ~512
        frame = rnd.choice([1, 8])
        vals = [rnd.uniform(-20.0, 20.0) for _ in range(11)]
        raw = common.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, frame, mask, *vals)
        msg = common.MAVLink(None, 1, 1).parse_buffer(raw.pack(mav))[0]
        target = PositionTarget(frame, mask, *(getattr(msg, n) for n in (
            "x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate")))
        here, yaw = (rnd.uniform(-5, 5), rnd.uniform(-5, 5), rnd.uniform(0, 5)), rnd.uniform(-3, 3)
        try:
            from_target = decode_position_target(target, position_enu_now=here, yaw_enu_now=yaw)
        except SetpointError:
            with pytest.raises(SetpointError):
                decode_position_target(msg, position_enu_now=here, yaw_enu_now=yaw)
            continue
        from_msg = decode_position_target(msg, position_enu_now=here, yaw_enu_now=yaw)
        assert from_msg == from_target
        # The decoder's trusted construction holds what the validating constructor accepts.
        assert Setpoint(position=from_msg.position, velocity=from_msg.velocity,
                        acceleration=from_msg.acceleration, yaw=from_msg.yaw,
                        yaw_rate=from_msg.yaw_rate) == from_msg
        decoded += 1
    assert decoded > 1000


def _recording_endpoint(sent: list[bytes], **options: Any) -> Any:
    """A quad's endpoint (sysid 1) whose transport appends what it sends to `sent`."""

    class Recorder:
        socket_errors = 0
        local_address = None

        def sendto(self, data: bytes, _addr: Any) -> None:
            sent.append(data)

        def close(self) -> None:
            pass

    async def opener(*_: Any) -> Recorder:
        return Recorder()

    autopilot = Autopilot("quad", load_profile("ardrone2", {}))
    endpoint = VehicleEndpoint(autopilot, sysid=1, clock=SimClock(1.0),
                               sim_now=lambda: autopilot._now, ctx=CTX,
                               **{"rates_hz": {}, **options})  # fmt: skip
    asyncio.run(endpoint.open("127.0.0.1", 14600, 14601, opener))
    return endpoint


def _endpoint_and_sent(lean: bool, monkeypatch: pytest.MonkeyPatch) -> tuple[Any, list[bytes]]:
    """A quad's endpoint on a recording transport; `lean` False turns off the lone-setpoint
    path (every datagram then goes through pymavlink's message and the dispatch table)."""
    if not lean:
        monkeypatch.setattr(LeanCodec, "lone_flat_frame", lambda *_: None)
    sent: list[bytes] = []
    return _recording_endpoint(sent), sent


@needs_plain("sitl.autopilot.vehicle")
def test_lone_setpoints_are_handled_as_the_general_path_handles_them(
        monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    gcs = ("127.0.0.1", 14601)
    mav = common.MAVLink(None, 255, 190)
    own = common.MAVLink(None, 1, 1)

    def target(*fields: Any, sender: Any = mav) -> bytes:
        frame: bytes = common.MAVLink_set_position_target_local_ned_message(*fields).pack(sender)
        return frame

    velocity = (1000, 1, 1, 1, 0b110111000111, 0.0, 0.0, 0.0, 1.5, -0.25, 0.1, 0.0, 0.0, 0.0,
                0.0, 0.0)
    datagrams = [
        target(*velocity),
        target(1, 0, 0, 8, 0b100111111000, 1.0, 2.0, -1.0, *[0.0] * 6, 0.5, 0.0),  # body
        target(*velocity[:1], 2, *velocity[2:]),  # another sysid
        target(*velocity[:2], 5, *velocity[3:]),  # another component
        target(*velocity, sender=own),  # our own sysid
        target(*velocity[:8], math.nan, *velocity[9:]),  # refused: NaN
        target(*velocity[:4], 0b110000000111 | 512, *velocity[5:11], 1.0, 0.0, 0.0, 0.0,
               0.0),  # refused: force
        target(*velocity[:1], 0, *velocity[2:]),  # broadcast
    ]
    results = []
    for lean in (False, True):
        with monkeypatch.context() as patch:
            endpoint, sent = _endpoint_and_sent(lean, patch)
            kept = []
            for data in datagrams:
                endpoint._on_datagram(data, gcs)
                kept.append(endpoint.vehicle._offboard_sp)
            # A handler that fails is counted, not raised, on either path.
            patch.setattr(endpoint.vehicle, "on_offboard_setpoint", lambda *_: 1 / 0)
            endpoint._on_datagram(datagrams[0], gcs)
            parser = endpoint._peers.parser_for(gcs)
            results.append((endpoint.counters, kept, sent, endpoint._destinations,
                            parser.total_bytes_received, parser.total_packets_received))
    assert results[0] == results[1]
    counters = results[1][0]
    assert (counters.setpoints, counters.other_target, counters.bad_setpoints,
            counters.handler_errors) == (4, 2, 2, 1)  # the failing one counted first
    assert results[1][2]  # the force refusal's STATUSTEXT


def test_position_only_ticks_send_what_the_snapshot_path_sends(
        monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    """LOCAL_POSITION_NED alone at 50 Hz with ATTITUDE at 10 Hz: the lean ticks (from the
    vehicle's kinematics) against the same flight with every tick built from a snapshot,
    through a NaN-position window of the estimator and the vehicle's death."""
    rates = {common.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0, common.MAVLINK_MSG_ID_ATTITUDE: 10.0}
    faults = VehicleFaultSpec(nan_position_s=((0.3, 0.5),))
    results = []
    for lean in (False, True):
        with monkeypatch.context() as patch:
            if not lean:
                patch.setattr(endpoint_module, "_POSITION_ONLY", [])  # never equal to `due`
            sent: list[bytes] = []
            endpoint = _recording_endpoint(sent, rates_hz=rates, faults=faults)
            autopilot = endpoint.vehicle
            assert autopilot.arm(0.0) == CommandResult.ACCEPTED
            assert autopilot.takeoff(0.0, 3.0) == CommandResult.ACCEPTED
            t = 0.0
            for step in range(200):
                t = (step + 1) * 0.005
                autopilot.step(t, 0.005)
                if step == 150:
                    autopilot.kill(t)
                endpoint.on_step(t)
            results.append((sent, endpoint.dead, endpoint._out.seq, endpoint.counters))
    assert results[0] == results[1]
    assert results[1][1]  # dead
    assert len(results[1][0]) > 30
