"""The mission runner: one flight as a sequence of phases (see `flight_runner`)."""

from nsf_gcs.mission.runner.context import FlightPhase, ProgressFn
from nsf_gcs.mission.runner.flight_runner import FlightRunner
from nsf_gcs.mission.runner.operator import OperatorChannel

__all__ = ["FlightPhase", "FlightRunner", "OperatorChannel", "ProgressFn"]
