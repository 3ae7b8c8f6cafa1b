"""Campaign files: the shipped ones load; a bad one is refused with exit 2 and a message that
names the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from nsf_gcs.campaign.cases import build_cases
from nsf_gcs.campaign.config import load_campaign
from nsf_gcs.campaign.library import campaign_path, shipped_campaigns
from nsf_gcs.cli import main
from nsf_gcs.mission.errors import ConfigError
from nsf_gcs.mission.library import shipped_mission

HEAD = """
[campaign]
name = "t"
missions = ["table1_3uav"]
"""


def _file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "campaign.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("name", shipped_campaigns())
def test_shipped_campaigns_load(name: str) -> None:
    campaign = load_campaign(campaign_path(name))
    assert len(build_cases(campaign)) >= 8


def test_small_example_is_a_grid_of_sixteen() -> None:
    campaign = load_campaign(campaign_path("small_example"))
    cases = build_cases(campaign)
    assert len(cases) == 16
    assert len({c.case_id for c in cases}) == len({c.seed for c in cases}) == 16


@pytest.mark.parametrize(("body", "expected"), [
    ("[factors]\nwind_sped_m_s = [1.0]", "unknown factor(s) wind_sped_m_s"),
    ("[factors]\nloss_rate = [0.0, 1.5]", "factors.loss_rate: 1.5 is outside loss_rate's range"),
    ("[factors]\nloss_rate = { min = 0.0, max = 0.3 }", "factors.loss_rate: a range in a grid "
                                                        "needs `levels = n`"),
    ("[factors]\nstart_layout = ['configured', 'sideways']", "'sideways' is not a level of "
                                                             "start_layout"),
    ("[factors]\noutage_start_s = 20.0", "factors.outage_start_s: means something only with "
                                         "factors.outage_vehicle"),
    ("[factors]\noutage_vehicle = [1]\noutage_start_s = 20.0",
     "factors.outage_vehicle: needs factors.outage_duration_s too"),
    ("[factors]\nlatency_s = [0.0, 0.0]", "a level is given twice"),
    ("[factors]\nsetpoint = 3.0", "3.0 is not a level of setpoint"),
])
def test_bad_factors_are_named(tmp_path: Path, body: str, expected: str) -> None:
    path = _file(tmp_path, HEAD + body)
    with pytest.raises(ConfigError) as info:
        load_campaign(path)
    assert str(path) in str(info.value)
    assert expected in str(info.value)


@pytest.mark.parametrize(("campaign", "expected"), [
    ('design = "random"', "cases: design = \"random\" needs the number of cases"),
    ("cases = 4", "cases: a grid flies every combination"),
    ("duration_s = 10.0\ntransient_s = 12.0", "transient_s (12) must be below duration_s (10)"),
    ("seeds = 3", "seeds: unknown field"),
    ('mode = "realtime"', "mode: Input should be 'lockstep' or 'offline'"),
])
def test_bad_campaign_settings_are_named(tmp_path: Path, campaign: str, expected: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_campaign(_file(tmp_path, HEAD + campaign + "\n"))
    assert expected in str(info.value)


def test_offline_refuses_factors_it_cannot_apply(tmp_path: Path) -> None:
    path = _file(tmp_path, HEAD + 'mode = "offline"\n[factors]\nloss_rate = [0.0, 0.1]\n'
                                  "slope = [0.5, 1.0]\n")  # fmt: skip
    with pytest.raises(ConfigError) as info:
        load_campaign(path)
    assert "factors.loss_rate: acts on the emulator or the link" in str(info.value)
    assert "slope" not in str(info.value)


def test_missions_are_checked_naming_them(tmp_path: Path) -> None:
    path = _file(tmp_path, '[campaign]\nname = "t"\nmissions = ["no_such_mission"]\n')
    with pytest.raises(ConfigError, match=r"no_such_mission.*cannot read mission file"):
        load_campaign(path)
    (tmp_path / "mine.toml").write_text(
        shipped_mission("table1_3uav").read_text(encoding="utf-8").replace(
            "duration_s = 30.0", "duration_s = 10.0"), encoding="utf-8")
    path = _file(tmp_path, '[campaign]\nname = "t"\nmissions = ["mine.toml"]\n')
    with pytest.raises(ConfigError, match="transient_s 15 s is not below duration_s 10 s"):
        load_campaign(path)  # a mission next to the campaign file, found relative to it


def test_the_command_exits_2_naming_the_field(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    path = _file(tmp_path, HEAD + "[factors]\nloss_rate = [2.0]\n")
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "factors.loss_rate" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # refused before anything was written
    path = _file(tmp_path, "[campaign\n")
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "TOML syntax error" in capsys.readouterr().err
    assert main(["campaign", "small_example", "--out", str(tmp_path), "--workers", "0"]) == 2
