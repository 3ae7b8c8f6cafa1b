"""`Flight`: everything one GCS run flies, validated and prepared once.

The loader turns mission files into missions; `build_flight` turns those into a `Flight` that
everything downstream reads (the emulator launcher, the runner and its phases, the control
loop's set-up, the summary), so no module splits, prepares or checks a mission again:

* each file's formations, split into one mission of three vehicles per formation (in file
  order; formation names unique across the flight, since the results are named after them);
* the flight's ``[runtime]`` and ``[safety]`` sections: every file must agree on them (one GCS
  loop, one supervisor), or the flight is refused naming both files;
* each formation's reference, built and checked over its horizon (`prepare_mission`);
* every vehicle's sysid (unique across the flight) and its URL;
* no two formations whose references bring robots closer than the minimum separation.

Problems with the files are `ConfigError`s (exit 2) whose message names the file; anything
else raised here is a bug and is not dressed up as the user's mistake.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nsf_gcs.formation.constraints import InfeasibleReference
from nsf_gcs.formation.references import ReferenceDefinitionError
from nsf_gcs.mission.loader import ConfigError, load_mission
from nsf_gcs.mission.model import Mission, RuntimeConfig, SafetyConfig, VehicleConfig
from nsf_gcs.mission.setup import PreparedMission, prepare_mission, robot_names, with_roles

__all__ = ["Flight", "FormationPlan", "FormationsTooClose", "VehiclePlan", "build_flight",
           "load_flight"]

#: PX4 SITL's MAVLink API port of sysid s is 14539 + s: where the GCS listens by default.
_DEFAULT_URL = "udpin://127.0.0.1:{port}"
_PX4_API_PORT_BASE = 14539


class FormationsTooClose(ConfigError):
    """Two formations' references bring robots of different formations too close."""


@dataclass(frozen=True)
class VehiclePlan:
    """One vehicle of the flight: its formation, its configuration, its sysid, how to reach it."""

    formation: int  # index into Flight.formations
    config: VehicleConfig
    sysid: int
    url: str


@dataclass(frozen=True)
class FormationPlan:
    """One formation: its one-formation mission, prepared reference and R1, R2, R3."""

    index: int
    source: str  # the file it came from
    mission: Mission
    prepared: PreparedMission
    robots: tuple[VehiclePlan, VehiclePlan, VehiclePlan]

    @property
    def name(self) -> str:
        return self.mission.mission.name

    @property
    def ground(self) -> tuple[bool, bool, bool]:
        return self.mission.ground

    @property
    def duration_s(self) -> float:
        return self.mission.mission.duration_s


@dataclass(frozen=True)
class Flight:
    """The validated flight (see the module docstring)."""

    formations: tuple[FormationPlan, ...]
    runtime: RuntimeConfig
    safety: SafetyConfig
    sources: tuple[str, ...]

    @property
    def vehicles(self) -> tuple[VehiclePlan, ...]:
        """Every vehicle, in file order (the emulator's numbering)."""
        return tuple(sorted((v for f in self.formations for v in f.robots),
                            key=lambda v: v.sysid))  # fmt: skip

    @property
    def duration_s(self) -> float:
        return max(f.duration_s for f in self.formations)

    @property
    def name(self) -> str:
        return "+".join(f.name for f in self.formations)

    def vehicle(self, sysid: int) -> VehiclePlan:
        for plan in self.vehicles:
            if plan.sysid == sysid:
                return plan
        raise KeyError(f"no vehicle with sysid {sysid} in this flight")

    def linked(self, urls: Mapping[int, str]) -> Flight:
        """The same flight with the vehicles of `urls` (by sysid) reached there instead (the
        built-in emulator's ports)."""

        def relinked(v: VehiclePlan) -> VehiclePlan:
            return dataclasses.replace(v, url=urls.get(v.sysid, v.url))

        formations = tuple(dataclasses.replace(f, robots=(relinked(f.robots[0]),
                                                          relinked(f.robots[1]),
                                                          relinked(f.robots[2])))
                           for f in self.formations)  # fmt: skip
        return dataclasses.replace(self, formations=formations)

    def with_roles(self, index: int, order: tuple[int, int, int]) -> Flight:
        """The flight with formation `index`'s roles re-dealt: R(r + 1) goes to the vehicle
        that was R(order[r] + 1) (`setup.choose_roles`). The reference stays: roles change
        only among vehicles of one kind, each fast enough for its new role."""
        f = self.formations[index]
        mission = with_roles(f.mission, order)
        robots = (f.robots[order[0]], f.robots[order[1]], f.robots[order[2]])
        plan = dataclasses.replace(f, mission=mission, robots=robots,
                                   prepared=dataclasses.replace(f.prepared, mission=mission))
        formations = (*self.formations[:index], plan, *self.formations[index + 1:])
        return dataclasses.replace(self, formations=formations)

    def role_of(self, sysid: int) -> tuple[FormationPlan, int]:
        """The formation vehicle `sysid` flies in, and its role there (0 for R1)."""
        for f in self.formations:
            for r, v in enumerate(f.robots):
                if v.sysid == sysid:
                    return f, r
        raise KeyError(f"no vehicle with sysid {sysid} in this flight")

    def check_emulator_numbering(self) -> None:
        """The built-in emulator numbers the vehicles 1..n in file order: each vehicle's sysid
        must be its place in that numbering."""
        for index, v in enumerate(self.vehicles, start=1):
            if v.sysid != index:
                source = self.formations[v.formation].source
                raise ConfigError(
                    f"{source}: vehicle {v.config.name} has sysid {v.sysid}, but the built-in "
                    f"emulator numbers the vehicles of a flight 1..n in file order: give it "
                    f"sysid = {index} (or none)")


