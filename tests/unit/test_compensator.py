"""GCS-side AR.Drone compensator: closes position/velocity loops through the emulator's own
quadrotor plant (tilt-limited, lagging; imported from sitl, in-process: pure physics), with
the MANUAL_CONTROL stick conventions the emulator's MANUAL mode applies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nsf_gcs.runtime.compensator import ArDroneCompensator, CompensatorGains, CompensatorModel
from sitl.kinds.quad.plant import QuadCommand, QuadrotorPlant
from sitl.kinds.quad.profile import QuadParams
from sitl.profiles import load_profile

PHYSICS_DT = 0.005
CONTROL_DT = 1.0 / 30.0


def _fly(comp: ArDroneCompensator, seconds: float, reference, yaw0: float = 0.3):  # type: ignore[no-untyped-def]
    params = load_profile("ardrone2", {})
    assert isinstance(params, QuadParams)
    plant = QuadrotorPlant(params, position=(0.0, 0.0, 1.0), yaw=yaw0)
    errors = []
    steps = round(CONTROL_DT / PHYSICS_DT)
    t = 0.0
    while t < seconds:
        s = plant.measured()
        p_ref, v_ref = reference(t)
        fwd, right, climb, yaw_cw = comp.command(s.position, s.velocity, s.yaw, p_ref, v_ref,
                                                 CONTROL_DT)  # fmt: skip
        for v in (fwd, right, climb, yaw_cw):
            assert -1.0 <= v <= 1.0
        # The emulator's MANUAL mode: forward -> -pitch, right -> +roll, yaw right -> -rate.
        cmd = QuadCommand(pitch=-fwd, roll=right, climb=climb, yaw_rate=-yaw_cw)
        for _ in range(steps):
            plant.step(PHYSICS_DT, cmd, True)
        t += CONTROL_DT
        errors.append(np.linalg.norm(plant.measured().position - p_ref))
    return plant.measured(), np.array(errors)


def test_moves_to_a_point_and_holds_its_heading() -> None:
    comp = ArDroneCompensator()
    target = np.array([2.0, -1.5, 1.8])
    state, _ = _fly(comp, 12.0, lambda t: (target, np.zeros(3)))
    assert np.linalg.norm(state.position - target) < 0.05
    assert np.linalg.norm(state.velocity) < 0.05
    assert state.yaw == pytest.approx(0.3, abs=0.02)  # the yaw it first saw


def test_tracks_a_moving_circle() -> None:
    comp = ArDroneCompensator()
    w, r = 0.25, 3.0  # 0.75 m/s

    def circle(t: float) -> tuple[np.ndarray, np.ndarray]:
        p = np.array([r * math.cos(w * t) - r, r * math.sin(w * t), 1.5])
        v = np.array([-r * w * math.sin(w * t), r * w * math.cos(w * t), 0.0])
        return p, v

    _, errors = _fly(comp, 30.0, circle)
    assert np.sqrt(np.mean(errors[300:] ** 2)) < 0.1  # after the first 10 s


def test_models_and_gains_are_validated() -> None:
    ident = CompensatorModel.identified()
    assert ident.ku[0] == pytest.approx(14.72)
    phys = CompensatorModel.ardrone2()
    assert phys.ku[0] == pytest.approx(9.80665 * math.tan(math.radians(12.0)))
    with pytest.raises(ValueError, match=r"CompensatorModel\.kv"):
        CompensatorModel((1, 1, 1, 1), (1, 0, 1, 1))
    with pytest.raises(ValueError, match=r"CompensatorGains\.ksd"):
        CompensatorGains(ksd=(1, 1, 1, -1))
    with pytest.raises(ValueError, match="dt"):
        ArDroneCompensator().command(np.zeros(3), np.zeros(3), 0.0, np.zeros(3), np.zeros(3), 0)
