"""How a flight (or an offline simulation) ended: the exit code, defined once, and the reason.

The exit codes are those of ``nsf-gcs``:

* 0 flown (or simulated) within the mission's pass criteria;
* 1 flown but outside them, or a safety abort (everything landed);
* 2 bad configuration or infeasible reference: the message says what, nothing was armed;
* 3 link or vehicle failure (everything holds or lands), or a failure of the GCS itself;
* 4 interrupted (SIGINT, SIGTERM, SIGHUP, the operator): everything was landed first.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from nsf_gcs.mission.summary import FlightSummary

__all__ = ["ExitCode", "FlightOutcome"]


class ExitCode(enum.IntEnum):
    OK = 0
    CRITERIA = 1
    BAD_CONFIG = 2
    VEHICLE_FAILURE = 3
    INTERRUPTED = 4


@dataclass
class FlightOutcome:
    """The exit code and why; `summary` once the flight got as far as flying."""

    code: ExitCode
    reason: str
    summary: FlightSummary | None = None
