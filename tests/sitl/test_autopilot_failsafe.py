"""Failsafes on sim time: offboard loss, manual loss, GCS link loss, low battery."""

from __future__ import annotations

import numpy as np
import pytest
from test_autopilot_quad import DT, OFFBOARD, airborne, make_quad, run, streamer

from sitl.autopilot import Autopilot, CommandResult, FlightMode, LandedState, Severity
from sitl.autopilot.failsafe import (
    AutoDisarmTimer,
    BatteryLevel,
    BatteryMonitor,
    LinkEvent,
    LinkLossMonitor,
)
from sitl.control.setpoint import Setpoint
from sitl.profiles import load_profile


def _offboard_then_silence(ap: Autopilot, loss_s: float) -> tuple[float, float]:
    """Fly offboard with a velocity stream, stop it; return (last setpoint time, switch time)."""
    t = airborne(ap)
    sp = Setpoint(velocity=(0.5, 0.0, 0.0))
    ap.on_offboard_setpoint(t, sp)
    assert ap.set_mode(t, OFFBOARD) is CommandResult.ACCEPTED
    last = [t]

    def each(now: float) -> None:  # a 20 Hz stream that remembers its last send
        if now >= last[0] + 0.05 - 1e-9:
            ap.on_offboard_setpoint(now, sp)
            last[0] = now

    t = run(ap, t, 3.0, each)
    t_last = last[0]
    ap.drain_events()
    while ap.mode is FlightMode.OFFBOARD:
        t = run(ap, t, DT)
        assert t < t_last + loss_s + 1.0
    return t_last, t


@pytest.mark.parametrize("loss_s", [1.0, 0.3])
def test_setpoint_loss_holds_within_com_of_loss_t_plus_one_step(loss_s: float) -> None:
    ap = make_quad()
    if loss_s != 1.0:
        ap.params.set("COM_OF_LOSS_T", loss_s)
    t_last, t_switch = _offboard_then_silence(ap, loss_s)
    assert t_last + loss_s < t_switch <= t_last + loss_s + DT + 1e-9
    assert ap.mode is FlightMode.AUTO_LOITER
    events = ap.drain_events()
    assert (int(Severity.WARNING), "Failsafe: offboard lost, holding") in events
    # Hold: the vehicle brakes and stays put; it does not keep the stale 0.5 m/s.
    t = run(ap, t_switch, 3.0)
    held = ap.snapshot().position
    run(ap, t, 3.0)
    snap = ap.snapshot()
    assert snap.position == pytest.approx(held, abs=0.05)
    assert max(abs(v) for v in snap.velocity) < 0.05


def test_manual_control_loss_falls_back_to_hold() -> None:
    ap = make_quad()
    t = airborne(ap)
    ap.on_manual_control(t, 0, 0, 0, 0)
    assert ap.set_mode(t, FlightMode.MANUAL.custom_mode) is CommandResult.ACCEPTED
    t = run(ap, t, 0.6)  # COM_RC_LOSS_T = 0.5 s without input
    assert ap.mode is FlightMode.AUTO_LOITER
    assert ap.snapshot().landed_state is LandedState.IN_AIR


def test_gcs_heartbeat_loss_lands_only_after_a_first_heartbeat() -> None:
    ap = make_quad()
    t = airborne(ap)
    t = run(ap, t, 12.0)  # no GCS ever heard: no link-loss failsafe
    assert ap.mode is FlightMode.AUTO_LOITER
    hb = [t]

    def heartbeat(now: float) -> None:
        if now >= hb[0]:
            ap.on_gcs_heartbeat(now)
            hb[0] = now + 1.0

    t = run(ap, t, 5.0, heartbeat)
    last_hb = hb[0] - 1.0
    assert ap.mode is FlightMode.AUTO_LOITER
    while ap.mode is FlightMode.AUTO_LOITER:
        t = run(ap, t, DT)
        assert t < last_hb + 12.0
    assert ap.mode is FlightMode.AUTO_LAND
    assert last_hb + 10.0 < t <= last_hb + 10.0 + DT + 1e-9
    texts = [text for _, text in ap.drain_events()]
    assert "Failsafe: GCS link lost, landing" in texts
    run(ap, t, 15.0)
    assert ap.snapshot().landed_state is LandedState.ON_GROUND and not ap.snapshot().armed
    ap.on_gcs_heartbeat(t + 15.0)
    run(ap, t + 15.0, DT)
    assert "GCS link regained" in [text for _, text in ap.drain_events()]


