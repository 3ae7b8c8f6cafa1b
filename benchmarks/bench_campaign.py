"""Campaign throughput: cases per minute on a local Dask cluster of 1 and of 2 worker processes.

The same 32 cases (the shipped small example, two seeds per point: Table 1 shortened to 20 s, a
grid of start layout x packet loss x latency x wind, lockstep SITL flights) are flown into a
fresh folder with 1 worker and with 2, alternately, `--runs` times each (default 3): the figure
is the median over the runs of cases / wall minute from the call to the last case written, the
cluster's start included (a case ends whatever the machine does: lockstep makes every run fly
the same flights). The speed-up of 2 workers over 1 (target >= 1.7x) is the ratio of the
medians. On a shared machine the figures move with its load (the 1-minute load average is
printed with each run); the alternation puts both settings under the same load.

With `--study`, it then flies the full paper study (configs/campaigns/paper_study.toml, 600
cases) once on all cores and prints its wall time; `--study-subset N` flies only the first N of
its cases (every mission's first points, into a fresh folder) and extrapolates, clearly labelled.

    .venv/bin/python benchmarks/bench_campaign.py [--runs 3] [--study | --study-subset 60]
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import statistics
import sys
import tempfile
import time
from pathlib import Path

from nsf_gcs.campaign.cases import build_cases
from nsf_gcs.campaign.cluster import default_workers
from nsf_gcs.campaign.config import Campaign, load_campaign
from nsf_gcs.campaign.library import campaign_path
from nsf_gcs.campaign.runner import run_campaign


def _cases_per_minute(campaign: Campaign, workers: int) -> tuple[float, int]:
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
        started = time.perf_counter()
        run = run_campaign(campaign, Path(tmp), campaign_arg="small_example", workers=workers,
                           stream=io.StringIO())  # fmt: skip
        wall = time.perf_counter() - started
    if run.failed or run.flown != run.total:
        raise SystemExit(f"bench_campaign: {run.failed} failed, {run.flown}/{run.total} flown")
    return 60.0 * run.flown / wall, run.flown


def _load() -> str:
    try:
        return Path("/proc/loadavg").read_text(encoding="utf-8").split()[0]
    except OSError:
        return "?"


def _throughput(runs: int) -> None:
    small = load_campaign(campaign_path("small_example"))
    # Two seeds per point: enough cases that the cluster's start is not most of the figure.
    campaign = dataclasses.replace(small, info=small.info.model_copy(update={"replicates": 2}))
    figures: dict[int, list[float]] = {1: [], 2: []}
    for k in range(runs):
        for workers in (1, 2):
            rate, flown = _cases_per_minute(campaign, workers)
            figures[workers].append(rate)
            print(f"run {k + 1}: {workers} worker(s): {flown} cases, {rate:.1f} cases/min "
                  f"(load average after: {_load()})", flush=True)
    one, two = statistics.median(figures[1]), statistics.median(figures[2])
    print(f"median of {runs} runs: 1 worker {one:.1f} cases/min, 2 workers {two:.1f} "
          f"cases/min: {two / one:.2f}x (target >= 1.7x); min {min(figures[1]):.1f} / "
          f"{min(figures[2]):.1f}")


def _study(subset: int | None) -> None:
    campaign = load_campaign(campaign_path("paper_study"))
    total = len(build_cases(campaign))
    if subset is not None:
        # The first points of every mission: a Latin hypercube's first points are as spread
        # as any others.
        per_mission = max(1, subset // len(campaign.missions))
        campaign = dataclasses.replace(campaign, info=campaign.info.model_copy(
            update={"cases": per_mission}))  # fmt: skip
    workers = default_workers()
    with tempfile.TemporaryDirectory(prefix="bench-study-") as tmp:
        started = time.perf_counter()
        run = run_campaign(campaign, Path(tmp), campaign_arg="paper_study", workers=workers,
                           stream=sys.stdout)  # fmt: skip
        wall = time.perf_counter() - started
    print(f"paper study{'' if subset is None else ' SUBSET'}: {run.flown} cases flown "
          f"({run.failed} failed) on {workers} workers in {wall / 60.0:.1f} min "
          f"({60.0 * run.flown / wall:.1f} cases/min)")
    if subset is not None:
        print(f"EXTRAPOLATED, not measured: the full study's {total} cases would take about "
              f"{total / run.flown * wall / 60.0:.0f} min at this rate (a Latin hypercube of "
              f"{campaign.info.cases} points covers each factor like the full one)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    study = parser.add_mutually_exclusive_group()
    study.add_argument("--study", action="store_true", help="also fly the full paper study")
    study.add_argument("--study-subset", type=int, default=None, metavar="N",
                       help="fly N cases of the paper study and extrapolate")
    args = parser.parse_args()
    print(f"machine: {default_workers()} cores available")
    _throughput(args.runs)
    if args.study or args.study_subset is not None:
        _study(args.study_subset)


if __name__ == "__main__":  # worker processes start by importing this module (spawn)
    main()
