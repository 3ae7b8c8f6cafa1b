"""``nsf-gcs campaign``: run a campaign, list its cases, or replay one case alone."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from nsf_gcs.campaign.cases import build_cases
from nsf_gcs.campaign.config import load_campaign
from nsf_gcs.campaign.library import campaign_path
from nsf_gcs.campaign.runner import replay_case, replay_command, run_campaign
from nsf_gcs.campaign.store import ResultStore, parquet_available
from nsf_gcs.mission.errors import ConfigError

__all__ = ["campaign_command"]


def _dry_run(arg: str, out: Path) -> int:
    campaign = load_campaign(campaign_path(arg))
    specs = build_cases(campaign)
    done = ResultStore(out).done_ids()
    for spec in specs:
        factors = ", ".join(f"{k} = {v}" for k, v in spec.factors.items())
        mark = "done" if spec.case_id in done else "to fly"
        print(f"{spec.case_id}  {mark:6}  {spec.mission_label} seed {spec.seed}"
              + (f"  {factors}" if factors else ""))
    finished = sum(s.case_id in done for s in specs)
    print(f"campaign {campaign.name}: {len(specs)} cases, {finished} done, "
          f"{len(specs) - finished} to fly")
    return 0


def _replay(arg: str, out: Path, case: str) -> int:
    campaign = load_campaign(campaign_path(arg))
    started = time.monotonic()

    def say(text: str) -> None:
        print(f"[{time.monotonic() - started:7.1f} s] {text}", flush=True)

    replay = replay_case(campaign, out, case, say=say)
    row = replay.result.row
    print(f"case {case}: {replay.spec.mission_label}, seed {replay.spec.seed}, "
          + ", ".join(f"{k} = {v}" for k, v in replay.spec.factors.items()))
    for column in ("rms_centroid_m", "rms_shape_m", "rms_angles_rad", "min_separation_m",
                   "min_altitude_m", "settling_time_s", "holds"):
        value = row.get(column)
        print(f"  {column}: {'-' if value is None else f'{value:.4g}'}")
    print(f"result: exit {row['exit_code']} ({row['exit_reason']}); files in {replay.out_dir}")
    if replay.differences is None:
        print(f"(no result of this case in {out} to compare with)")
    elif replay.differences:
        print("DIFFERS from the campaign's result: " + "; ".join(
            f"{c}: {a!r} then, {b!r} now" for c, (a, b) in replay.differences.items()))
        return 1 if row["exit_code"] == 0 else int(row["exit_code"])
    else:
        print("identical to the campaign's result")
    return int(row["exit_code"])


def campaign_command(arg: str, out: Path, *, workers: int | None = None,
                     scheduler: str | None = None, case: str | None = None,
                     dry_run: bool = False) -> int:  # fmt: skip
    """What ``nsf-gcs campaign`` does; returns its exit code (ConfigError: the caller's 2)."""
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {workers}")
    if dry_run:
        return _dry_run(arg, out)
    if case is not None:
        return _replay(arg, out, case)
    campaign = load_campaign(campaign_path(arg))
    run = run_campaign(campaign, out, campaign_arg=arg, workers=workers, scheduler=scheduler)
    print(f"campaign {campaign.name}: {run.total} cases ({run.skipped} done before, "
          f"{run.flown} flown now, {run.failed} failed)"
          + (" - interrupted" if run.interrupted else ""))
    print("table: " + ", ".join(str(p) for p in run.tables)
          + ("" if parquet_available() else " (no Parquet: pip install 'nsf-gcs[parquet]')"))
    print(f"report: {run.report}")
    print(f"replay one case: {replay_command(arg, out, 'CASE_ID')}")
    if run.failed:
        print(f"nsf-gcs campaign: {run.failed} case(s) could not be run; see {out}/failed/ "
              "(a re-run tries them again)", file=sys.stderr)
    return int(run.exit_code)