def test_nav_dll_act_hold_and_disabled() -> None:
    for action, expected in ((1, FlightMode.AUTO_LOITER), (0, FlightMode.POSCTL)):
        ap = make_quad()
        ap.params.set("NAV_DLL_ACT", action)
        ap.params.set("COM_DL_LOSS_T", 5)
        t = airborne(ap)
        ap.set_mode(t, FlightMode.POSCTL.custom_mode)
        ap.on_gcs_heartbeat(t)
        run(ap, t, 6.0)
        assert ap.mode is expected
        assert any("GCS link lost" in text for _, text in ap.drain_events())


def test_low_battery_injected_lands() -> None:
    ap = make_quad()
    t = airborne(ap)
    ap.inject_battery_fraction(0.12)
    t = run(ap, t, DT)
    assert ap.mode is FlightMode.AUTO_LOITER  # LOW is a warning only
    assert "Low battery: 12% remaining" in [text for _, text in ap.drain_events()]
    ap.inject_battery_fraction(0.05)
    t = run(ap, t, DT)
    assert ap.mode is FlightMode.AUTO_LAND
    events = ap.drain_events()
    assert (int(Severity.CRITICAL), "Failsafe: battery critical (5%), landing") in events
    run(ap, t, 15.0)
    snap = ap.snapshot()
    assert snap.landed_state is LandedState.ON_GROUND and not snap.armed
    assert not snap.ready_to_arm
    assert ap.arm(t + 15.0) is CommandResult.DENIED  # below BAT_LOW_THR


def test_battery_drained_in_flight_triggers_land() -> None:
    # 100 mAh at 30 %: about 16 s of flight at 5 A before BAT_CRIT_THR (7 %).
    ap = Autopilot("quad", load_profile("ardrone2", {"battery_capacity_mah": 100.0,
                                                      "battery_initial_fraction": 0.3}),
                   rng=np.random.default_rng(3))
    t = airborne(ap)
    while ap.mode is not FlightMode.AUTO_LAND:
        t = run(ap, t, 0.1)
        assert t < 30.0
    assert ap.snapshot().battery_fraction < 0.07
    assert ap.snapshot().landed_state is LandedState.LANDING


def test_rover_failsafes_stop_instead_of_landing() -> None:
    ap = Autopilot("rover", load_profile("pioneer3dx", {}), rng=np.random.default_rng(0))
    sp = Setpoint(velocity=(0.5, 0.0, 0.0))
    ap.on_offboard_setpoint(0.0, sp)
    ap.set_mode(0.0, OFFBOARD)
    ap.arm(0.0)
    ap.on_gcs_heartbeat(0.0)
    t = run(ap, 0.0, 3.0, streamer(ap, sp))
    ap.inject_battery_fraction(0.05)
    t = run(ap, t, DT, streamer(ap, sp))
    assert ap.mode is FlightMode.AUTO_LOITER and ap.snapshot().armed
    run(ap, t, 2.0)
    assert max(abs(v) for v in ap.snapshot().velocity) < 0.01


def test_detectors_report_each_episode_once() -> None:
    link = LinkLossMonitor()
    assert link.poll(100.0, 10.0) is None  # never seen
    link.heartbeat(0.0)
    assert link.poll(10.0, 10.0) is None
    assert link.poll(10.1, 10.0) is LinkEvent.LOST and link.poll(11.0, 10.0) is None
    assert link.lost
    link.heartbeat(12.0)
    assert not link.lost
    assert link.poll(12.0, 10.0) is LinkEvent.REGAINED and link.poll(12.1, 10.0) is None
    assert link.poll(22.5, 10.0) is LinkEvent.LOST
    bat = BatteryMonitor()
    assert bat.check(0.5, 0.15, 0.07) is None
    assert bat.check(0.14, 0.15, 0.07) is BatteryLevel.LOW
    assert bat.check(0.16, 0.15, 0.07) is None  # no flapping back
    assert bat.check(0.13, 0.15, 0.07) is None
    assert bat.check(0.06, 0.15, 0.07) is BatteryLevel.CRITICAL
    timer = AutoDisarmTimer()
    timer.armed(0.0)
    assert timer.update(1.0, False, 2.0, 10.0) is None
    assert timer.update(5.0, True, 2.0, 10.0) is None
    assert timer.update(7.0, True, 2.0, 10.0) is not None
