"""Cases: one flight each, described completely by a `CaseSpec` that a worker anywhere can fly.

A campaign's cases are its missions x its design points x its replicates. Each case's seed is
derived from the campaign seed and what the case *is* (mission, factor values, replicate),
never from its position in the list: adding or removing other cases leaves it alone. Its id is
a hash of everything its flight depends on (the mission it flies, as data, the emulator's
faults and profile overrides, the seed and the mode), so a result on disk belongs to exactly
the case that produced it, and a changed mission file is flown again.

Where the factors act:

* the mission copy: ``start_layout`` (initial positions), ``saturation`` / ``slope`` (every
  variable of ``[formation.controller]``), ``setpoint`` (``[runtime] setpoint``);
* the emulator's profile of each vehicle: wind (mean from ``wind_speed_m_s`` and
  ``wind_from_deg``, gusts), on the quads only (the rover model has no wind), sensor noise on
  every vehicle;
* the emulator's link faults: latency, jitter and loss on both directions of every vehicle;
  the outage: both directions of one vehicle silent from ``outage_start_s`` for
  ``outage_duration_s``.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from nsf_gcs.campaign.config import Campaign
from nsf_gcs.campaign.design import Point, design_points, stable_int
from nsf_gcs.campaign.factors import NO_OUTAGE, Level
from nsf_gcs.campaign.layouts import start_positions, with_start
from nsf_gcs.mission.model import Mission

__all__ = ["CaseSpec", "build_cases", "case_seed"]

_SEED_BITS = 31  # seeds print and parse as ordinary ints everywhere (CLI, JSON, numpy)


@dataclass(frozen=True)
class CaseSpec:
    """One case, self-contained (plain data: it is pickled to the worker that flies it)."""

    case_id: str
    mission_label: str
    point: int  # the design point's number (for ordering; not part of the identity)
    replicate: int
    seed: int
    mode: str
    factors: dict[str, Level | None]  # None: does not apply (an outage's time, no outage)
    mission: dict[str, Any]  # the Mission to fly, as validated data
    faults: dict[int, dict[str, Any]] = field(default_factory=dict)
    profile_overrides: dict[int, dict[str, float]] = field(default_factory=dict)

    def labels(self) -> dict[str, Level | None]:
        """The columns that say which case this is."""
        return {"case_id": self.case_id, "mission": self.mission_label, "point": self.point,
                "replicate": self.replicate, "seed": self.seed, **self.factors}  # fmt: skip


def case_seed(campaign_seed: int, mission_label: str, point: Point, replicate: int) -> int:
    """The seed of a case: from the campaign seed and the case's content only."""
    content = json.dumps({"mission": mission_label, "factors": point, "replicate": replicate},
                         sort_keys=True)  # fmt: skip
    return stable_int(campaign_seed, content, bits=_SEED_BITS)


def _normalized(point: Point) -> Point:
    """`point` without values that cannot matter (an outage's time with no outage, the wind's
    direction with no wind): a grid crossing them flies each distinct flight once."""
    out = dict(point)
    if out.get("outage_vehicle") == NO_OUTAGE:
        for name in ("outage_start_s", "outage_duration_s"):
            if name in out:
                out[name] = None
    if out.get("wind_speed_m_s") == 0.0 and "wind_from_deg" in out:
        out["wind_from_deg"] = None
    if out.get("gust_std_m_s") == 0.0 and "gust_time_constant_s" in out:
        out["gust_time_constant_s"] = None
    return out


def _present(point: Point, name: str) -> bool:
    return point.get(name) is not None


def _number(point: Point, name: str) -> float:
    value = point[name]
    if isinstance(value, str) or value is None:  # the config's checks make this a bug
        raise TypeError(f"{name} = {value!r} is not a number")
    return float(value)


def _mission_for(mission: Mission, point: Point, seed: int, mode: str) -> Mission:
    if "start_layout" in point:
        positions = start_positions(mission, str(point["start_layout"]), seed,
                                    airborne=mode == "offline")  # fmt: skip
        mission = with_start(mission, positions)
    elif mode == "offline":
        mission = with_start(mission, start_positions(mission, "configured", seed,
                                                      airborne=True))  # fmt: skip
    gains: dict[str, Any] = {name: _number(point, name) for name in ("saturation", "slope")
                             if name in point}
    if gains:
        formation = mission.formation
        controller = formation.controller.model_copy(update=gains)
        mission = mission.model_copy(update={
            "single_formation": formation.model_copy(update={"controller": controller}),
            "formation_entries": None})
    if "setpoint" in point:
        mission = mission.model_copy(update={
            "runtime": mission.runtime.model_copy(update={"setpoint": point["setpoint"]})})
    return mission


