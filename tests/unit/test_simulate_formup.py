"""Offline form-up from real starts: the start layouts, the take-off, formations flown together,
the safety summary, and a small Monte Carlo of the paper missions (the full one is
tools/monte_carlo_formup.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nsf_gcs.mission.loader import load_mission, mission_from_mapping
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.monte_carlo import START_KINDS, run_monte_carlo, tally
from nsf_gcs.mission.results import summarize
from nsf_gcs.mission.setup import prepare_mission, takeoff_altitudes
from nsf_gcs.mission.simulate import (
    FormationRun,
    initial_positions,
    simulate,
    simulate_formations,
)

MISSIONS = Path(__file__).resolve().parents[2] / "configs" / "missions"
PAPER = ("table1_3uav.toml", "table2_2uav_1ugv.toml", "table3_1uav_2ugv.toml")


def _mission(file: str, **formation: object) -> Mission:
    data = load_mission(MISSIONS / file).model_dump(mode="json", exclude_none=True)
    data["formation"] |= formation
    return mission_from_mapping(data, f"{file} (edited)")


def _paper_law(file: str) -> Mission:
    data = load_mission(MISSIONS / file).model_dump(mode="json", exclude_none=True)
    data["formation"]["controller"]["tasks"] = ["shape_orientation", "centroid"]
    return mission_from_mapping(data, f"{file} (paper's law)")


def test_lined_up_and_collinear_layouts() -> None:
    mission = load_mission(MISSIONS / "table2_2uav_1ugv.toml")
    reference = prepare_mission(mission).reference
    x = initial_positions(mission, reference, "lined_up", spacing_m=2.5, heading_deg=90.0,
                          distance_m=4.0)  # fmt: skip
    np.testing.assert_array_equal(x[:, 2], 0.0)
    np.testing.assert_allclose(np.diff(x, axis=0), [[0.0, 2.5, 0.0]] * 2, atol=1e-12)
    centre = reference.positions(0.0).mean(axis=0)
    # heading +y: its right-hand side is +x
    np.testing.assert_allclose(x[1, :2], centre[:2] + np.array([4.0, 0.0]), atol=1e-12)
    hover = initial_positions(mission, reference, "collinear", altitude_m=1.7)
    assert hover[0, 2] == 0.0 and list(hover[1:, 2]) == [1.7, 1.7]  # R1 is the rover
    with pytest.raises(ValueError, match="closer than \\[safety\\] min_separation_m"):
        initial_positions(mission, reference, "lined_up", spacing_m=0.9)


def test_swapped_deals_vertices_to_the_wrong_vehicles_of_the_same_kind() -> None:
    for file in PAPER:
        mission = load_mission(MISSIONS / file)
        reference = prepare_mission(mission).reference
        vertices = reference.positions(0.0)
        for seed in range(4):
            x = initial_positions(mission, reference, "swapped", seed)
            moved = [not np.allclose(x[i], vertices[i]) for i in range(3)]
            assert sum(moved) >= 2, (file, seed)
            for i, ground in enumerate(mission.ground):
                k = int(np.argmin(np.linalg.norm(vertices - x[i], axis=1)))
                assert np.allclose(x[i], vertices[k]) and mission.ground[k] == ground


def test_quads_on_the_ground_take_off_straight_up_then_the_formation_starts() -> None:
    mission = _mission("table1_3uav.toml", assignment="fixed")
    prepared = prepare_mission(mission)
    x0 = initial_positions(mission, prepared.reference, "lined_up")
    result = simulate(mission, prepared.reference, x0, 20.0)
    takeoff = result.t < 0.0
    targets = takeoff_altitudes(mission, prepared.reference)
    climb = max(t for t in targets if t is not None) / 0.7  # max_climb_m_s
    assert result.takeoff_s == pytest.approx(math.ceil(climb / 0.05 - 1e-9) * 0.05)
    np.testing.assert_allclose(result.x[takeoff][:, :, :2], np.broadcast_to(x0[:, :2],
                               (int(takeoff.sum()), 3, 2)))  # fmt: skip
    assert np.all(np.diff(result.x[takeoff][:, :, 2], axis=0) >= 0.0)  # only up
    np.testing.assert_allclose(result.x[result.t == 0.0][0, :, 2], targets)
    airborne = result.airborne_mask()
    assert not airborne[0].any() and airborne[result.t >= 0.0].all()
    assert result.events[0].startswith(f"t = {-result.takeoff_s:.2f} s: take-off")
    summary = summarize(result, mission.criteria, mission.safety)
    assert summary.min_altitude_m is not None and summary.min_altitude_m >= 0.5
    assert summary.passed
    floor = summary.safety_tasks["altitude_floor"]
    assert floor.closest_m is not None and floor.closest_m >= 0.5
    assert floor.closest_t_s is not None and floor.closest_t_s > -result.takeoff_s


def test_a_collinear_hover_sinks_under_the_papers_law_not_with_the_floor() -> None:
    """Three quads hovering in a line (x = -3, 0, 3 at 1.5 m, the issue's start), Table 1 with
    a 0.6 m floor: the paper's two tasks alone take a quad down to ~0.54 m (the emulator's lag
    took it to 0.47 m in the issue); with the safety tasks it stays above the floor."""
    lows = {}
    for name, base in (("paper", _paper_law("table1_3uav.toml")),
                       ("safe", _mission("table1_3uav.toml", assignment="fixed"))):
        data = base.model_dump(mode="json", exclude_none=True)
        data["safety"]["min_altitude_m"] = 0.6
        mission = mission_from_mapping(data, "floor at 0.6 m")
        prepared = prepare_mission(mission)
        x0 = initial_positions(mission, prepared.reference, "collinear", spacing_m=3.0,
                               distance_m=0.0, altitude_m=1.5)  # fmt: skip
        np.testing.assert_allclose(x0[:, 0], [-3.0, 0.0, 3.0], atol=1e-12)
        result = simulate(mission, prepared.reference, x0, 20.0)
        summary = summarize(result, mission.criteria, mission.safety)
        lows[name] = summary.min_altitude_m
        if name == "safe":
            task = summary.safety_tasks["altitude_floor"]
            active = result.safety_active["altitude_floor"]
            assert task.active_s == pytest.approx(active.sum() * 0.05) and task.active_s > 0
            assert task.first_active_t_s == pytest.approx(float(result.t[active][0]))
            assert task.closest_m == pytest.approx(summary.min_altitude_m)
            assert summary.passed
    assert lows["paper"] is not None and lows["paper"] < 0.6
    assert lows["safe"] is not None and lows["safe"] >= 0.6


def test_formations_flown_together_keep_apart() -> None:
    """Two Table 1 formations whose references overlap (the east one only 0.5 m east of the
    west one; it starts 6 m east): each controller sees the other's robots as obstacles, so no
    two robots come within 1 m; with the paper's law alone they would."""

    def closest(tasks: list[str]) -> float:
        data = load_mission(MISSIONS / "two_formations.toml").model_dump(
            mode="json", exclude_none=True)
        for entry in data["formations"]:
            entry["controller"]["tasks"] = tasks
        data["formations"][1]["reference"]["variables"] = {"xF": "4*t/15 + 0.5"}
        data["vehicles"][3]["initial_position_m"] = [7.5, 0.5, 1.0]
        data["vehicles"][4]["initial_position_m"] = [4.5, 2.0, 1.0]
        data["vehicles"][5]["initial_position_m"] = [5.0, -2.0, 1.0]
        parts = mission_from_mapping(data, "overlapping").split()
        runs = []
        for part in parts:
            prepared = prepare_mission(part)
            runs.append(FormationRun(part, prepared.reference,
                                     initial_positions(part, prepared.reference)))
        results = simulate_formations(runs, 20.0)
        west, east = (r.x for r in results)
        return float(min(np.linalg.norm(west[:, i] - east[:, j], axis=1).min()
                         for i in range(3) for j in range(3)))

    assert closest(["shape_orientation", "centroid"]) < 1.0
    assert closest(["collision_avoidance", "altitude_floor", "geofence", "shape_orientation",
                    "centroid"]) >= 1.0 - 1e-9


