"""A campaign on a real local Dask cluster of two worker processes: one worker is killed
(SIGKILL) while it flies a case, mid-campaign. The killed case is flown again, nothing that had
finished is lost or flown twice, and every row of the table is what the same case flown alone
in this process gives (lockstep makes that exact, the retried case included). A re-run into
the same folder flies nothing; with one case's file removed it flies that one only."""

from __future__ import annotations

import csv
import io
import os
import signal
import time
from pathlib import Path

import pytest
from distributed import Client

from nsf_gcs.campaign.cases import CaseSpec, build_cases
from nsf_gcs.campaign.cluster import local_cluster
from nsf_gcs.campaign.config import load_campaign
from nsf_gcs.campaign.outcomes import DETERMINISTIC_COLUMNS
from nsf_gcs.campaign.runner import run_campaign
from nsf_gcs.campaign.store import ResultStore
from nsf_gcs.campaign.worker import fly_case

pytestmark = pytest.mark.timeout(180)

CAMPAIGN = """
[campaign]
name = "dask_test"
missions = ["table1_3uav"]
seed = 11
duration_s = 8.0
transient_s = 4.0

[factors]
start_layout = ["configured", "random"]
loss_rate = [0.0, 0.1]
latency_s = [0.05]
"""


def _deterministic(row: dict[str, object]) -> dict[str, object]:
    return {c: row.get(c) for c in DETERMINISTIC_COLUMNS}


def _busy_worker(client: Client, timeout_s: float = 30.0) -> str:
    """The address of a worker flying a case (the next case is handed out as a case ends:
    the scheduler may take a moment to assign it)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        busy = [a for a, keys in client.processing().items() if keys]
        if busy:
            return busy[0]
        time.sleep(0.01)
    raise AssertionError(f"no worker was flying a case within {timeout_s} s")


def _kill_a_busy_worker(client: Client) -> list[str]:
    """SIGKILL the process of a worker that is flying a case; the keys it held."""
    pids = client.run(os.getpid)
    address = _busy_worker(client)
    # Frozen first: a case it holds now cannot finish before the kill, and the scheduler has
    # time to hear of one that finished just before (so the keys below are exactly those the
    # kill takes away).
    os.kill(pids[address], signal.SIGSTOP)
    time.sleep(0.5)
    keys = [str(k) for k in client.processing()[address]]
    os.kill(pids[address], signal.SIGKILL)
    return keys


def test_campaign_on_two_workers_survives_a_killed_worker(tmp_path: Path) -> None:
    path = tmp_path / "campaign.toml"
    path.write_text(CAMPAIGN, encoding="utf-8")
    campaign = load_campaign(path)
    specs = build_cases(campaign)
    # Twice the threads: given all at once, dask would put two on a worker; handed out as
    # workers free up (cluster.run_cases), each holds one.
    assert len(specs) == 4
    out = tmp_path / "out"
    store = ResultStore(out)
    finished_before_kill: dict[str, str] = {}
    killed: list[str] = []

    with local_cluster(2) as cluster, Client(cluster) as watcher:

        def observer(spec: CaseSpec, status: str) -> None:
            if not killed:  # right after the first case finished: its peer is mid-flight
                finished_before_kill.update({
                    case_id: (store.cases_dir / f"{case_id}.json").read_text(encoding="utf-8")
                    for case_id in store.done_ids()})
                killed.extend(_kill_a_busy_worker(watcher))

        run = run_campaign(campaign, out, campaign_arg=str(path),
                           scheduler=cluster.scheduler_address, observer=observer)  # fmt: skip

    assert len(killed) == 1  # a worker holds one case at a time: it takes only that one
    assert run.failed == 0 and run.flown == 4 and run.exit_code == 0
    rows = {r["case_id"]: r for r in store.rows(specs)}
    assert len(rows) == 4 and all(r["status"] == "done" for r in rows.values())
    retried = [r for r in rows.values() if r["attempts"] == 2]
    assert [f"case-{r['case_id']}-1" for r in retried] == killed
    for case_id, text in finished_before_kill.items():  # kept, and not flown again
        assert (store.cases_dir / f"{case_id}.json").read_text(encoding="utf-8") == text

    for spec in specs:  # the same cases, each flown alone here
        alone = fly_case(spec)
        assert _deterministic(rows[spec.case_id]) == _deterministic(alone.row), spec.factors
    assert any(r["exit_code"] == 0 for r in rows.values())

    table = list(csv.DictReader(io.StringIO((out / "results.csv").read_text("utf-8"))))
    assert [r["case_id"] for r in table] == [s.case_id for s in specs]
    import pyarrow.parquet as pq

    parquet = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["rms_centroid_m"] for r in parquet] == [rows[s.case_id]["rms_centroid_m"]
                                                      for s in specs]  # fmt: skip
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "## Worst cases" in report and f"--out {out} --case " in report
    assert (out / "report" / "box_loss_rate.png").stat().st_size > 1000

    again = run_campaign(campaign, out, campaign_arg=str(path), workers=2)
    assert (again.skipped, again.flown) == (4, 0)  # nothing left: no cluster started

    lost = specs[3].case_id
    (store.cases_dir / f"{lost}.json").unlink()
    resumed = run_campaign(campaign, out, campaign_arg=str(path), workers=1)  # one case left
    assert (resumed.skipped, resumed.flown, resumed.failed) == (3, 1, 0)
    assert _deterministic(store.rows([specs[3]])[0]) == _deterministic(rows[lost])