def _profile_overrides(mission: Mission, point: Point) -> dict[int, dict[str, float]]:
    wind: dict[str, float] = {}
    if _present(point, "wind_speed_m_s"):
        speed = _number(point, "wind_speed_m_s")
        heading = math.radians(_number(point, "wind_from_deg")) if _present(
            point, "wind_from_deg") else 0.0
        # Coming from `heading` (compass): blowing towards the opposite direction.
        wind["wind_east_m_s"] = round(-speed * math.sin(heading), 9) + 0.0
        wind["wind_north_m_s"] = round(-speed * math.cos(heading), 9) + 0.0
    if _present(point, "gust_std_m_s"):
        wind["wind_gust_std_m_s"] = _number(point, "gust_std_m_s")
    if _present(point, "gust_time_constant_s"):
        wind["wind_gust_time_constant_s"] = _number(point, "gust_time_constant_s")
    noise = {name: _number(point, name) for name in ("position_noise_std_m",
                                                   "velocity_noise_std_m_s")
             if _present(point, name)}  # fmt: skip
    out: dict[int, dict[str, float]] = {}
    for j, vehicle in enumerate(mission.vehicles):
        table = {**(wind if vehicle.kind == "quad" else {}), **noise}
        if table:
            out[j] = table
    return out


def _faults(mission: Mission, point: Point) -> dict[int, dict[str, Any]]:
    link = {name: _number(point, name) for name in ("loss_rate", "latency_s", "jitter_s")
            if _present(point, name) and _number(point, name) > 0.0}  # fmt: skip
    out: dict[int, dict[str, Any]] = {}
    for j in range(len(mission.vehicles)):
        if link:
            out[j] = {"uplink": dict(link), "downlink": dict(link)}
    victim = point.get("outage_vehicle", NO_OUTAGE)
    if isinstance(victim, int):
        start = _number(point, "outage_start_s")
        window = [[start, start + _number(point, "outage_duration_s")]]
        table = out.setdefault(victim, {"uplink": {}, "downlink": {}})
        for direction in ("uplink", "downlink"):
            table[direction] = {**table[direction], "outages_s": window}
    return out


def _identity(mode: str, mission: dict[str, Any], faults: Mapping[int, Any],
              overrides: Mapping[int, Any], seed: int) -> str:  # fmt: skip
    content = json.dumps({"mode": mode, "mission": mission, "faults": faults,
                          "profile_overrides": overrides, "seed": seed},
                         sort_keys=True, default=str)  # fmt: skip
    return hashlib.sha256(content.encode()).hexdigest()[:12]


def _spec(label: str, mission: Mission, index: int, point: Point, replicate: int, seed: int,
          mode: str) -> CaseSpec:  # fmt: skip
    flown = _mission_for(mission, point, seed, mode)
    data = flown.model_dump(mode="json", by_alias=True)
    faults = _faults(flown, point) if mode == "lockstep" else {}
    overrides = _profile_overrides(flown, point) if mode == "lockstep" else {}
    case_id = _identity(mode, data, faults, overrides, seed)
    return CaseSpec(case_id, label, index, replicate, seed, mode, dict(point), data, faults,
                    overrides)


def build_cases(campaign: Campaign) -> list[CaseSpec]:
    """Every case of `campaign`, in mission, point, replicate order (distinct flights once)."""
    info = campaign.info
    points = design_points(campaign.domains, info.design, info.cases, info.seed)
    cases: list[CaseSpec] = []
    seen: set[str] = set()
    for label, mission in campaign.missions.items():
        for index, raw in enumerate(points):
            point = _normalized(raw)
            for replicate in range(info.replicates):
                seed = case_seed(info.seed, label, point, replicate)
                spec = _spec(label, mission, index, point, replicate, seed, info.mode)
                if spec.case_id not in seen:
                    seen.add(spec.case_id)
                    cases.append(spec)
    return cases
