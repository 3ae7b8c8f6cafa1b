"""The factors a campaign can vary: their names, units, allowed values, and their domains.

A factor in a campaign file is one value (held fixed, still a column of the table), a list of
levels, or a range ``{ min = a, max = b }`` (random and Latin-hypercube designs draw in it; a
grid needs ``levels = n`` evenly spaced values). `Domain` is that, normalized. Where a factor
acts on a flight (mission copy, emulator faults, profile overrides) is `cases`' business; this
module only knows what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, get_args

from nsf_gcs.mission.model import SetpointName
from nsf_gcs.mission.simulate import INITIAL_MODES

__all__ = ["FACTORS", "LAYOUTS", "NO_OUTAGE", "SETPOINTS", "Domain", "Factor", "Level"]

Level = float | int | str
LAYOUTS: Final = INITIAL_MODES  # the offline simulation's start layouts (campaign.layouts)
SETPOINTS: Final = get_args(SetpointName)
NO_OUTAGE: Final = "none"


@dataclass(frozen=True)
class Factor:
    """What a factor means and which values it takes: `choices` for a categorical one, the
    closed range [`low`, `high`] (`low` excluded with `low_open`) for a numeric one."""

    name: str
    doc: str
    choices: tuple[Level, ...] | None = None
    low: float = 0.0
    high: float = math.inf
    low_open: bool = False
    #: Acts on the emulator or the GCS's link: meaningless for the offline simulation.
    flight_only: bool = True

    @property
    def numeric(self) -> bool:
        return self.choices is None

    def check(self, value: Level) -> None:
        """Raise ValueError saying what is allowed when `value` is not."""
        if self.choices is not None:
            if value not in self.choices or isinstance(value, bool):
                allowed = ", ".join(repr(c) for c in self.choices)
                raise ValueError(f"{value!r} is not a level of {self.name} (allowed: {allowed})")
            return
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{self.name} takes numbers, got {value!r}")
        below = value <= self.low if self.low_open else value < self.low
        if not math.isfinite(value) or below or value > self.high:
            opening = "(" if self.low_open else "["
            raise ValueError(f"{value!r} is outside {self.name}'s range "
                             f"{opening}{self.low:g}, {self.high:g}] ({self.doc})")


def _numeric(name: str, doc: str, low: float, high: float, *, low_open: bool = False,
             flight_only: bool = True) -> Factor:  # fmt: skip
    return Factor(name, doc, None, low, high, low_open, flight_only)


#: Every factor, in the order of the table's columns and of the design's axes.
FACTORS: Final[dict[str, Factor]] = {f.name: f for f in (
    Factor("start_layout", "where the vehicles start (see nsf_gcs.campaign.layouts)", LAYOUTS,
           flight_only=False),
    _numeric("wind_speed_m_s", "mean wind speed on the quads, m/s", 0.0, 20.0),
    _numeric("wind_from_deg", "compass direction the wind comes from, deg (0 north, 90 east)",
             0.0, 360.0),
    _numeric("gust_std_m_s", "gust standard deviation per horizontal axis, m/s", 0.0, 10.0),
    _numeric("gust_time_constant_s", "gust correlation time, s", 0.05, 60.0),
    _numeric("position_noise_std_m", "measured position noise per axis, m", 0.0, 5.0),
    _numeric("velocity_noise_std_m_s", "measured velocity noise per axis, m/s", 0.0, 5.0),
    _numeric("latency_s", "one-way link latency, both directions, every vehicle, s", 0.0, 5.0),
    _numeric("jitter_s", "link latency jitter (standard deviation), s", 0.0, 5.0),
    _numeric("loss_rate", "fraction of datagrams lost, both directions, every vehicle",
             0.0, 1.0),
    Factor("outage_vehicle", "the vehicle (0-based index in the mission's [[vehicles]]) whose "
           "links both go silent, or 'none'", (NO_OUTAGE, 0, 1, 2)),
    _numeric("outage_start_s", "when the outage starts, flight clock s (the emulator's time: "
             "take-off and form-up come first)", 0.0, 3600.0),
    _numeric("outage_duration_s", "how long the outage lasts, s", 0.0, 600.0, low_open=True),
    _numeric("saturation", "controller saturation L of every variable, m/s or rad/s",
             0.0, 100.0, low_open=True, flight_only=False),
    _numeric("slope", "controller slope k of every variable, 1/s", 0.0, 100.0, low_open=True,
             flight_only=False),
    Factor("setpoint", "what the GCS sends ([runtime] setpoint)", SETPOINTS),
)}

#: A factor that means something only with another one (an error otherwise).
REQUIRES: Final = {
    "wind_from_deg": "wind_speed_m_s",
    "gust_time_constant_s": "gust_std_m_s",
    "jitter_s": "latency_s",
    "outage_start_s": "outage_vehicle",
    "outage_duration_s": "outage_vehicle",
}
#: ... and the other way round: an outage needs its time and length.
NEEDS: Final = {"outage_vehicle": ("outage_start_s", "outage_duration_s")}


@dataclass(frozen=True)
class Domain:
    """A factor's values in a campaign: `levels` (discrete), or the range [`low`, `high`]
    (continuous: drawn in by random and Latin-hypercube designs)."""

    factor: Factor
    levels: tuple[Level, ...] | None = None
    low: float | None = None
    high: float | None = None

    @property
    def continuous(self) -> bool:
        return self.levels is None

    @property
    def varied(self) -> bool:
        return self.levels is None or len(self.levels) > 1

    @classmethod
    def of_levels(cls, factor: Factor, levels: Sequence[Level]) -> Domain:
        for level in levels:
            factor.check(level)
        if len(set(levels)) != len(levels):
            raise ValueError(f"{factor.name}: a level is given twice in {list(levels)}")
        return cls(factor, levels=tuple(levels))

    @classmethod
    def of_range(cls, factor: Factor, low: float, high: float,
                 grid_levels: int | None) -> Domain:  # fmt: skip
        if not factor.numeric:
            raise ValueError(f"{factor.name} is categorical: give its levels as a list")
        factor.check(low)
        factor.check(high)
        if not low < high:
            raise ValueError(f"{factor.name}: a range needs min < max, got {low:g}, {high:g}")
        if grid_levels is None:
            return cls(factor, low=float(low), high=float(high))
        step = (high - low) / (grid_levels - 1)
        return cls(factor, levels=tuple(round_level(low + k * step)
                                        for k in range(grid_levels)))  # fmt: skip

    def at(self, u: float) -> Level:
        """The value at quantile `u` in [0, 1): a level (levels equally likely) or a point of
        the range."""
        if self.levels is not None:
            return self.levels[min(int(u * len(self.levels)), len(self.levels) - 1)]
        assert self.low is not None and self.high is not None
        return round_level(self.low + u * (self.high - self.low))


def round_level(value: float) -> float:
    """Drawn or spaced values to 6 significant digits: readable in the table and the same in
    every process (a case's identity is computed from them)."""
    return float(f"{value:.6g}")
