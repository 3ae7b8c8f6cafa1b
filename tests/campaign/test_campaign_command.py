"""``nsf-gcs campaign`` end to end in offline mode (the offline simulation per case, on a local
cluster of two workers): the table, the report, the progress lines, --dry-run, and --case,
which replays one case alone and says it is identical to the campaign's result."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from nsf_gcs.cli import main

pytestmark = pytest.mark.timeout(120)

CAMPAIGN = """
[campaign]
name = "offline_test"
missions = ["table1_3uav", "table2_2uav_1ugv"]
mode = "offline"
design = "latin_hypercube"
cases = 4
seed = 3
duration_s = 20.0
transient_s = 10.0

[factors]
start_layout = ["configured", "random", "lined_up", "collinear"]
slope = { min = 0.3, max = 2.0 }
saturation = [1.0, 3.0]

[report]
heatmaps = [["mission", "start_layout"]]
"""


def test_offline_campaign_table_report_and_replay(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "campaign.toml"
    path.write_text(CAMPAIGN, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    assert "campaign offline_test: 8/8 done" in printed  # the last progress line
    assert f"report: {out / 'report.md'}" in printed
    with open(out / "results.csv", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 8
    assert {r["mission"] for r in rows} == {"table1_3uav", "table2_2uav_1ugv"}
    assert {r["start_layout"] for r in rows} == {"configured", "random", "lined_up", "collinear"}
    assert all(r["status"] == "done" and r["exit_code"] in ("0", "1") for r in rows)
    assert all(0.3 <= float(r["slope"]) <= 2.0 for r in rows)
    report = (out / "report.md").read_text(encoding="utf-8")
    for heading in ("### mission", "### start_layout", "### slope", "## Worst cases"):
        assert heading in report
    assert "| pass rate | pass table1_3uav | pass table2_2uav_1ugv |" in report  # per mission
    assert (out / "report" / "heatmap_mission_start_layout.png").is_file()

    assert main(["campaign", str(path), "--out", str(out), "--dry-run"]) == 0
    assert "8 cases, 8 done, 0 to fly" in capsys.readouterr().out

    worst = report.split("## Worst cases")[1].split("`nsf-gcs campaign ")[1].split("`")[0]
    case_id = worst.split("--case ")[1]
    code = main(["campaign", str(path), "--out", str(out), "--case", case_id])
    printed = capsys.readouterr().out
    assert "identical to the campaign's result" in printed
    assert code == int(next(r["exit_code"] for r in rows if r["case_id"] == case_id))
    assert (out / "replay" / case_id / "errors.png").is_file()
    assert main(["campaign", str(path), "--out", str(out), "--case", "000000000000"]) == 2
    assert "no case 000000000000" in capsys.readouterr().err
