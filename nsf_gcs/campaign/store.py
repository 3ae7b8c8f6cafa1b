"""The campaign's folder: one file per finished case, written the moment it finishes, and the
table assembled from them.

    DIR/cases/<case_id>.json    a finished case: its labels, its spec, its row, its summary
    DIR/failed/<case_id>.json   a case that could not be run (twice): the error
    DIR/results.csv             one row per case of the campaign (and results.parquet)

A case file is written to a temporary name and renamed, so a campaign killed at any moment
leaves only whole files, and everything that finished stays finished: a re-run into the same
folder skips those cases (and tries the failed ones again). The table holds the cases of the
campaign as it is now: results of cases no longer in it stay on disk but out of the table.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from nsf_gcs.campaign.cases import CaseSpec
from nsf_gcs.campaign.factors import FACTORS
from nsf_gcs.campaign.outcomes import OUTCOME_COLUMNS
from nsf_gcs.campaign.worker import CaseResult
from nsf_gcs.mission.summary import json_safe

__all__ = ["LABEL_COLUMNS", "ResultStore", "parquet_available"]

LABEL_COLUMNS = ("case_id", "mission", "point", "replicate", "seed")


def parquet_available() -> bool:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True


def _write_atomically(path: Path, text: str) -> None:
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_text(text, encoding="utf-8")
    os.replace(temporary, path)


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None  # not a whole file of ours (atomic writes make this someone else's file)
    return data if isinstance(data, dict) else None


class ResultStore:
    """The folder `root` of one campaign (see the module docstring)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.cases_dir = root / "cases"
        self.failed_dir = root / "failed"

    def open(self) -> None:
        self.cases_dir.mkdir(parents=True, exist_ok=True)
        self.failed_dir.mkdir(parents=True, exist_ok=True)

    def done_ids(self) -> set[str]:
        if not self.cases_dir.is_dir():
            return set()
        return {p.stem for p in self.cases_dir.glob("*.json")}

    def result(self, case_id: str) -> dict[str, Any] | None:
        """The stored file of a finished case, or None."""
        return _read_json(self.cases_dir / f"{case_id}.json")

    def write_result(self, spec: CaseSpec, result: CaseResult, attempts: int) -> None:
        row = {**result.row, "attempts": attempts, "worker": result.worker}
        record = {"labels": spec.labels(), "row": row, "log": result.log,
                  "spec": dataclasses.asdict(spec), "summary": result.summary}  # fmt: skip
        _write_atomically(self.cases_dir / f"{spec.case_id}.json",
                          json.dumps(json_safe(record), indent=1) + "\n")
        (self.failed_dir / f"{spec.case_id}.json").unlink(missing_ok=True)

    def write_failure(self, spec: CaseSpec, error: str, attempts: int) -> None:
        record = {"labels": spec.labels(), "error": error, "attempts": attempts,
                  "spec": dataclasses.asdict(spec)}  # fmt: skip
        _write_atomically(self.failed_dir / f"{spec.case_id}.json",
                          json.dumps(json_safe(record), indent=1) + "\n")

    def rows(self, specs: Iterable[CaseSpec]) -> list[dict[str, Any]]:
        """The table: one row per case of `specs` that finished or failed, in their order."""
        rows: list[dict[str, Any]] = []
        for spec in specs:
            done = self.result(spec.case_id)
            if done is not None:
                rows.append({**spec.labels(), "status": "done", **done["row"]})
                continue
            failed = _read_json(self.failed_dir / f"{spec.case_id}.json")
            if failed is not None:
                rows.append({**spec.labels(), "status": "failed",
                             "exit_reason": f"not run: {failed['error']}",
                             "attempts": failed["attempts"]})  # fmt: skip
        return rows

    def write_table(self, rows: Sequence[dict[str, Any]],
                    factor_names: Sequence[str]) -> list[Path]:  # fmt: skip
        """results.csv, and results.parquet when pyarrow is installed; the paths written."""
        columns = [*LABEL_COLUMNS, *factor_names, "status", *OUTCOME_COLUMNS]
        table = [{c: _cell(c, row.get(c)) for c in columns} for row in rows]
        written = [self.root / "results.csv"]
        with open(written[0], "w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, columns)
            writer.writeheader()
            writer.writerows({c: "" if v is None else v for c, v in r.items()} for r in table)
        if parquet_available():
            import pyarrow as pa
            import pyarrow.parquet as pq

            path = self.root / "results.parquet"
            pq.write_table(pa.Table.from_pylist(table), path)
            written.append(path)
        return written


def _cell(column: str, value: Any) -> Any:
    factor = FACTORS.get(column)
    if factor is not None and factor.choices is not None and value is not None:
        return str(value)  # outage_vehicle mixes "none" and indices: one type per column
    return value
