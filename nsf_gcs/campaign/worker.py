"""Fly one case: what a Dask worker runs (`fly_case`), and what ``--case`` replays
(`fly_case_into`), through the same code.

A lockstep case is a whole SITL flight on its own virtual-time loop in the calling thread
(`lockstep.run`), so it is the same flight in any process; an offline case is the offline
simulation. A worker flies into a temporary folder and returns plain data (the row and the
summary): the client writes the results, so workers need no shared file system.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import socket
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nsf_gcs.campaign.cases import CaseSpec
from nsf_gcs.campaign.outcomes import flight_row, offline_row, refused_row
from nsf_gcs.formation.constraints import InfeasibleReference
from nsf_gcs.formation.references import ReferenceDefinitionError
from nsf_gcs.mission.errors import ConfigError
from nsf_gcs.mission.loader import mission_from_mapping

__all__ = ["CaseResult", "fly_case", "fly_case_into"]


@dataclass(frozen=True)
class CaseResult:
    case_id: str
    row: dict[str, Any]  # the outcome columns (nsf_gcs.campaign.outcomes), wall time included
    summary: dict[str, Any]  # the flight's summary.json
    worker: str  # host:pid that flew it
    log: list[str] = field(default_factory=list)  # the GCS's warnings during the flight


def _fly_lockstep(spec: CaseSpec, out_dir: Path, plots: bool,
                  say: Callable[[str], None] | None) -> tuple[dict[str, Any], dict[str, Any]]:
    import lockstep
    from nsf_gcs.mission.flight import build_flight
    from nsf_gcs.mission.fly import fly

    flight = build_flight([mission_from_mapping(spec.mission, f"case {spec.case_id}")],
                          [f"case {spec.case_id}"])  # fmt: skip
    outcome = lockstep.run(fly(flight, out_dir, sitl=True, lockstep=True, seed=spec.seed,
                               faults=spec.faults, profile_overrides=spec.profile_overrides,
                               plots=plots, say=say))  # fmt: skip
    assert outcome.summary is not None  # fly() always returns one
    return flight_row(outcome.summary), outcome.summary.to_dict()


def _fly_offline(spec: CaseSpec, out_dir: Path,
                 plots: bool) -> tuple[dict[str, Any], dict[str, Any]]:  # fmt: skip
    from nsf_gcs.mission.offline import run_offline

    mission = mission_from_mapping(spec.mission, f"case {spec.case_id}")
    summary = run_offline(mission, out_dir, initial="configured", seed=spec.seed, plots=plots)
    return offline_row(summary), summary.to_dict()


def fly_case_into(spec: CaseSpec, out_dir: Path, *, plots: bool = False,
                  say: Callable[[str], None] | None = None) -> CaseResult:  # fmt: skip
    """Fly `spec` with its results (and plots, if asked) in `out_dir`."""
    started = time.perf_counter()
    try:
        if spec.mode == "offline":
            row, summary = _fly_offline(spec, out_dir, plots)
        else:
            row, summary = _fly_lockstep(spec, out_dir, plots, say)
    except (ConfigError, ReferenceDefinitionError, InfeasibleReference) as exc:
        # The factors made a mission that cannot be flown (an infeasible reference at these
        # gains, say): an outcome of the case, exit 2, not a failure of the machinery.
        row, summary = refused_row(str(exc)), {"exit_code": 2, "exit_reason": str(exc)}
    row["wall_s"] = time.perf_counter() - started
    return CaseResult(spec.case_id, row, summary, f"{socket.gethostname()}:{os.getpid()}")


class _Collector(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(f"{record.levelname.lower()}: {record.getMessage()}")


@contextlib.contextmanager
def _collected_warnings() -> Iterator[list[str]]:
    """The ground station's warnings during the block, kept with the case instead of printed:
    a thousand flights' landing retries on the campaign's terminal would bury its progress."""
    logger = logging.getLogger("nsf_gcs")
    collector = _Collector()
    propagate = logger.propagate
    logger.addHandler(collector)
    logger.propagate = False
    try:
        yield collector.lines
    finally:
        logger.removeHandler(collector)
        logger.propagate = propagate


def fly_case(spec: CaseSpec) -> CaseResult:
    """Fly `spec` in a temporary folder and return its results (a worker's task)."""
    with (_collected_warnings() as lines,
          tempfile.TemporaryDirectory(prefix=f"nsf-case-{spec.case_id}-") as tmp):
        result = fly_case_into(spec, Path(tmp))
    return dataclasses.replace(result, log=lines)