def test_formations_simulated_together_need_one_sample_time() -> None:
    data = load_mission(MISSIONS / "two_formations.toml").model_dump(mode="json",
                                                                      exclude_none=True)
    data["formations"][1]["controller"]["sample_time_s"] = 0.02
    parts = mission_from_mapping(data, "two rates").split()
    runs = [FormationRun(p, prepare_mission(p).reference,
                         initial_positions(p, prepare_mission(p).reference)) for p in parts]
    with pytest.raises(ValueError, match="one sample_time_s"):
        simulate_formations(runs, 20.0)


def test_monte_carlo_small() -> None:
    """One start of each kind per paper mission (the full check: tools/monte_carlo_formup.py,
    >= 500 starts): no pair below the minimum separation, no quad below the floor once airborne,
    every run converged."""
    missions = [load_mission(MISSIONS / f) for f in PAPER]
    runs = run_monte_carlo(missions, runs_per_kind=1, first_seed=7)
    assert len(runs) == 3 * len(START_KINDS)
    counts = tally(runs)
    assert (counts.too_close, counts.too_low, counts.not_converged) == (0, 0, 0), [
        (r.mission, r.kind, r.min_separation_m, r.min_altitude_m, r.failed) for r in runs]
    assert counts.worst_separation.min_separation_m >= 1.0
    assert counts.worst_altitude is not None
    assert counts.worst_altitude.min_altitude_m is not None
    assert counts.worst_altitude.min_altitude_m >= 0.5
    lined = [r for r in runs if r.kind == "lined_up"]
    assert all(max(p[2] for p in r.start_m) == 0.0 for r in lined)  # they did take off


def test_safety_arrays_from_per_step_activity_and_a_result_without_safety() -> None:
    from nsf_gcs.formation.controller import TaskActivity
    from nsf_gcs.mission.results import safety_arrays

    steps = [(TaskActivity("a", False, 0, 3.0), TaskActivity("b", True, 1, 0.7)),
             (TaskActivity("a", True, 1, 1.2), TaskActivity("b", False, 0, 0.9))]
    active, closest = safety_arrays(steps)
    assert active["a"].tolist() == [False, True] and active["b"].tolist() == [True, False]
    assert closest["b"].tolist() == [0.7, 0.9]
    assert safety_arrays([]) == ({}, {})
    with pytest.raises(ValueError, match="sample 1 lists safety tasks"):
        safety_arrays([steps[0], steps[1][:1]])
    # a run without safety tasks (the paper's law; or a flown run recorded without them)
    mission = _paper_law("table1_3uav.toml")
    prepared = prepare_mission(mission)
    result = simulate(mission, prepared.reference, initial_positions(mission, prepared.reference),
                      16.0)
    summary = summarize(result, mission.criteria, mission.safety)
    assert result.safety_active == {} and summary.safety_tasks == {}
    assert summary.min_altitude_m == pytest.approx(float(result.x[:, :, 2].min()))
