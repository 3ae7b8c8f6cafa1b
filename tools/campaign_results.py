"""The fault campaign's results: one `FlightRecord` per flight (read from its summary.json and
logs), one `FaultRow` per fault, the printed table and the JSON.

RMS errors are the flight criteria's values in summary.json (``rms_centroid``, ``rms_shape``,
``rms_angles``: each group's worst variable over the tracking phase); a flight that never
tracked past its transient has none. Link counters are summary.json's ``links`` section as
it is (whatever counters the ground station reports), summed over the vehicles where a
total is shown, and its ``network`` section (all links together). The emulator's counters
are the "vehicle sysid N refused: ..." lines it prints when it stops.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mavlink_peek import MSG_LOCAL_POSITION_NED, iter_tlog

__all__ = ["NOT_RUN", "FaultRow", "FlightRecord", "emulator_refusals", "format_table",
           "log_findings", "tlog_gaps_s"]

PASS, FAIL, NOT_RUN = "PASS", "FAIL", "NOT RUN"


def log_findings(path: Path, limit: int = 12) -> dict[str, Any]:
    """Tracebacks and warning-like lines of a log (the first `limit` distinct ones)."""
    if not path.is_file():
        return {"log": str(path), "missing": True, "tracebacks": 0, "lines": 0, "notable": []}
    lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    notable: list[str] = []
    for line in lines:
        lowered = line.lower()
        if ("traceback" in lowered or "error" in lowered or "warning" in lowered
                or "also heard" in lowered or "bad frame" in lowered
                or "refus" in lowered) and line not in notable:  # fmt: skip
            notable.append(line.strip()[:200])
            if len(notable) >= limit:
                break
    return {"log": str(path), "missing": False, "lines": len(lines),
            "tracebacks": sum("Traceback (most recent call last)" in line for line in lines),
            "notable": notable}  # fmt: skip


_REFUSED = re.compile(r"vehicle sysid (\d+) refused: (.*)$")


def emulator_refusals(path: Path) -> dict[int, dict[str, int]]:
    """Per sysid, what the emulator's vehicle refused (its last "refused:" line, printed
    when the emulator stops; a vehicle that refused nothing has none)."""
    out: dict[int, dict[str, int]] = {}
    if not path.is_file():
        return out
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        match = _REFUSED.search(line)
        if match is None:
            continue
        counts = {}
        for item in match.group(2).split(","):
            name, _, number = item.strip().rpartition(" ")
            if name and number.isdigit():
                counts[name] = int(number)
        out[int(match.group(1))] = counts
    return out


def tlog_gaps_s(path: Path) -> dict[int, float]:
    """Per sysid, the largest interval between two LOCAL_POSITION_NED the ground station
    received (tlog stamps: the flight's clock), from its first to its last."""
    last: dict[int, float] = {}
    gaps: dict[int, float] = {}
    if not path.is_file():
        return gaps
    for stamp, frame in iter_tlog(path):
        if frame.msgid != MSG_LOCAL_POSITION_NED:
            continue
        previous = last.get(frame.sysid)
        if previous is not None:
            gaps[frame.sysid] = max(gaps.get(frame.sysid, 0.0), stamp - previous)
        last[frame.sysid] = stamp
    return gaps


@dataclass
class FlightRecord:
    """One flight as the table needs it."""

    label: str
    out_dir: str
    exit_code: int | None  # None: it did not exit on its own
    exit_reason: str | None = None
    rms_centroid_m: float | None = None
    rms_shape_m: float | None = None
    rms_angle_rad: float | None = None
    holds: int | None = None
    hold_time_s: float | None = None
    links: dict[str, Any] = field(default_factory=dict)
    network: dict[str, Any] = field(default_factory=dict)  # all links together
    limits: dict[str, float] = field(default_factory=dict)  # the criteria's, by name
    logs: list[dict[str, Any]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_summary(cls, label: str, out_dir: Path, exit_code: int | None,
                     summary: dict[str, Any] | None,
                     logs: Sequence[Path] = ()) -> FlightRecord:  # fmt: skip
        record = cls(label, str(out_dir), exit_code, logs=[log_findings(p) for p in logs])
        if summary is None:
            record.exit_reason = "no summary.json"
            return record
        record.exit_reason = summary.get("exit_reason")
        entries = [c for c in summary.get("criteria", []) if isinstance(c, dict)]
        criteria = {c.get("name"): c.get("value") for c in entries}
        record.limits = {str(c["name"]): float(c["limit"]) for c in entries
                         if c.get("name") and isinstance(c.get("limit"), int | float)}
        record.rms_centroid_m = criteria.get("rms_centroid")
        record.rms_shape_m = criteria.get("rms_shape")
        record.rms_angle_rad = criteria.get("rms_angles")
        record.holds = summary.get("holds")
        record.hold_time_s = summary.get("hold_time_s")
        record.links = summary.get("links") or {}
        record.network = summary.get("network") or {}
        return record

    @property
    def tracebacks(self) -> int:
        return sum(int(entry.get("tracebacks", 0)) for entry in self.logs)

    def link_total(self, key: str) -> float:
        """`key` of summary.json's links, summed over the vehicles (0 where absent)."""
        return sum(float(v[key]) for v in self.links.values()
                   if isinstance(v, dict) and isinstance(v.get(key), int | float))


@dataclass
class FaultRow:
    """One line of the table: a fault, its flights, its own figures and the verdict."""

    fault: str
    target: str  # what the issue asks of it
    flights: list[FlightRecord] = field(default_factory=list)
    figures: str = ""  # the fault's own figures, one line
    details: dict[str, Any] = field(default_factory=dict)
    verdict: str = NOT_RUN
    why: str = ""  # why the verdict (or why it could not be run)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _worst(values: Sequence[float | None]) -> str:
    known = [v for v in values if v is not None and math.isfinite(v)]
    return "-" if not known else f"{max(known):.4f}"


def _codes(row: FaultRow) -> str:
    return " ".join("-" if f.exit_code is None else str(f.exit_code) for f in row.flights) or "-"


def format_table(rows: Sequence[FaultRow]) -> str:
    """The table (Markdown): RMS columns are the worst flight's; holds total over flights."""
    head = ("| fault | flights | exit codes | RMS centroid m | RMS shape m | RMS angle rad | "
            "holds (n, s) | figures | verdict |")
    lines = [head, "|" + " --- |" * 9]
    for row in rows:
        flights = row.flights
        holds = [f.holds for f in flights if f.holds is not None]
        hold_time = [f.hold_time_s for f in flights if f.hold_time_s is not None]
        holds_text = "-" if not holds else f"{sum(holds)}, {sum(hold_time):.1f}"
        verdict = row.verdict + (f": {row.why}" if row.why else "")
        lines.append(
            f"| {row.fault} | {len(flights)} | {_codes(row)} | "
            f"{_worst([f.rms_centroid_m for f in flights])} | "
            f"{_worst([f.rms_shape_m for f in flights])} | "
            f"{_worst([f.rms_angle_rad for f in flights])} | {holds_text} | "
            f"{row.figures or '-'} | {verdict} |")
    return "\n".join(lines)
