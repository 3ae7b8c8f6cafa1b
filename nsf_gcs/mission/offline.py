"""``nsf-gcs simulate``: check the mission, simulate it offline, write the results.

Order matters: the reference is checked over the whole horizon before anything is simulated,
so an infeasible mission produces no results, only the reason.
"""

from __future__ import annotations

from pathlib import Path

from nsf_gcs.mission.loader import ConfigError
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.results import (
    RunSummary,
    summarize,
    write_summary_json,
    write_timeseries_csv,
)
from nsf_gcs.mission.setup import prepare_mission
from nsf_gcs.mission.simulate import InitialMode, initial_positions, simulate

__all__ = ["run_offline"]


def run_offline(
    mission: Mission,
    out_dir: Path,
    duration_s: float | None = None,
    initial: InitialMode | None = None,
    seed: int | None = None,
    plots: bool = True,
) -> RunSummary:
    """Check, simulate and write ``timeseries.csv``, ``summary.json`` and the PNG plots.

    Raises ``ReferenceDefinitionError`` / ``InfeasibleReference`` for a reference that cannot
    be flown and :class:`ConfigError` for settings that do not fit together.
    """
    duration = mission.mission.duration_s if duration_s is None else duration_s
    if duration < mission.criteria.transient_s:
        raise ConfigError(
            f"duration {duration:g} s is shorter than criteria.transient_s = "
            f"{mission.criteria.transient_s:g} s: nothing would be evaluated"
        )
    prepared = prepare_mission(mission, duration)
    mode = initial or mission.simulation.initial
    chosen_seed = mission.simulation.seed if seed is None else seed
    try:
        x0 = initial_positions(mission, prepared.reference, mode, chosen_seed)
    except ValueError as exc:
        raise ConfigError(f"simulation.initial = {mode!r}: {exc}") from None
    result = simulate(mission, prepared.reference, x0, duration)
    summary = summarize(result, mission.criteria, mission.safety)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_timeseries_csv(result, out_dir / "timeseries.csv")
    write_summary_json(summary, out_dir / "summary.json", {
        "initial": mode,
        "seed": chosen_seed,
        "initial_positions_m": x0.tolist(),
        "sample_time_s": result.dt_s,
        "reference_check": prepared.report.describe(),
    })
    if plots:
        from nsf_gcs.mission.plots import write_plots  # matplotlib only when plotting

        write_plots(result, out_dir)
    return summary
