"""A campaign from its file to its table and report: which cases are left, flying them on the
cluster, writing each as it finishes, then the table and the report; and one case replayed
alone (`replay_case`), through the same function a worker runs.

Exit codes (`ExitCode`): 0 every case has a result (what the results say is in the report: a
case outside its criteria is a finding, not an error), 2 a bad campaign file, 3 some cases
could not be run (their worker died twice, or they raised): recorded as failed, tried again by
the next run, 4 interrupted (what finished is kept).
"""

from __future__ import annotations

import json
import shlex
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from nsf_gcs.campaign.cases import CaseSpec, build_cases
from nsf_gcs.campaign.cluster import connect, run_cases
from nsf_gcs.campaign.config import Campaign
from nsf_gcs.campaign.outcomes import DETERMINISTIC_COLUMNS
from nsf_gcs.campaign.progress import ProgressLine
from nsf_gcs.campaign.report import write_report
from nsf_gcs.campaign.store import ResultStore
from nsf_gcs.campaign.worker import CaseResult, fly_case_into
from nsf_gcs.mission.errors import ConfigError
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.summary import json_safe

__all__ = ["CampaignRun", "ReplayResult", "replay_case", "replay_command", "run_campaign"]

#: Called after each case is recorded, with the case and "done" or "failed".
CaseObserver = Callable[[CaseSpec, str], None]


@dataclass
class CampaignRun:
    total: int
    skipped: int  # finished by an earlier run
    flown: int = 0
    failed: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    tables: list[Path] = field(default_factory=list)
    report: Path | None = None

    @property
    def exit_code(self) -> ExitCode:
        if self.interrupted:
            return ExitCode.INTERRUPTED
        return ExitCode.VEHICLE_FAILURE if self.failed else ExitCode.OK


def replay_command(campaign_arg: str, out_dir: Path, case_id: str) -> str:
    """The command that flies case `case_id` alone, exactly as the campaign flew it."""
    return (f"nsf-gcs campaign {shlex.quote(campaign_arg)} --out {shlex.quote(str(out_dir))} "
            f"--case {case_id}")


def run_campaign(campaign: Campaign, out_dir: Path, *, campaign_arg: str,
                 workers: int | None = None, scheduler: str | None = None,
                 stream: TextIO | None = None,
                 observer: CaseObserver | None = None) -> CampaignRun:  # fmt: skip
    """Fly every case of `campaign` not finished in `out_dir` yet, on a local cluster of
    `workers` processes or on the scheduler at `scheduler`; then write the table and report.
    `campaign_arg` is how the user named the campaign (for the replay commands)."""
    specs = build_cases(campaign)
    store = ResultStore(out_dir)
    store.open()
    done = store.done_ids()
    todo = [s for s in specs if s.case_id not in done]
    run = CampaignRun(total=len(specs), skipped=len(specs) - len(todo))
    progress = ProgressLine(campaign.name, len(specs), run.skipped, stream=stream)
    progress.show(force=True)

    def finished(spec: CaseSpec, result: CaseResult, attempts: int) -> None:
        store.write_result(spec, result, attempts)
        run.flown += 1
        progress.case_finished(bool(result.row.get("passed")))
        if observer is not None:
            observer(spec, "done")

    def failed(spec: CaseSpec, error: str, attempts: int) -> None:
        store.write_failure(spec, error, attempts)
        run.failed += 1
        progress.case_failed()
        if observer is not None:
            observer(spec, "failed")

    started = time.monotonic()
    try:
        if todo:
            with connect(workers, scheduler) as client:
                run_cases(client, todo, on_done=finished, on_failed=failed)
    except KeyboardInterrupt:
        run.interrupted = True
    finally:
        run.wall_s = time.monotonic() - started
        progress.close()
        rows = store.rows(specs)
        run.tables = store.write_table(rows, list(campaign.domains))
        run.report = write_report(
            campaign, rows, out_dir, total=len(specs), flown_now=run.flown + run.failed,
            wall_s=run.wall_s, replay=lambda case_id: replay_command(campaign_arg, out_dir,
                                                                     case_id))  # fmt: skip
    return run


@dataclass(frozen=True)
class ReplayResult:
    spec: CaseSpec
    result: CaseResult
    out_dir: Path
    #: Columns whose value differs from the campaign's stored result (None: none stored).
    differences: dict[str, tuple[Any, Any]] | None


def _comparable(row: dict[str, Any]) -> dict[str, Any]:
    # What was stored went through JSON: compare the new row the same way.
    return {c: v for c, v in json.loads(json.dumps(json_safe(row))).items()
            if c in DETERMINISTIC_COLUMNS}  # fmt: skip


def replay_case(campaign: Campaign, out_dir: Path, case_id: str, *,
                say: Callable[[str], None] | None = None) -> ReplayResult:  # fmt: skip
    """Fly case `case_id` of `campaign` alone, with plots and logs in out_dir/replay/<id>,
    and compare it with what the campaign recorded in `out_dir`."""
    specs = {s.case_id: s for s in build_cases(campaign)}
    spec = specs.get(case_id)
    if spec is None:
        raise ConfigError(f"{campaign.source}: no case {case_id} in this campaign "
                          f"({len(specs)} cases; their ids are in results.csv)")
    target = out_dir / "replay" / case_id
    result = fly_case_into(spec, target, plots=True, say=say)
    stored = ResultStore(out_dir).result(case_id)
    differences = None
    if stored is not None:
        now, then = _comparable(result.row), _comparable(stored["row"])
        differences = {c: (then.get(c), now.get(c)) for c in DETERMINISTIC_COLUMNS
                       if then.get(c) != now.get(c)}  # fmt: skip
    return ReplayResult(spec, result, target, differences)
