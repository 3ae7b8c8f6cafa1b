"""Designs, cases and start layouts: seeds that depend on the case and nothing else, designs
that cover their factors, factors that land where they act."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from nsf_gcs.campaign.cases import CaseSpec, build_cases
from nsf_gcs.campaign.config import load_campaign
from nsf_gcs.campaign.layouts import start_positions
from nsf_gcs.mission.library import shipped_mission
from nsf_gcs.mission.loader import load_mission, mission_from_mapping


def _campaign(tmp_path: Path, body: str, head: str = "") -> list[CaseSpec]:
    path = tmp_path / f"c{abs(hash(body + head))}.toml"
    path.write_text('[campaign]\nname = "t"\nmissions = ["table1_3uav"]\nseed = 5\n' + head
                    + "\n[factors]\n" + body, encoding="utf-8")  # fmt: skip
    return build_cases(load_campaign(path))


def test_a_case_keeps_its_seed_and_id_when_others_come_and_go(tmp_path: Path) -> None:
    few = _campaign(tmp_path, "loss_rate = [0.0, 0.1]\nlatency_s = [0.0, 0.05]")
    more = _campaign(tmp_path, "loss_rate = [0.0, 0.05, 0.1]\nlatency_s = [0.05, 0.0]")
    assert len(few) == 4 and len(more) == 6
    by_id = {c.case_id: c for c in more}
    for case in few:
        assert by_id[case.case_id].seed == case.seed
        assert by_id[case.case_id].factors == case.factors
    replicated = _campaign(tmp_path, "loss_rate = [0.0, 0.1]", head="replicates = 3")
    assert len({c.seed for c in replicated}) == 6
    assert {c.case_id for c in replicated if c.replicate == 0} <= {
        c.case_id for c in _campaign(tmp_path, "loss_rate = [0.0, 0.1, 0.2]")}


def test_random_points_stay_put_when_the_campaign_grows(tmp_path: Path) -> None:
    body = "loss_rate = { min = 0.0, max = 0.3 }\nstart_layout = ['configured', 'random']"
    small = _campaign(tmp_path, body, head='design = "random"\ncases = 5')
    large = _campaign(tmp_path, body, head='design = "random"\ncases = 9')
    assert [c.factors for c in small] == [c.factors for c in large[:5]]
    assert all(0.0 <= float(c.factors["loss_rate"] or 0) <= 0.3 for c in large)


def test_latin_hypercube_covers_each_factor_evenly(tmp_path: Path) -> None:
    cases = _campaign(tmp_path, "latency_s = { min = 0.0, max = 0.2 }\n"
                                "setpoint = ['velocity', 'position_velocity']\n"
                                "outage_vehicle = ['none', 0, 1, 2]\noutage_start_s = 20.0\n"
                                "outage_duration_s = 1.0",
                      head='design = "latin_hypercube"\ncases = 8')  # fmt: skip
    assert len(cases) == 8
    strata = sorted(int(float(c.factors["latency_s"] or 0) / 0.025) for c in cases)
    assert strata == list(range(8))  # one point in each eighth of the range
    assert Counter(c.factors["setpoint"] for c in cases) == {"velocity": 4,
                                                             "position_velocity": 4}
    assert Counter(c.factors["outage_vehicle"] for c in cases) == {"none": 2, 0: 2, 1: 2, 2: 2}


def test_factors_act_where_they_should(tmp_path: Path) -> None:
    (case,) = _campaign(tmp_path, "wind_speed_m_s = 2.0\nwind_from_deg = 270.0\n"
                                  "gust_std_m_s = 0.5\nposition_noise_std_m = 0.01\n"
                                  "loss_rate = 0.1\nlatency_s = 0.05\noutage_vehicle = 1\n"
                                  "outage_start_s = 20.0\noutage_duration_s = 2.0\n"
                                  "saturation = 1.5\nslope = 2.0\nsetpoint = 'manual'")
    assert case.profile_overrides[0] == {"wind_east_m_s": 2.0, "wind_north_m_s": 0.0,
                                         "wind_gust_std_m_s": 0.5,
                                         "position_noise_std_m": 0.01}  # from the west: east
    assert case.faults[0]["uplink"] == {"loss_rate": 0.1, "latency_s": 0.05}
    assert case.faults[1]["downlink"]["outages_s"] == [[20.0, 22.0]]
    assert "outages_s" not in case.faults[2]["uplink"]
    mission = mission_from_mapping(case.mission)
    assert mission.formation.controller.saturation == 1.5
    assert mission.formation.controller.slope == 2.0
    assert mission.runtime.setpoint == "manual"
    table2 = mission_from_mapping({**case.mission})  # the dump validates again as it is
    assert table2 == mission


def test_cases_that_cannot_differ_are_flown_once(tmp_path: Path) -> None:
    cases = _campaign(tmp_path, "outage_vehicle = ['none', 0]\noutage_start_s = [20.0, 25.0]\n"
                                "outage_duration_s = 1.0")  # fmt: skip
    assert len(cases) == 3  # no outage at two start times is one flight
    assert {c.factors["outage_vehicle"] for c in cases} == {"none", 0}


@pytest.mark.parametrize("name", ["table1_3uav", "table2_2uav_1ugv", "table3_1uav_2ugv"])
def test_layouts(name: str) -> None:
    mission = load_mission(shipped_mission(name))
    robots = mission.robot_vehicles()
    lined = np.array(list(start_positions(mission, "lined_up", 0).values()))
    assert np.all(lined[:, 2] == 0.0) and np.all(lined[:, 1] == lined[0, 1])
    assert np.min(np.diff(lined[:, 0])) >= 2.0 - 1e-9
    flat = np.array([start_positions(mission, "collinear", 0)[v.name] for v in robots])
    # The line seen from above (quads hover over it, rovers stand on it): collinear in 3D
    # only when every robot is a quad.
    (ax, ay), (bx, by) = flat[1, :2] - flat[0, :2], flat[2, :2] - flat[0, :2]
    assert abs(ax * by - ay * bx) < 1e-5
    if not any(v.ground for v in robots):
        assert np.linalg.norm(np.cross(flat[1] - flat[0], flat[2] - flat[0])) < 1e-5
    for layout in ("random", "perturbed", "reference", "configured", "collinear"):
        starts = start_positions(mission, layout, 3, airborne=True)
        for vehicle in robots:
            z = starts[vehicle.name][2]
            assert z == 0.0 if vehicle.ground else z >= mission.safety.min_altitude_m
    assert start_positions(mission, "random", 3) != start_positions(mission, "random", 4)
