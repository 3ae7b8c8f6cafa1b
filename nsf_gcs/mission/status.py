"""`FlightStatus`: what an operator's display shows of a running flight, as plain data.

The runner builds it (`FlightRunner.status`), the control server sends it as JSON, the console
renders it: the console needs nothing of the runtime, so it can run in another process, attach
to a flight and detach without touching it. World ENU, SI units, clock seconds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = ["Banner", "FlightStatus", "FormationState", "Outcome", "VehicleState"]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class VehicleState:
    sysid: int
    name: str
    kind: str  # "quad" | "rover"
    formation: str
    heard: bool  # a heartbeat came in
    mode: str
    expected_mode: str | None  # what the GCS drives it in now (None: nothing expected)
    armed: bool
    landed: str  # "on ground", "in air", "landing", ...
    position: Vec3 | None
    velocity: Vec3 | None
    battery: float | None  # remaining fraction
    position_age_s: float  # inf when never received
    frames: int
    loss_fraction: float
    link_lost: bool


@dataclass(frozen=True)
class FormationState:
    name: str
    phase: str  # what the loop does with it: idle, hold, formup, track, done
    ground: tuple[bool, bool, bool]
    robots: tuple[Vec3, Vec3, Vec3] | None  # measured R1, R2, R3 (None before positions)
    reference: tuple[Vec3, Vec3, Vec3]  # where the reference wants them now
    t_mission: float  # the reference's time (0 before tracking)


@dataclass(frozen=True)
class Banner:
    """A state the operator must see at once, with how long it lasted and its limit."""

    kind: str  # "hold" (operator), "link lost", "landing", "abort"
    message: str
    elapsed_s: float
    limit_s: float | None  # what happens at the limit is in the message


@dataclass(frozen=True)
class Outcome:
    code: int
    reason: str


@dataclass(frozen=True)
class FlightStatus:
    phase: str
    clock_s: float
    duration_s: float  # of the longest reference
    t_mission: float  # the first formation's reference time
    errors: dict[str, float]  # latest |e| of centroid [m], shape [m], angles [deg]
    formations: tuple[FormationState, ...]
    vehicles: tuple[VehicleState, ...]
    banner: Banner | None = None
    outcome: Outcome | None = None
    actions: tuple[str, ...] = field(default=())  # operator actions that apply now
    # The limits the display colours against: [safety] min_altitude_m, [runtime]
    # telemetry_timeout_s (a position older than this is not flown on).
    min_altitude_m: float = 0.5
    telemetry_timeout_s: float = 0.25

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FlightStatus:
        def vec(v: Any) -> Vec3 | None:
            return None if v is None else (float(v[0]), float(v[1]), float(v[2]))

        def triangle(t: Any) -> tuple[Vec3, Vec3, Vec3]:
            a, b, c = (vec(p) for p in t)
            assert a is not None and b is not None and c is not None
            return a, b, c

        formations = tuple(FormationState(
            f["name"], f["phase"], (bool(f["ground"][0]), bool(f["ground"][1]),
                                    bool(f["ground"][2])),
            None if f["robots"] is None else triangle(f["robots"]), triangle(f["reference"]),
            float(f["t_mission"])) for f in data["formations"])  # fmt: skip
        vehicles = tuple(VehicleState(**{**v, "position": vec(v["position"]),
                                         "velocity": vec(v["velocity"])})
                         for v in data["vehicles"])  # fmt: skip
        banner = None if data.get("banner") is None else Banner(**data["banner"])
        outcome = None if data.get("outcome") is None else Outcome(**data["outcome"])
        return cls(data["phase"], float(data["clock_s"]), float(data["duration_s"]),
                   float(data["t_mission"]), dict(data["errors"]), formations, vehicles,
                   banner, outcome, tuple(data.get("actions", ())),
                   float(data.get("min_altitude_m", 0.5)),
                   float(data.get("telemetry_timeout_s", 0.25)))  # fmt: skip