def load_flight(paths: Sequence[str | Path]) -> Flight:
    """Load the mission files and build their flight (raises ConfigError naming the file)."""
    if not paths:
        raise ConfigError("no mission file given")
    return build_flight([load_mission(p) for p in paths], [str(p) for p in paths])


def build_flight(missions: Sequence[Mission], sources: Sequence[str] | None = None) -> Flight:
    """The flight of `missions` (from the files `sources`, for messages); see the module."""
    if not missions:
        raise ConfigError("no mission given")
    names = list(sources) if sources is not None else [m.mission.name for m in missions]
    if len(names) != len(missions):
        raise ValueError(f"{len(missions)} missions but {len(names)} sources")
    runtime, safety = _shared_sections(missions, names)
    parts = [(name, part) for name, m in zip(names, missions, strict=True) for part in m.split()]
    _unique_formation_names(parts)
    sysids = _unique_sysids(parts)
    formations = []
    for index, (source, part) in enumerate(parts):
        by_name = {v.name: v for v in part.vehicles}
        r1, r2, r3 = (VehiclePlan(index, by_name[v.name], sysids[(index, v.name)],
                                  _url(by_name[v.name], sysids[(index, v.name)]))
                      for v in part.robot_vehicles())  # fmt: skip
        formations.append(FormationPlan(index, source, part, _prepare(part, source),
                                        (r1, r2, r3)))  # fmt: skip
    flight = Flight(tuple(formations), runtime, safety, tuple(names))
    _check_formations_apart(flight)
    return flight


def _shared_sections(missions: Sequence[Mission],
                     sources: Sequence[str]) -> tuple[RuntimeConfig, SafetyConfig]:  # fmt: skip
    first = missions[0]
    for mission, source in zip(missions[1:], sources[1:], strict=True):
        for section in ("runtime", "safety"):
            if getattr(mission, section) != getattr(first, section):
                raise ConfigError(
                    f"[{section}] differs between {sources[0]} and {source}: one GCS flies "
                    f"every formation of a flight with one [{section}]; make them the same "
                    "(or leave it out of all but one file's defaults)")
    return first.runtime, first.safety


def _unique_formation_names(parts: Sequence[tuple[str, Mission]]) -> None:
    seen: dict[str, str] = {}
    for source, part in parts:
        name = part.mission.name
        if name in seen:
            raise ConfigError(f"formation name {name} is used in {seen[name]} and in {source}; "
                              "give each mission / formation of a flight a distinct name")
        seen[name] = source


def _unique_sysids(parts: Sequence[tuple[str, Mission]]) -> dict[tuple[int, str], int]:
    sysids: dict[tuple[int, str], int] = {}
    owner: dict[int, str] = {}
    for index, (source, part) in enumerate(parts):
        for vehicle in part.vehicles:
            sysid = part.sysid_of(vehicle)
            if sysid in owner:
                raise ConfigError(f"{source}: vehicle {vehicle.name} has sysid {sysid}, as "
                                  f"{owner[sysid]} has; give each vehicle a distinct `sysid`")
            owner[sysid] = f"vehicle {vehicle.name} of {source}"
            sysids[(index, vehicle.name)] = sysid
    return sysids


def _url(vehicle: VehicleConfig, sysid: int) -> str:
    return vehicle.link_url or _DEFAULT_URL.format(port=_PX4_API_PORT_BASE + sysid)


def _prepare(mission: Mission, source: str) -> PreparedMission:
    try:
        return prepare_mission(mission)
    except (ReferenceDefinitionError, InfeasibleReference) as exc:
        raise ConfigError(f"{source}: formation {mission.mission.name}: reference cannot be "
                          f"flown: {exc}") from exc


def _check_formations_apart(flight: Flight) -> None:
    """Refuse references that bring robots of two different formations closer than the larger
    of their `safety.min_separation_m` at some time of the flight.

    Each reference is sampled every `safety.check_step_s` over the longest duration; a shorter
    mission's robots are taken at its last reference point afterwards. Only pairs whose swept
    bounding boxes come within the distance are compared, so far-apart formations cost one box
    test. The form-up transit is not checked here (the controller's collision avoidance keeps
    robots apart there). Raises FormationsTooClose naming the robots, formations and time.
    """
    if len(flight.formations) < 2:
        return
    step = flight.safety.check_step_s
    limit = flight.safety.min_separation_m
    times = np.arange(0.0, flight.duration_s + 0.5 * step, step)
    tracks = [f.prepared.reference.positions(np.minimum(times, f.duration_s))
              for f in flight.formations]  # (N, 3, 3) each
    boxes = [(x.reshape(-1, 3).min(axis=0), x.reshape(-1, 3).max(axis=0)) for x in tracks]
    for a in range(len(tracks)):
        for b in range(a + 1, len(tracks)):
            (lo_a, hi_a), (lo_b, hi_b) = boxes[a], boxes[b]
            if np.any(lo_a - limit > hi_b) or np.any(lo_b - limit > hi_a):
                continue
            # (N, 3 robots of a, 3 robots of b)
            gap = np.linalg.norm(tracks[a][:, :, None, :] - tracks[b][:, None, :, :], axis=-1)
            close = np.argwhere(gap < limit)
            if close.size:
                k, i, j = (int(v) for v in close[0])
                fa, fb = flight.formations[a], flight.formations[b]
                raise FormationsTooClose(
                    f"{fb.source}: formations {fa.name} and {fb.name}: "
                    f"{robot_names(fa.mission)[i]} and {robot_names(fb.mission)[j]} "
                    f"{gap[k, i, j]:.2f} m apart at t = {times[k]:.2f} s "
                    f"(safety.min_separation_m = {limit:g})")
