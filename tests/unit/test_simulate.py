"""Offline simulation: the three paper missions converge from perturbed and random starts,
infeasible references are refused before anything is simulated, and the results add up."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nsf_gcs.formation.constraints import InfeasibleReference
from nsf_gcs.formation.kinematics import forward
from nsf_gcs.formation.references import ReferenceDefinitionError
from nsf_gcs.mission.loader import load_mission, mission_from_mapping
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.results import summarize
from nsf_gcs.mission.setup import prepare_mission
from nsf_gcs.mission.simulate import SimulationResult, initial_positions, simulate

MISSIONS = Path(__file__).resolve().parents[2] / "configs" / "missions"
FILES = ("table1_3uav.toml", "table2_2uav_1ugv.toml", "table3_1uav_2ugv.toml")
# Converged means every formation variable within 1e-3 (m or rad) from t = 15 s on; the runs
# are cut at 17 s to keep the suite light (the demo and CLI tests fly whole missions).
CONVERGED_BY_S = 15.0
TOLERANCE = 1e-3
RUN_S = 17.0


def _mission(file: str) -> Mission:
    return load_mission(MISSIONS / file)


def _with_reference(file: str, **variables: str | float) -> Mission:
    data = _mission(file).model_dump(mode="json", exclude_none=True)
    data["formation"]["reference"]["variables"] = variables
    return mission_from_mapping(data, f"{file} (edited)")


def _max_error_after(result: SimulationResult, t0: float) -> float:
    return float(np.abs(result.error[result.t >= t0]).max())


@pytest.mark.parametrize("file", FILES)
@pytest.mark.parametrize(("mode", "seeds"), [("perturbed", (0, 1, 2)), ("random", (0, 1, 2))])
def test_missions_converge(file: str, mode: str, seeds: tuple[int, ...]) -> None:
    mission = _mission(file)
    prepared = prepare_mission(mission, RUN_S)
    for seed in seeds:
        x0 = initial_positions(mission, prepared.reference, mode, seed)  # type: ignore[arg-type]
        start_error = np.abs(prepared.reference.q_ref(0.0) - forward(x0)).max()
        assert start_error > 0.05  # a real transient, not a start on the reference
        result = simulate(mission, prepared.reference, x0, RUN_S)
        assert _max_error_after(result, CONVERGED_BY_S) < TOLERANCE, (mode, seed)
        ground = list(result.ground)
        np.testing.assert_array_equal(result.x[:, ground, 2], 0.0)  # rovers stayed down
        assert np.all(result.velocity[:, ground, 2] == 0.0)


def test_larger_perturbations_from_several_seeds_converge() -> None:
    mission = _mission("table3_1uav_2ugv.toml")
    prepared = prepare_mission(mission, RUN_S)
    for seed in range(10, 14):
        x0 = initial_positions(mission, prepared.reference, "perturbed", seed, perturbation_m=1.5)
        result = simulate(mission, prepared.reference, x0, RUN_S)
        assert _max_error_after(result, CONVERGED_BY_S) < TOLERANCE, seed


def test_configured_start_and_ideal_plant_consistency() -> None:
    mission = _mission("table2_2uav_1ugv.toml")
    prepared = prepare_mission(mission)
    x0 = initial_positions(mission, prepared.reference, "configured")
    np.testing.assert_allclose(x0[0], [0.5, 3.5, 0.0])
    result = simulate(mission, prepared.reference, x0)
    dt = mission.formation.controller.sample_time_s
    assert result.t[-1] == pytest.approx(40.0)
    assert result.t.size == round(40.0 / dt) + 1
    # Perfect velocity tracking: each step moves by the command of the previous sample.
    np.testing.assert_allclose(np.diff(result.x, axis=0), result.velocity[:-1] * dt, atol=1e-12)
    # q is the forward kinematics of x; the reference matches the reference object.
    np.testing.assert_allclose(result.q[123], forward(result.x[123]), atol=1e-12)
    np.testing.assert_allclose(result.q_ref, prepared.reference.q_ref(result.t), atol=1e-12)
    speeds = np.hypot(result.velocity[:, :, 0], result.velocity[:, :, 1])
    for i, vehicle in enumerate(mission.robot_vehicles()):
        assert speeds[:, i].max() <= vehicle.max_speed_m_s + 1e-9
    summary = summarize(result, mission.criteria, mission.safety)
    assert summary.passed
    assert summary.settling_time_s is not None and summary.settling_time_s < CONVERGED_BY_S
    assert max(summary.rms_error.values()) < TOLERANCE


def test_summary_flags_failed_criteria() -> None:
    mission = _mission("table1_3uav.toml")
    prepared = prepare_mission(mission)
    x0 = initial_positions(mission, prepared.reference, "perturbed", 0, perturbation_m=1.0)
    result = simulate(mission, prepared.reference, x0, 20.0)
    data = mission.model_dump(mode="json", exclude_none=True)
    data["criteria"] |= {"transient_s": 0.0, "max_settling_time_s": 1.0}
    strict = mission_from_mapping(data, "strict")
    summary = summarize(result, strict.criteria, strict.safety)
    failed = {c.name for c in summary.criteria if not c.passed}
    assert "settling_time" in failed
    assert failed & {"rms_centroid", "rms_shape", "rms_angles"}  # the transient counts now
    assert not summary.passed
    assert summarize(result, mission.criteria, mission.safety).passed


def test_printed_table2_is_refused_before_simulation() -> None:
    mission = _with_reference("table2_2uav_1ugv.toml", thetaF="-pi/3")
    with pytest.raises(InfeasibleReference) as info:
        prepare_mission(mission)
    message = str(info.value)
    assert "R2 (uav1): altitude" in message
    assert "t = 0.00 s" in message
    assert "below the minimum 0.500 m" in message


def test_explicit_zf_against_the_ground_is_refused() -> None:
    mission = _with_reference("table2_2uav_1ugv.toml", zF="(2*2.828/3)*sin(pi/3)*cos(pi/16)")
    with pytest.raises(ReferenceDefinitionError, match=r"ground robot R1 \(ugv1\).*t = 0\.000 s"):
        prepare_mission(mission)


def test_pioneer_rovers_cannot_fly_table3() -> None:
    data = _mission("table3_1uav_2ugv.toml").model_dump(mode="json", exclude_none=True)
    for vehicle in data["vehicles"][1:]:
        vehicle |= {"profile": "pioneer3dx", "max_speed_m_s": 0.75}
    with pytest.raises(InfeasibleReference, match=r"R2 \(ugv1\): horizontal reference speed"):
        prepare_mission(mission_from_mapping(data, "pioneers"))


@pytest.mark.parametrize("file", FILES)
def test_random_starts_are_proper_triangles_of_the_reference_handedness(file: str) -> None:
    mission = _mission(file)
    reference = prepare_mission(mission).reference
    normal_ref = np.cross(*(reference.positions(0.0)[0] - reference.positions(0.0)[1:]))
    aerial = [not g for g in mission.ground]
    for seed in range(20):
        x0 = initial_positions(mission, reference, "random", seed)
        assert x0[aerial, 2].min() >= mission.safety.min_altitude_m
        assert np.all(x0[list(mission.ground), 2] == 0.0)
        # with the rovers on the ground (a rover's start altitude could flip it)
        assert np.cross(*(x0[0] - x0[1:])) @ normal_ref > 0, seed
        assert 0 < forward(x0)[5] < math.pi
    again = initial_positions(mission, reference, "random", 3)  # seeded: reproducible
    np.testing.assert_array_equal(again, initial_positions(mission, reference, "random", 3))
